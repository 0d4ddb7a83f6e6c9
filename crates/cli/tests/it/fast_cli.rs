//! `clem sim --headless --fast` (issue 16, item 5): the same session on a simulated clock
//! agrees with the real-time run on every example script (outcome and attempts the same, time
//! to flashback within 5 ms, largest depth within 0.05 mm), says `"clock": "simulated"`
//! without the servo's timing figures, and its log replays exactly. Its speed is a benchmark
//! figure (the report), not asserted here.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use common::{clem, fails, json};
use std::path::PathBuf;

/// Time to flashback may differ by this between the clocks, s: real ticks vary in length.
const FLASHBACK_TOLERANCE_S: f64 = 0.005;
/// The largest depth may differ by the 0.05 mm, and by what the scripted needle
/// travels in one frame: both runs keep going `linger_s` after the outcome, and the real-time
/// run sees the outcome and ends the linger at frames of the wall clock (60 Hz, late by up to a
/// frame on a loaded machine), so a needle still advancing then (10 mm/s in the examples: 0.17
/// mm a frame) stops up to a frame's travel earlier or later, mm.
const DEPTH_TOLERANCE_MM: f64 = 0.05 + 10.0 / 60.0;

fn examples() -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples");
    let mut scripts: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    scripts.sort();
    scripts
}

#[test]
fn fast_runs_agree_with_real_time_runs_on_every_example() {
    let scripts = examples();
    assert!(scripts.len() >= 3, "{scripts:?}");
    for script in scripts {
        let path = script.to_str().unwrap();
        let real = json(&clem(&["sim", "--headless", "--script", path, "--json"]));
        let fast = json(&clem(&[
            "sim",
            "--headless",
            "--fast",
            "--script",
            path,
            "--json",
        ]));
        let name = script.file_name().unwrap().to_string_lossy();
        assert_eq!(real["clock"], "realtime", "{name}: {real}");
        assert!(real["servo"]["rate_hz"].as_f64().unwrap() > 900.0, "{name}");
        assert_eq!(fast["clock"], "simulated", "{name}: {fast}");
        assert!(fast.get("servo").is_none(), "{name}: {fast}");
        assert_eq!(fast["outcome"], real["outcome"], "{name}");
        assert_eq!(fast["attempts"], real["attempts"], "{name}");
        assert_eq!(fast["complications"], real["complications"], "{name}");
        let depth = |v: &serde_json::Value| v["max_depth_mm"].as_f64().unwrap();
        assert!(
            (depth(&fast) - depth(&real)).abs() <= DEPTH_TOLERANCE_MM,
            "{name}: max depth {} vs {} mm",
            depth(&fast),
            depth(&real)
        );
        match (
            fast["time_to_flashback_s"].as_f64(),
            real["time_to_flashback_s"].as_f64(),
        ) {
            (Some(f), Some(r)) => assert!(
                (f - r).abs() <= FLASHBACK_TOLERANCE_S,
                "{name}: flashback at {f} vs {r} s"
            ),
            (None, None) => {}
            other => panic!("{name}: flashback {other:?}"),
        }
    }
}

#[test]
fn a_fast_run_logs_a_session_that_replays_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let script =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../examples/infraclavicular.toml");
    let run = json(&clem(&[
        "sim",
        "--headless",
        "--fast",
        "--script",
        script.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(run["outcome"], "success", "{run}");
    assert_eq!(run["dropped_records"], 0);
    let replayed = json(&clem(&["sim", "--replay", out.to_str().unwrap(), "--json"]));
    assert_eq!(replayed["matches_recorded"], true, "{replayed}");
    // One log line per simulated millisecond (the header, events and summary aside).
    let ticks = replayed["ticks"].as_u64().unwrap() as f64;
    let time_s = run["time_s"].as_f64().unwrap();
    assert!(
        (ticks * 1e-3 - time_s).abs() < 0.01,
        "{ticks} ticks, {time_s} s"
    );
    // --fast is for scripts only.
    fails(
        &[
            "sim",
            "--headless",
            "--fast",
            "--device",
            "udp:127.0.0.1:0",
            "--duration-s",
            "1",
        ],
        &["--fast"],
    );
}
