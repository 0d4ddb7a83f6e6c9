//! Without a display, `run_trainer` returns at once with a one-line error that points to the
//! offscreen and headless commands (checked in a child process with DISPLAY and
//! WAYLAND_DISPLAY removed).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::{TrainerOptions, run_trainer};
use std::process::Command;

const CHILD: &str = "CLEM_APP_NO_DISPLAY_CHILD";
const MARK: &str = "run_trainer error: ";

#[test]
fn without_a_display_run_trainer_says_so() {
    if std::env::var_os(CHILD).is_some() {
        let e = run_trainer(TrainerOptions::default()).unwrap_err();
        println!("{MARK}{e}");
        return;
    }
    // This test's name in its binary: its module path without the crate's name.
    let here = module_path!().split_once("::").map_or("", |(_, m)| m);
    let name = format!("{here}::without_a_display_run_trainer_says_so");
    let out = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", &name, "--nocapture"])
        .env(CHILD, "1")
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix(MARK))
        .unwrap_or_else(|| panic!("no error line in {stdout}"));
    assert!(line.contains("no display"), "{line}");
    assert!(line.contains("clem render --out FILE.png"), "{line}");
    assert!(line.contains("clem sim --headless --script FILE"), "{line}");
}
