//! Every command's `--help` ends with two or three examples, and each example is a real
//! command: this runs them all, as written, in the order the help lists them (commands in the
//! order of `clem --help`, later ones using the files earlier ones wrote), from a folder that
//! sees the repository's `params/` and `examples/` as the repository root does.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use common::{clem, shared};
use std::path::Path;
use std::process::Command;

/// The commands of `clem --help`, in the order their examples build on each other.
const COMMANDS: [&str; 9] = [
    "phantom", "mesh", "lem", "deform", "fit", "profile", "render", "sim", "bench",
];

/// The example command lines at the end of `clem <command> --help` (comment lines dropped).
fn examples(command: &str) -> Vec<String> {
    let r = clem(&[command, "--help"]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let (_, tail) = r
        .stdout
        .split_once("\nExamples:\n")
        .unwrap_or_else(|| panic!("clem {command} --help has no Examples section"));
    tail.lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(str::to_owned)
        .collect()
}

#[test]
fn every_help_ends_with_two_or_three_examples_of_its_command() {
    for command in COMMANDS {
        let lines = examples(command);
        assert!((2..=3).contains(&lines.len()), "clem {command}: {lines:?}");
        for l in &lines {
            assert!(
                l.starts_with(&format!("clem {command} ")),
                "clem {command}: '{l}'"
            );
        }
    }
    let top = clem(&["--help"]);
    assert!(
        top.stdout
            .contains("Without a command, `clem` opens the trainer window"),
        "{}",
        top.stdout
    );
}

/// Runs `line` (a `clem …` command without quotes or redirections) in `dir`.
fn run_example(dir: &Path, data: &Path, line: &str) {
    let line = line.replace("../shared/data", &data.display().to_string());
    let words: Vec<&str> = line.split_whitespace().skip(1).collect();
    let out = Command::new(env!("CARGO_BIN_EXE_clem"))
        .args(&words)
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "'{line}' failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn every_example_runs_as_written() {
    let Some(data) = shared("") else { return };
    let dir = tempfile::tempdir().unwrap();
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    for linked in ["params", "examples"] {
        std::os::unix::fs::symlink(repo.join(linked), dir.path().join(linked)).unwrap();
    }
    for command in COMMANDS {
        // `clem bench` takes minutes; its flags are checked by its own test.
        if command == "bench" {
            continue;
        }
        for line in examples(command) {
            run_example(dir.path(), &data, &line);
        }
    }
    // What the examples say they write is there.
    for file in [
        "phantom.nii.gz",
        "labels.nii.gz",
        "phantom-scene/scene.toml",
        "skin.obj",
        "bone.ply",
        "crop/scene.toml",
        "lem.csv",
        "my-params.toml",
        "fit.png",
        "dented.obj",
        "front.png",
        "press.png",
        "run/session.jsonl",
    ] {
        assert!(dir.path().join(file).exists(), "{file} was not written");
    }
}
