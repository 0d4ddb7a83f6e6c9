//! The force trace of headless runs through the real servo thread (the frame loop pairs the
//! servo's states with the session's facts across threads, so the run is repeated): one row
//! per tick, each event of the session's log exactly once and at its force, and a trace that
//! cannot be written stops the run with one line naming it.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::phantom;
use clem_sim::script::Script;
use clem_sim::{HeadlessOptions, SessionConfig, TraceEvent, read_log, read_trace, run_headless};
use std::path::PathBuf;

/// The needle from the insertion site towards the vein at 20 mm/s, 12 mm deep (through the
/// skin).
fn insertion() -> Script {
    Script::parse(
        "[[step]]\naction = 'insert'\nentry = 'insertion_site'\naim = 'vein_target'\n\
         speed_mm_s = 20.0\ndepth_mm = 12.0\n",
    )
    .unwrap()
}

#[test]
fn every_tick_is_a_row_and_every_logged_event_is_in_the_trace_once_at_its_force() {
    let dir = tempfile::tempdir().unwrap();
    for run in 0..5 {
        let trace = dir.path().join(format!("trace-{run}.csv"));
        let log = dir.path().join(format!("session-{run}.jsonl"));
        let options = HeadlessOptions {
            log: Some(log.clone()),
            trace: Some(trace.clone()),
            ..HeadlessOptions::default()
        };
        let result = run_headless(
            phantom(),
            &insertion(),
            SessionConfig::shipped().unwrap(),
            &options,
        )
        .unwrap();
        let summary = result.trace.unwrap();
        let rows = read_trace(&trace).unwrap();
        assert_eq!(summary.rows, rows.len() as u64, "run {run}");
        assert_eq!(summary.missing_facts, 0, "run {run}");
        let ticks = result.servo.ticks;
        assert!(
            summary.rows <= ticks && ticks - summary.rows <= 5,
            "run {run}: {} rows, {ticks} ticks",
            summary.rows
        );
        assert!(
            rows.windows(2).all(|w| w[1].time_s > w[0].time_s),
            "run {run}"
        );

        // The session's own record of its events (the log) against the trace's.
        let log = read_log(&log).unwrap();
        let logged = |prefix: &'static str| {
            log.events
                .iter()
                .filter(move |(_, e)| e.starts_with(prefix))
        };
        let traced =
            |event: TraceEvent| rows.iter().filter(move |r| r.events().any(|e| e == event));
        assert_eq!(
            traced(TraceEvent::SkinContact).count(),
            logged("skin_contact").count(),
            "run {run}"
        );
        let skin = TraceEvent::Puncture(clem_scene::TissueRole::Skin);
        assert_eq!(traced(skin).count(), 1, "run {run}");
        assert_eq!(logged("skin_puncture").count(), 1, "run {run}");
        // "skin_puncture at F N": the trace's tissue force on that row is F.
        let (_, text) = logged("skin_puncture").next().unwrap();
        let logged_n: f64 = text
            .trim_start_matches("skin_puncture at ")
            .trim_end_matches(" N")
            .parse()
            .unwrap();
        let row = traced(skin).next().unwrap();
        assert!(
            (row.force_n - logged_n).abs() < 2e-3,
            "run {run}: trace {} N, log {logged_n} N",
            row.force_n
        );
        let contact = rows
            .iter()
            .position(|r| r.events().any(|e| e == TraceEvent::SkinContact))
            .unwrap();
        let puncture = rows.iter().position(|r| r.is_puncture()).unwrap();
        assert!(contact < puncture, "run {run}");
        // Tenting: the depth grows from the contact to the puncture, the force with it.
        assert!(rows[puncture].depth_mm > rows[contact + 1].depth_mm);
        assert!(rows[puncture].force_n > rows[contact + 1].force_n);
    }
}

#[cfg(target_os = "linux")]
#[test]
fn a_trace_on_a_full_disk_stops_the_run_with_one_line() {
    let options = HeadlessOptions {
        trace: Some(PathBuf::from("/dev/full")),
        ..HeadlessOptions::default()
    };
    let e = run_headless(
        phantom(),
        &insertion(),
        SessionConfig::shipped().unwrap(),
        &options,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.starts_with("cannot write the trace /dev/full: No space left on device"),
        "{e}"
    );
    assert!(!e.contains('\n'));
}
