//! The window's training records (issue 14 items 3 and 5): a procedure the window ends is
//! recorded through the same row as `clem sim --headless --trainee` writes, each attempt of a
//! live session gets its own closed log, and a database that cannot be written leaves one
//! clear message and the session log kept.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::recording::{
    FinishedProcedure, RecordsReply, RecordsWorker, RunInfo, record_finished, record_procedure,
};
use crate::tests::common::phantom;
use clem_haptics::{VirtualClock, VirtualDevice, VirtualDeviceConfig, VirtualTarget};
use clem_records::{Filter, Location, Records};
use clem_scene::landmark;
use clem_sim::needle::orientation_for;
use clem_sim::{LiveClock, LiveOptions, LiveSession, LogTarget, SessionConfig, read_log};
use std::path::Path;
use std::time::{Duration, Instant};

fn target(path: &Path) -> LogTarget {
    LogTarget {
        path: path.to_path_buf(),
        scene_label: "builtin".to_owned(),
    }
}

/// A window-like session on the simulated clock: the needle from 5 mm out of the insertion
/// site towards the vein target, 45 mm deep over 3 s (the vein is reached), then New attempt
/// (the next attempt logged to `second`), 0.5 s of it, and the window closed. Returns the
/// first attempt's metrics as JSON.
fn two_attempts(first: &Path, second: &Path) -> serde_json::Value {
    let scene = phantom();
    let entry = scene.landmark(landmark::INSERTION_SITE).unwrap();
    let aim = scene.landmark(landmark::VEIN_TARGET).unwrap();
    let into = (aim - entry).normalize();
    let device = VirtualDevice::scripted_poses(
        VirtualDeviceConfig {
            initial_position_mm: entry - 5.0 * into,
            clock: VirtualClock::Stepped { dt_s: 1e-3 },
            ..VirtualDeviceConfig::default()
        },
        move |t| VirtualTarget {
            position_mm: entry + (-5.0 + 50.0 * (t / 3.0).min(1.0)) * into,
            orientation: orientation_for(into),
            buttons: 0,
        },
    );
    let mut live = LiveSession::start(
        scene,
        Box::new(device),
        SessionConfig::shipped().unwrap(),
        LiveOptions {
            clock: LiveClock::Simulated,
            log: Some(target(first)),
            ..LiveOptions::default()
        },
    )
    .unwrap();
    for f in 1..=200 {
        live.advance_to(f as f64 / 60.0);
        live.frame().unwrap();
    }
    let metrics = live.snapshot().metrics;
    live.log_next_attempt(target(second));
    live.restart(scene, None).unwrap();
    let t0 = live.simulated_time_s().unwrap();
    for f in 1..=30 {
        live.advance_to(t0 + f as f64 / 60.0);
        live.frame().unwrap();
    }
    live.finish(|_, _| {}).unwrap();
    metrics.to_json()
}

fn run_info(trainee: &str) -> RunInfo {
    RunInfo {
        trainee: trainee.to_owned(),
        started_at: "2026-12-20T12:00:00Z".to_owned(),
        scene: "builtin".to_owned(),
        patient: None,
        device: "virtual".to_owned(),
        device_model: "touch".to_owned(),
    }
}

#[test]
fn a_window_procedure_is_the_row_a_headless_run_writes() {
    let dir = tempfile::tempdir().unwrap();
    let (first, second) = (dir.path().join("a1.jsonl"), dir.path().join("a2.jsonl"));
    let metrics = two_attempts(&first, &second);
    assert_eq!(metrics["outcome"], "success", "{metrics}");
    // Each attempt has its own closed log, with its summary.
    let log1 = read_log(&first).unwrap();
    let log2 = read_log(&second).unwrap();
    assert_eq!(log1.summary.as_ref().unwrap()["outcome"], "success");
    assert_eq!(log2.summary.as_ref().unwrap()["outcome"], "no_target");
    assert!(log1.ticks.len() > 3000 && log2.ticks.len() >= 500);

    let location = Location::Sqlite(dir.path().join("records.sqlite"));
    let params = serde_json::json!({"file": null, "needle": {"set": "needle"}});
    // The headless path: its summary (the metrics and the parameter sets), the log kept.
    let written = std::fs::read(&first).unwrap();
    let kept = dir.path().join("kept.jsonl");
    std::fs::copy(&first, &kept).unwrap();
    let mut summary = log1.summary.clone().unwrap();
    summary["params"] = params.clone();
    let headless =
        record_procedure(&location, &run_info("ann"), &summary, Some(&kept), true).unwrap();
    // The window's path: the summary read from the closed log.
    let window = record_finished(
        &location,
        &FinishedProcedure {
            run: run_info("ann"),
            params,
            log: first.clone(),
        },
    )
    .unwrap();
    assert!(!first.exists() && !kept.exists(), "temporary logs removed");
    let rows = Records::open(&location)
        .unwrap()
        .list(&Filter::trainee("ann"))
        .unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!((rows[0].id, rows[1].id), (headless, window));
    assert_eq!(rows[0].procedure, rows[1].procedure, "the same row");
    assert_eq!(rows[1].procedure.outcome, "success");
    assert!(rows[1].procedure.score > 0.0 && rows[1].procedure.attempts == 1);
    assert_eq!(rows[0].log_bytes, rows[1].log_bytes);
    assert!(rows[1].log_bytes.unwrap() > 1000);
    // The stored log is the one written, byte for byte.
    let stored = Records::open(&location)
        .unwrap()
        .log(window)
        .unwrap()
        .unwrap();
    assert_eq!(stored.jsonl, written);
}

