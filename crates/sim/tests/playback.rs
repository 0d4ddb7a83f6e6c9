//! A recorded procedure played back through `PlaybackDevice` in a `LiveSession` (what the
//! window's replay runs): on the simulated clock it repeats the recording, tick for tick, on
//! each example script: every metric the recording has (outcome, attempts, score, angles,
//! depth, time to flashback, near misses).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clem_anatomy::{Scene, builtin_scene};
use clem_sim::{
    HeadlessOptions, LiveClock, LiveOptions, LiveSession, PlaybackDevice, Script, SessionConfig,
    read_log, run_simulated,
};

fn scene() -> Scene {
    builtin_scene(None).unwrap().0
}

#[test]
fn a_played_back_log_repeats_the_recorded_procedure() {
    let scene = scene();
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
