//! `clem sim --params FILE [--needle-set NAME] [--finger-set NAME]` and `--device-model`:
//! the trainer renders the force of the set it is given (issue 11, item 2), read back from the
//! force trace a headless run writes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use clem_app::choose_materials;
use clem_sim::SkinMechanics;
use common::{clem, fails, json};
use std::path::{Path, PathBuf};

fn default_params() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../params/default.toml")
}

/// A short insertion at the insertion site: the needle tents the skin to 4 mm.
const TENT_SCRIPT: &str = r#"
[[step]]
action = "insert"
entry = "insertion_site"
aim = "vein_target"
speed_mm_s = 10.0
depth_mm = 4.0
"#;

/// A parameter file holding only a needle set twice as stiff as the shipped one (same shape).
fn stiff_needle_file(dir: &Path) -> PathBuf {
    let shipped = std::fs::read_to_string(default_params()).unwrap();
    let needle = shipped.split("[sets.needle]").nth(1).unwrap();
    let needle = needle.replace(
        "stiffness_n_per_mm = 0.20490760263258812",
        "stiffness_n_per_mm = 0.4098152052651762",
    );
    let path = dir.join("stiff.toml");
    std::fs::write(&path, format!("[sets.needle]{needle}")).unwrap();
    path
}

/// The rendered force at each depth in `[a, b]` mm of the trace at `path`: (depth, force).
fn tenting(path: &Path, a: f64, b: f64) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            let depth: f64 = c[2].parse().ok()?;
            let rendered: f64 = c[4].parse().ok()?;
            (c[1] == "needle" && depth >= a && depth <= b).then_some((depth, rendered))
        })
        .collect()
}

fn run_tent(dir: &Path, name: &str, extra: &[&str]) -> (serde_json::Value, Vec<(f64, f64)>) {
    let script = dir.join("tent.toml");
    std::fs::write(&script, TENT_SCRIPT).unwrap();
    let trace = dir.join(format!("{name}.csv"));
    let mut args = vec![
        "sim",
        "--headless",
        "--script",
        script.to_str().unwrap(),
        "--trace",
        trace.to_str().unwrap(),
        "--fast",
        "--json",
    ];
    args.extend_from_slice(extra);
    let v = json(&clem(&args));
    (v, tenting(&trace, 1.0, 2.5))
}

#[test]
fn params_change_what_the_servo_renders() {
    let dir = tempfile::tempdir().unwrap();
    let (shipped, soft) = run_tent(dir.path(), "shipped", &[]);
    assert_eq!(shipped["params"]["needle"]["from"], "shipped");
    let stiff_file = stiff_needle_file(dir.path());
    let (given, stiff) = run_tent(
        dir.path(),
        "stiff",
        &["--params", stiff_file.to_str().unwrap()],
    );
    // The file's needle set is used, the finger falls back to the shipped one.
    assert_eq!(given["params"]["needle"]["from"], "file");
    assert_eq!(
        given["params"]["needle"]["stiffness_n_per_mm"],
        0.4098152052651762
    );
    assert_eq!(given["params"]["finger"]["from"], "shipped");
    // While the skin tents, the rendered force per mm of depth doubles.
    let per_mm = |c: &[(f64, f64)]| {
        assert!(c.len() > 50, "{} rows while tenting", c.len());
        c.iter().map(|(d, f)| f / d).sum::<f64>() / c.len() as f64
    };
    let (k_soft, k_stiff) = (per_mm(&soft), per_mm(&stiff));
    println!("rendered while tenting: shipped {k_soft:.3} N/mm, --params {k_stiff:.3} N/mm");
    assert!((k_soft - 0.205).abs() < 0.02, "{k_soft} N/mm");
    assert!(
        (k_stiff / k_soft - 2.0).abs() < 0.1,
        "{k_stiff} vs {k_soft} N/mm"
    );
}

#[test]
fn the_device_model_sets_the_mapping() {
    let dir = tempfile::tempdir().unwrap();
    let (touch, _) = run_tent(dir.path(), "touch", &[]);
    let (ideal, _) = run_tent(dir.path(), "ideal", &["--device-model", "ideal"]);
    let scale = |v: &serde_json::Value| v["mapping"]["finger_scale"].as_f64().unwrap();
    assert!(scale(&touch) < 0.6, "{}", touch["mapping"]);
    assert_eq!(scale(&ideal), 1.0, "{}", ideal["mapping"]);
    assert_eq!(touch["mapping"]["needle_scale"], 1.0);
    fails(
        &["sim", "--headless", "--device-model", "haply"],
        &["--device-model", "touch, falcon, inverse3, ideal"],
    );
}

#[test]
fn a_set_that_cannot_drive_the_trainer_is_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let no_stiffness = dir.path().join("shape_only.toml");
    std::fs::write(
        &no_stiffness,
        "[sets.needle]\nmodel = \"continuum\"\nlambda_mm = 6.5\ncontact_radius_mm = 0.5\n\
         radius_mm = 15.0\nindenter = \"needle\"\nsource = \"a scan\"\n",
    )
    .unwrap();
    let path = no_stiffness.to_str().unwrap();
    let script = dir.path().join("tent.toml");
    std::fs::write(&script, TENT_SCRIPT).unwrap();
    let script = script.to_str().unwrap();
    fails(
        &["sim", "--headless", "--script", script, "--params", path],
        &[
            "shape_only.toml",
            "set 'needle'",
            "stiffness_n_per_mm",
            "--force-n",
        ],
    );
    fails(
        &[
            "sim",
            "--headless",
            "--script",
            script,
            "--params",
            path,
            "--needle-set",
            "mine",
        ],
        &[
            "shape_only.toml",
            "neither set 'mine' nor 'finger'",
            "needle",
        ],
    );
    fails(
        &[
            "sim",
            "--headless",
            "--script",
            script,
            "--params",
            "/no/such/params.toml",
        ],
        &["/no/such/params.toml"],
    );
}

#[test]
fn the_shipped_sets_are_the_files() {
    let file = choose_materials(Some(&default_params()), "needle", "finger").unwrap();
    let built_in = SkinMechanics::shipped().unwrap();
    for (from_file, shipped) in [
        (&file.mechanics.needle, &built_in.needle),
        (&file.mechanics.finger, &built_in.finger),
    ] {
        assert_eq!(from_file.profile, shipped.profile, "{}", shipped.set);
        assert_eq!(
            from_file.stiffness_n_per_mm, shipped.stiffness_n_per_mm,
            "{}",
            shipped.set
        );
    }
}