#[test]
fn a_database_that_cannot_be_written_is_one_message_and_the_log_is_kept() {
    let dir = tempfile::tempdir().unwrap();
    // A folder where the database file should be: it cannot be opened as one.
    let db = dir.path().join("records.sqlite");
    std::fs::create_dir(&db).unwrap();
    let (first, second) = (dir.path().join("b1.jsonl"), dir.path().join("b2.jsonl"));
    two_attempts(&first, &second);
    let worker = RecordsWorker::start(Location::Sqlite(db.clone())).unwrap();
    worker.record(FinishedProcedure {
        run: run_info("bob"),
        params: serde_json::Value::Null,
        log: first.clone(),
    });
    let deadline = Instant::now() + Duration::from_secs(30);
    let reply: RecordsReply = loop {
        if let Some(r) = worker.poll().into_iter().next() {
            break r;
        }
        assert!(
            Instant::now() < deadline,
            "no answer from the records thread"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let RecordsReply::Failed(message) = reply else {
        panic!("expected a failure, got {reply:?}");
    };
    assert!(!message.contains('\n'), "{message}");
    assert!(
        message.contains("not recorded") && message.contains(&db.display().to_string()),
        "{message}"
    );
    assert!(
        message.contains(&first.display().to_string()),
        "names the kept log: {message}"
    );
    assert!(first.exists(), "the session log is kept");
    worker.finish();
}

/// The records thread crosses threads with the window: in a loop of fresh workers, procedures
/// recorded and histories asked in turn are answered in the order asked, each history holding
/// every procedure recorded before it, and `finish` (the window closing) waits for the last
/// answer; every temporary log is removed once its row is written.
#[test]
fn the_records_thread_answers_in_order_and_finish_waits_for_every_request() {
    let dir = tempfile::tempdir().unwrap();
    let (first, second) = (dir.path().join("c1.jsonl"), dir.path().join("c2.jsonl"));
    two_attempts(&first, &second);
    for round in 0..10 {
        let location = Location::Sqlite(dir.path().join(format!("r{round}.sqlite")));
        let worker = RecordsWorker::start(location).unwrap();
        let mut logs = Vec::new();
        for k in 0..4 {
            let log = dir.path().join(format!("r{round}-{k}.jsonl"));
            std::fs::copy(&first, &log).unwrap();
            worker.record(FinishedProcedure {
                run: run_info("cy"),
                params: serde_json::Value::Null,
                log: log.clone(),
            });
            worker.history("cy");
            logs.push(log);
        }
        // Some answers may be in while the window goes on; closing waits for the rest.
        let mut replies = worker.poll();
        replies.extend(worker.finish());
        assert_eq!(replies.len(), 8, "round {round}: {replies:?}");
        for (k, pair) in replies.chunks(2).enumerate() {
            let [
                RecordsReply::Recorded { id, trainee },
                RecordsReply::History { procedures, .. },
            ] = pair
            else {
                panic!("round {round}, request {k}: {pair:?}");
            };
            assert_eq!(trainee, "cy");
            assert_eq!(procedures.len(), k + 1, "round {round}");
            assert_eq!(procedures.last().map(|p| p.id), Some(*id), "round {round}");
        }
        assert!(
            logs.iter().all(|l| !l.exists()),
            "round {round}: logs removed"
        );
    }
}

/// The window's replay takes a log recorded with its own configuration and refuses, in one
/// line naming the file, one recorded with another (its header's hash).
#[test]
fn a_replay_needs_the_configuration_it_was_recorded_with() {
    let dir = tempfile::tempdir().unwrap();
    let (first, second) = (dir.path().join("a.jsonl"), dir.path().join("b.jsonl"));
    two_attempts(&first, &second);
    // As the live session holds it: the device's limits in place of the shipped ones.
    let shipped = SessionConfig {
        device: VirtualDeviceConfig::default().capabilities,
        ..SessionConfig::shipped().unwrap()
    };
    let log = crate::replay::read_replay_log(&first, &shipped).unwrap();
    assert!(log.ticks.len() > 3000, "{} ticks", log.ticks.len());
    let mut other = shipped.clone();
    other.skin.finger.stiffness_n_per_mm *= 2.0;
    let refused = crate::replay::read_replay_log(&first, &other).unwrap_err();
    let line = format!("{refused:#}");
    assert!(!line.contains('\n'), "{line}");
    assert!(
        line.contains("a.jsonl") && line.contains("another session configuration"),
        "{line}"
    );
}
