//! `clem sim --headless` on the built-in phantom with the example scripts: the three outcomes,
//! replay to identical metrics, a killed run's log, and bad input.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use common::{clem, example, fails, json};

#[test]
fn example_scripts_give_their_outcomes_and_replay_exactly() {
    // The first in real time through the 1 kHz servo (its figures checked), the others on the
    // simulated clock (`--fast`: the same outcome and log, no servo figures).
    for (script, outcome, real_time) in [
        ("infraclavicular.toml", "success", true),
        ("artery.toml", "arterial_puncture", false),
        ("too-deep-pleura.toml", "pneumothorax", false),
    ] {
        let out = tempfile::tempdir().unwrap();
        let dir = out.path().to_str().unwrap();
        let script_path = example(script);
        let mut args = vec!["sim", "--headless", "--script", &script_path, "--out", dir];
        if !real_time {
            args.push("--fast");
        }
        args.push("--json");
        let v = json(&clem(&args));
        assert_eq!(v["outcome"], outcome, "{script}: {v}");
        assert_eq!(v["attempts"], 1, "{script}");
        for key in [
            "complications",
            "max_depth_mm",
            "time_to_flashback_s",
            "score",
        ] {
            assert!(v.get(key).is_some(), "{key} missing");
        }
        if real_time {
            assert!(
                v["servo"]["rate_hz"].as_f64().unwrap() > 500.0,
                "{}",
                v["servo"]
            );
            assert!(v["servo"]["p99_period_error_us"].is_number());
            assert!(v["servo"]["overruns"].is_number());
        } else {
            assert_eq!(v["clock"], "simulated", "{v}");
        }
        assert_eq!(v["dropped_records"], 0);
        if outcome == "success" {
            assert!(v["time_to_flashback_s"].as_f64().unwrap() > 0.0);
            assert!(v["score"].as_f64().unwrap() > 0.0);
        } else {
            assert_eq!(v["complications"], serde_json::json!([outcome]));
            assert_eq!(v["score"], 0.0);
        }
        let log = out.path().join("session.jsonl");
        let r = json(&clem(&["sim", "--replay", log.to_str().unwrap(), "--json"]));
        assert_eq!(r["matches_recorded"], true, "{script}: {r}");
        for key in [
            "outcome",
            "attempts",
            "max_depth_mm",
            "time_to_flashback_s",
            "score",
        ] {
            assert_eq!(r[key], v[key], "{script}: {key}");
        }
    }
}

#[test]
fn a_killed_run_leaves_a_readable_log() {
    let out = tempfile::tempdir().unwrap();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_clem"))
        .args([
            "sim",
            "--headless",
            "--script",
            &example("infraclavicular.toml"),
            "--out",
        ])
        .arg(out.path())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let log = out.path().join("session.jsonl");
    // Kill it mid-run, once the servo is running.
    common::wait_until_running(&log);
    child.kill().unwrap();
    child.wait().unwrap();
    let read = clem_sim::read_log(&log).unwrap();
    assert!(read.ticks.len() > 500, "{} ticks", read.ticks.len());
    assert!(read.summary.is_none());
    assert_eq!(read.gaps, 0);
    let r = json(&clem(&["sim", "--replay", log.to_str().unwrap(), "--json"]));
    assert_eq!(r["ticks"].as_u64().unwrap() as usize, read.ticks.len());
    assert!(r["matches_recorded"].is_null());
}

#[test]
fn bad_scripts_and_scenes_are_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let unknown = write(
        "unknown.toml",
        "[[step]]\naction = 'insert'\nentry = 'insertion_site'\naim = 'liver'\n",
    );
    fails(
        &["sim", "--headless", "--script", &unknown],
        &["liver", "unknown landmark"],
    );
    let malformed = write("bad.toml", "[[step]]\naction = 'insert'\nentry = \n");
    fails(
        &["sim", "--headless", "--script", &malformed],
        &["bad.toml", "line 3"],
    );
    fails(
        &["sim", "--headless", "--script", "/no/such.toml"],
        &["/no/such.toml"],
    );
    // A scene without a skin.
    let scene = dir.path().join("scene");
    std::fs::create_dir(&scene).unwrap();
    let mesh = clem_geom::TriMesh::planar_grid(3, 3, 1.0).unwrap();
    clem_io::write_mesh(
        &scene.join("bone.ply"),
        &mesh,
        clem_io::MeshFormat::PlyBinary,
    )
    .unwrap();
    std::fs::write(
        scene.join("scene.toml"),
        "[[tissue]]\nname = 'bone'\nrole = 'bone'\nmesh = 'bone.ply'\n",
    )
    .unwrap();
    let ok = write(
        "ok.toml",
        "[[step]]\naction = 'insert'\nentry = [0, 0, 0]\naim = [0, 1, 0]\n",
    );
    fails(
        &[
            "sim",
            "--headless",
            "--script",
            &ok,
            "--scene",
            scene.to_str().unwrap(),
        ],
        &["no tissue with role skin"],
    );
    fails(&["sim", "--replay", &ok], &["ok.toml"]);
}

