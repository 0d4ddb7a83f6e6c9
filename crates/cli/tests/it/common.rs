//! Helpers shared by the `clem` command-line tests: run the binary, check a refusal, read the
//! JSON, find the shared data.
// Each test file uses its own subset of these helpers.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// What one run of `clem` gave.
pub struct Run {
    pub code: i32,
    pub stdout: String,
    pub stderr: String,
}

/// Runs the `clem` binary with `args`.
pub fn clem(args: &[&str]) -> Run {
    let out = Command::new(env!("CARGO_BIN_EXE_clem"))
        .args(args)
        .output()
        .expect("clem runs");
    Run {
        code: out.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// Asserts a failed run: non-zero exit, exactly one line on stderr containing every needle,
/// and no panic. Returns the line.
pub fn fails(args: &[&str], needles: &[&str]) -> String {
    let r = clem(args);
    assert_ne!(r.code, 0, "{args:?} should fail; stdout: {}", r.stdout);
    assert!(
        !r.stderr.contains("panicked"),
        "{args:?} panicked: {}",
        r.stderr
    );
    let lines: Vec<&str> = r.stderr.lines().collect();
    assert_eq!(
        lines.len(),
        1,
        "{args:?}: expected one line on stderr, got {:?}",
        r.stderr
    );
    for n in needles {
        assert!(
            lines[0].contains(n),
            "{args:?}: '{}' does not mention '{n}'",
            lines[0]
        );
    }
    lines[0].to_string()
}

/// The one JSON object a successful run printed.
pub fn json(r: &Run) -> serde_json::Value {
    assert_eq!(r.code, 0, "stderr: {}", r.stderr);
    serde_json::from_str(r.stdout.trim()).expect("one JSON object on stdout")
}

pub use clem_testdata::shared;

/// Waits until a real-time `clem sim --headless` run writing the session log `log` has its
/// servo running: the log has grown past 200 kB (some hundreds of ticks). Fails after 60 s.
pub fn wait_until_running(log: &Path) {
    let t = Instant::now();
    while std::fs::metadata(log).map_or(0, |m| m.len()) < 200_000 {
        assert!(
            t.elapsed().as_secs() < 60,
            "{}: the log never grew",
            log.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The path of the example script `name` (the checkout's `examples/`).
pub fn example(name: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples")
        .join(name)
        .display()
        .to_string()
}
