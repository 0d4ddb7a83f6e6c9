//! The format pages of docs/ (issue 16, item 6) say what the code does: the README links
//! them, the script limits and the tissue table are the library's values, and every field of a
//! real session log's tick line is documented.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use clem_scene::TissueRole;
use clem_sim::script::{
    APPROACH_MM, DWELL_S, MAX_DEPTH_MM, MAX_ENTRY_FROM_SKIN_MM, MAX_SPEED_MM_S, MIN_SPEED_MM_S,
    TRAVEL_MM_S,
};
use clem_sim::tissue::NeedleModel;
use common::clem;
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn page(name: &str) -> String {
    std::fs::read_to_string(repo().join("docs").join(name)).unwrap()
}

#[test]
fn the_readme_links_every_format_page_and_keeps_its_two_commands() {
    let readme = std::fs::read_to_string(repo().join("README.md")).unwrap();
    for name in [
        "script-format.md",
        "session-log.md",
        "scene-folder.md",
        "parameter-file.md",
        "trace.md",
        "scoring.md",
    ] {
        assert!(
            readme.contains(&format!("(docs/{name})")),
            "README: no link to {name}"
        );
        assert!(
            repo().join("docs").join(name).is_file(),
            "docs/{name} is missing"
        );
    }
    assert!(readme.contains("cargo run --release "));
    assert!(readme.contains("cargo test --workspace"));
    assert!(readme.contains("cargo install --path crates/cli"));
    assert!(!readme.contains("insertion_site=60,-80,40"));
}

#[test]
fn the_script_page_gives_the_library_limits() {
    let text = page("script-format.md");
    for needle in [
        format!("{MIN_SPEED_MM_S}–{MAX_SPEED_MM_S}"),
        format!("(0, {MAX_DEPTH_MM}]"),
        format!("within {MAX_ENTRY_FROM_SKIN_MM} mm of the skin"),
        format!("{APPROACH_MM} mm (`APPROACH_MM`)"),
        format!("{TRAVEL_MM_S} mm/s (`TRAVEL_MM_S`)"),
        format!("{DWELL_S} s pause (`DWELL_S`)"),
    ] {
        assert!(text.contains(&needle), "script-format.md lacks '{needle}'");
    }
}

#[test]
fn the_tissue_table_is_the_needle_model() {
    let text = page("scoring.md");
    let model = NeedleModel::default();
    for (role, tissue) in TissueRole::ALL.iter().zip(&model.tissues) {
        let row = text
            .lines()
            .find(|l| l.starts_with(&format!("| {} ", role.name())))
            .unwrap_or_else(|| panic!("scoring.md: no row for {}", role.name()));
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        let number = |cell: &str| cell.split_whitespace().next().unwrap().parse::<f64>().ok();
        match number(cells[2]) {
            Some(p) => assert_eq!(p, tissue.puncture_n, "{row}"),
            None => assert!(
                cells[2].starts_with('∞') && tissue.puncture_n.is_infinite(),
                "{row}"
            ),
        }
        if tissue.cutting_n > 0.0 {
            assert_eq!(number(cells[4]), Some(tissue.cutting_n), "{row}");
            assert_eq!(number(cells[5]), Some(tissue.friction_n_per_mm), "{row}");
        }
    }
}

#[test]
fn every_header_and_tick_field_of_a_real_log_is_documented() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let script = repo().join("examples/artery.toml");
    let r = clem(&[
        "sim",
        "--headless",
        "--fast",
        "--script",
        script.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let log = std::fs::read_to_string(out.join("session.jsonl")).unwrap();
    let text = page("session-log.md");
    let mut kinds = std::collections::BTreeSet::new();
    for line in log.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let kind = v["kind"].as_str().unwrap().to_owned();
        if kind == "header" {
            assert!(
                v["config"].is_object(),
                "the header's config is an object: {v}"
            );
            let hash = v["config_hash"].as_str().unwrap();
            assert!(hash.len() == 64 && hash.chars().all(|c| c.is_ascii_hexdigit()));
        }
        if (kind == "tick" || kind == "header") && !kinds.contains(&kind) {
            for key in v.as_object().unwrap().keys().filter(|k| *k != "kind") {
                assert!(
                    text.contains(&format!("| `{key}` |")),
                    "session-log.md: no `{key}`"
                );
            }
        }
        kinds.insert(kind);
    }
    for kind in &kinds {
        assert!(
            text.contains(&format!("| `{kind}` |")),
            "session-log.md: no kind `{kind}`"
        );
    }
    assert!(
        kinds.contains("header") && kinds.contains("summary"),
        "{kinds:?}"
    );
}