/// A script of about a second: the needle 5 mm past the insertion site at 50 mm/s.
const SHORT: &str = "[[step]]\naction = 'insert'\nentry = 'insertion_site'\naim = 'vein_target'\n\
                     speed_mm_s = 50.0\ndepth_mm = 5.0\n";

fn write(dir: &std::path::Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

#[test]
fn scripts_out_of_limits_are_refused_naming_the_step() {
    let dir = tempfile::tempdir().unwrap();
    let insert = |fields: &str| {
        format!(
            "[[step]]\naction = 'insert'\nentry = 'insertion_site'\naim = 'vein_target'\n{fields}\n"
        )
    };
    for (name, text, expected) in [
        (
            "slow.toml",
            format!("{SHORT}{}", insert("speed_mm_s = 1e-300")),
            "script: step 2: speed_mm_s 1e-300 is outside 0.01–500 mm/s",
        ),
        (
            "fast.toml",
            insert("speed_mm_s = 1e4"),
            "script: step 1: speed_mm_s 10000 is outside 0.01–500 mm/s",
        ),
        (
            "far.toml",
            "[[step]]\naction = 'insert'\nentry = [1000000, 0, 0]\naim = 'vein_target'\n"
                .to_owned(),
            "script: step 1: entry [1000000.0, 0.0, 0.0] mm is not within 50 mm of the skin",
        ),
        (
            "nan.toml",
            "[[step]]\naction = 'insert'\nentry = 'insertion_site'\naim = [nan, 0, 0]\n".to_owned(),
            "script: step 1: aim [NaN, 0, 0] has a coordinate that is not a finite number",
        ),
        (
            "two-hours.toml",
            insert("speed_mm_s = 0.01\ndepth_mm = 57"),
            "script: the planned run lasts 7200.4 s (2.00 h), longer than the 3600 s allowed; \
             pass --max-duration-s 7201 (or more) to run it",
        ),
    ] {
        let path = write(dir.path(), name, &text);
        let out = dir.path().join(format!("{name}.out"));
        let line = fails(
            &[
                "sim",
                "--headless",
                "--script",
                &path,
                "--out",
                out.to_str().unwrap(),
            ],
            &[],
        );
        assert_eq!(line, format!("clem: error: {path}: {expected}"));
        assert!(
            !out.exists(),
            "{name}: nothing is written for a refused script"
        );
    }
}

#[test]
fn max_duration_s_sets_the_longest_run_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let short = write(dir.path(), "short.toml", SHORT);
    fails(
        &[
            "sim",
            "--headless",
            "--script",
            &short,
            "--max-duration-s",
            "0.5",
        ],
        &[
            "the planned run lasts 0.8 s",
            "longer than the 0.5 s allowed",
            "--max-duration-s 1 (or more)",
        ],
    );
    for bad in ["0", "-3", "nan", "inf"] {
        fails(
            &[
                "sim",
                "--headless",
                "--script",
                &short,
                &format!("--max-duration-s={bad}"),
            ],
            // 0 and -3 are refused by the run ("a positive number of seconds"), nan and inf
            // already by the parser ("not a finite number").
            &["--max-duration-s", bad],
        );
    }
    let v = json(&clem(&[
        "sim",
        "--headless",
        "--script",
        &short,
        "--max-duration-s",
        "1",
        "--device",
        "virtual",
        "--json",
    ]));
    assert!(v["servo"]["ticks"].as_u64().unwrap() > 500, "{v}");
}

