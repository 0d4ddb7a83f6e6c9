//! A recorded procedure played back through `PlaybackDevice` in a `LiveSession` (what the
//! window's replay runs): on the simulated clock it repeats the recording, tick for tick, on
//! each example script: every metric the recording has (outcome, attempts, score, angles,
//! depth, time to flashback, near misses).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::phantom;
use clem_sim::script::Script;
use clem_sim::{
    HeadlessOptions, LiveClock, LiveOptions, LiveSession, PlaybackDevice, SessionConfig, read_log,
    run_simulated,
};

#[test]
fn a_played_back_log_repeats_the_recorded_procedure() {
    let scene = phantom().clone();
    let dir = tempfile::tempdir().unwrap();
    for name in ["infraclavicular", "artery", "too-deep-pleura"] {
        let text = std::fs::read_to_string(format!("../../examples/{name}.toml")).unwrap();
        let script = Script::parse(&text).unwrap();
        let path = dir.path().join(format!("{name}.jsonl"));
        let options = HeadlessOptions {
            log: Some(path.clone()),
            ..HeadlessOptions::default()
        };
        let recorded = run_simulated(&scene, &script, SessionConfig::shipped().unwrap(), &options)
            .unwrap()
            .metrics;
        let log = read_log(&path).unwrap();
        let device = PlaybackDevice::new(&log, options.device.capabilities.clone()).unwrap();
        let duration_s = device.duration_s();
        assert_eq!(device.ticks(), log.ticks.len());
        let mut live = LiveSession::start(
            &scene,
            Box::new(device),
            SessionConfig::shipped().unwrap(),
            LiveOptions {
                clock: LiveClock::Simulated,
                ..LiveOptions::default()
            },
        )
        .unwrap();
        let frames = (duration_s * 60.0).ceil() as usize;
        for f in 1..=frames {
            live.advance_to(f as f64 / 60.0);
            live.drain_ticks(|_, _| {});
            live.frame().unwrap();
        }
        let played = live.finish(|_, _| {}).unwrap().metrics;
        println!(
            "{name}: recorded {} (score {}, {} attempts, {:.2} mm), played back {} (score {}, \
             {} attempts, {:.2} mm)",
            recorded.outcome().name(),
            recorded.score(),
            recorded.attempts,
            recorded.max_depth_mm,
            played.outcome().name(),
            played.score(),
            played.attempts,
            played.max_depth_mm
        );
        assert_eq!(played.outcome(), recorded.outcome(), "{name}");
        assert_eq!(played.attempts, recorded.attempts, "{name}");
        assert_eq!(played.score(), recorded.score(), "{name}");
        assert!(
            (played.max_depth_mm - recorded.max_depth_mm).abs() < 1e-9,
            "{name}: {} vs {} mm",
            played.max_depth_mm,
            recorded.max_depth_mm
        );
        // Every metric but the session's length (the playback runs to the next frame after
        // the last recorded tick).
        let (mut a, mut b) = (played.to_json(), recorded.to_json());
        let (ta, tb) = (a["time_s"].take(), b["time_s"].take());
        assert_eq!(a, b, "{name}");
        assert!(
            ta.as_f64() >= tb.as_f64(),
            "{name}: {ta} s played, {tb} s recorded"
        );
    }
}

/// A script's `probe` steps are kept in the session log at their times, with their point,
/// plane and press, for a replay to show the images; the needle's procedure is unchanged.
#[test]
fn a_scripts_probe_steps_are_kept_in_the_log() {
    let scene = phantom().clone();
    let dir = tempfile::tempdir().unwrap();
    let insert = std::fs::read_to_string("../../examples/infraclavicular.toml").unwrap();
    let with_probe = format!(
        "[[step]]\naction = \"probe\"\nentry = \"insertion_site\"\nentry_offset_mm = [-15, 0, 5]\n\
         plane = \"short\"\npress_mm = 4\n\n{insert}\n[[step]]\naction = \"probe\"\n\
         entry = \"insertion_site\"\nplane = \"needle\"\n"
    );
    let run = |text: &str, name: &str| {
        let path = dir.path().join(name);
        let options = HeadlessOptions {
            log: Some(path.clone()),
            ..HeadlessOptions::default()
        };
        let script = Script::parse(text).unwrap();
        let metrics = run_simulated(&scene, &script, SessionConfig::shipped().unwrap(), &options)
            .unwrap()
            .metrics;
        (metrics, read_log(&path).unwrap())
    };
    let (plain, plain_log) = run(&insert, "plain.jsonl");
    assert!(plain_log.probes.is_empty());
    // The placements cross from the frame side to the recorder beside the servo's records:
    // run it several times, every run keeps them and its summary.
    for k in 0..4 {
        let (_, log) = run(&with_probe, &format!("probe{k}.jsonl"));
        assert!(!log.probes.is_empty(), "run {k}: no probe line");
        assert!(log.summary.is_some(), "run {k}: no summary");
    }
    let (probed, log) = run(&with_probe, "probe.jsonl");
    assert_eq!(probed.to_json()["outcome"], plain.to_json()["outcome"]);
    let site = scene
        .landmark(clem_scene::landmark::INSERTION_SITE)
        .unwrap();
    assert!(!log.probes.is_empty(), "no probe line in the log");
    let first = log.probes[0];
    assert!(first.t_s < 0.05, "placed at {} s", first.t_s);
    assert!(
        first
            .at_mm
            .distance(site + clem_geom::DVec3::new(-15.0, 0.0, 5.0))
            < 1e-9
    );
    assert_eq!(first.plane, clem_sim::ProbePlane::Short);
    assert!((first.press_mm - 4.0).abs() < 1e-12);
    // The second placement comes after the insertion; the run may end at its outcome first.
    if let Some(second) = log.probes.get(1) {
        assert_eq!(second.plane, clem_sim::ProbePlane::Needle);
        assert!(second.t_s > first.t_s);
    }
    let shown = clem_sim::placement_at(&log.probes, 1.0).unwrap();
    assert_eq!(shown.plane, clem_sim::ProbePlane::Short);
}