#[test]
fn options_a_run_without_a_window_cannot_use_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let short = write(dir.path(), "short.toml", SHORT);
    let headless = |extra: &[&str]| {
        let mut args = vec!["sim", "--headless", "--script", short.as_str()];
        args.extend_from_slice(extra);
        args.iter().map(|s| (*s).to_owned()).collect::<Vec<_>>()
    };
    let replay = |extra: &[&str]| {
        let mut args = vec!["sim", "--replay", "session.jsonl"];
        args.extend_from_slice(extra);
        args.iter().map(|s| (*s).to_owned()).collect::<Vec<_>>()
    };
    // An unknown device is refused as the window refuses it.
    let window = fails(&["sim", "--device", "nonsense"], &["--device 'nonsense'"]);
    for args in [
        headless(&["--device", "nonsense"]),
        replay(&["--device", "nonsense"]),
    ] {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        assert_eq!(fails(&args, &[]), window);
    }
    // A real device with a script (a driver, not the script, would move it).
    let args = headless(&["--device", "udp:127.0.0.1:47000"]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    fails(
        &args,
        &["--device udp:127.0.0.1:47000", "instead of --script"],
    );
    for (args, expected) in [
        (
            replay(&["--device", "openhaptics"]),
            "--device openhaptics has no effect with --replay (the recorded tool states are \
             replayed); leave it out",
        ),
        (
            headless(&["--stereo", "anaglyph"]),
            "--stereo has no effect with --headless (no window); leave it out",
        ),
        (
            replay(&["--stereo", "mono"]),
            "--stereo has no effect with --replay (no window); leave it out",
        ),
        (
            headless(&["--skin-opacity", "0.3"]),
            "--skin-opacity has no effect with --headless (no window); leave it out",
        ),
        (
            replay(&["--skin-opacity", "1"]),
            "--skin-opacity has no effect with --replay (no window); leave it out",
        ),
        (
            replay(&["--out", "dir"]),
            "--out dir has no effect with --replay (a replay writes nothing); leave it out",
        ),
    ] {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        assert_eq!(fails(&args, &[]), format!("clem: error: {expected}"));
    }
}

#[test]
fn a_replay_that_differs_from_its_summary_fails_after_printing() {
    let dir = tempfile::tempdir().unwrap();
    let short = write(dir.path(), "short.toml", SHORT);
    let out = dir.path().join("run");
    let v = json(&clem(&[
        "sim",
        "--headless",
        "--script",
        &short,
        "--out",
        out.to_str().unwrap(),
        "--fast",
        "--json",
    ]));
    let log = out.join("session.jsonl");
    let log_arg = log.to_str().unwrap();
    let r = json(&clem(&["sim", "--replay", log_arg, "--json"]));
    assert_eq!(r["matches_recorded"], true, "{r}");
    // Tamper with the recorded summary (the last line): a deeper needle than the ticks give.
    let text = std::fs::read_to_string(&log).unwrap();
    let (ticks, summary) = text.trim_end().rsplit_once('\n').unwrap();
    let mut summary: serde_json::Value = serde_json::from_str(summary).unwrap();
    assert_eq!(summary["kind"], "summary");
    assert_eq!(summary["max_depth_mm"], v["max_depth_mm"]);
    summary["max_depth_mm"] = serde_json::json!(v["max_depth_mm"].as_f64().unwrap() + 1.0);
    std::fs::write(&log, format!("{ticks}\n{summary}\n")).unwrap();
    let expected = format!(
        "clem: error: {log_arg}: the replay differs from the recorded summary in: max_depth_mm"
    );
    let r = clem(&["sim", "--replay", log_arg, "--json"]);
    assert_ne!(r.code, 0);
    assert_eq!(r.stderr.trim_end(), expected);
    let printed: serde_json::Value = serde_json::from_str(r.stdout.trim()).unwrap();
    assert_eq!(printed["matches_recorded"], false);
    assert_eq!(printed["max_depth_mm"], v["max_depth_mm"]);
    let r = clem(&["sim", "--replay", log_arg]);
    assert_ne!(r.code, 0);
    assert!(
        r.stdout.contains("DIFFERS from the recorded summary"),
        "{}",
        r.stdout
    );
    assert_eq!(r.stderr.trim_end(), expected);
}

#[cfg(target_os = "linux")]
#[test]
fn a_full_disk_stops_the_run_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let short = write(dir.path(), "short.toml", SHORT);
    let out = dir.path().join("run");
    std::fs::create_dir(&out).unwrap();
    let log = out.join("session.jsonl");
    std::os::unix::fs::symlink("/dev/full", &log).unwrap();
    let line = fails(
        &[
            "sim",
            "--headless",
            "--script",
            &short,
            "--out",
            out.to_str().unwrap(),
        ],
        &[],
    );
    assert_eq!(
        line,
        format!(
            "clem: error: recording to {} failed: No space left on device (os error 28)",
            log.display()
        )
    );
    assert!(!out.join("result.json").exists());
}
