//! Recording headless runs on the built-in phantom: the summary is always in a finished run's
//! log, and a log that stops taking writes stops the run within the bound with the force the
//! servo commands ramped to zero.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::phantom;
use clem_haptics::{SafetyMode, Servo, ServoConfig, VirtualDevice, VirtualDeviceConfig};
use clem_sim::script::Script;
use clem_sim::{Header, Record};
use clem_sim::{
    HeadlessOptions, Recorder, Session, SessionConfig, read_log, run_headless, session_field,
};
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The needle from the insertion site towards the vein at `speed_mm_s`, `depth_mm` deep.
fn insertion(speed_mm_s: f64, depth_mm: f64) -> Script {
    Script::parse(&format!(
        "[[step]]\naction = 'insert'\nentry = 'insertion_site'\naim = 'vein_target'\n\
         speed_mm_s = {speed_mm_s}\ndepth_mm = {depth_mm}\n"
    ))
    .unwrap()
}

/// How long after the log stopped taking writes the run must have stopped, with the force at
/// zero: the bound is 100 ms (20 ms to see the failed write, the watchdog's 50 ms ramp); this
/// leaves a loaded CI machine some slack.
const STOP_BOUND: Duration = Duration::from_millis(300);

#[test]
fn a_recorded_run_always_keeps_its_summary() {
    let script = insertion(50.0, 5.0);
    let dir = tempfile::tempdir().unwrap();
    for run in 0..10 {
        let path = dir.path().join(format!("session-{run}.jsonl"));
        let options = HeadlessOptions {
            log: Some(path.clone()),
            ..HeadlessOptions::default()
        };
        let result = run_headless(
            phantom(),
            &script,
            SessionConfig::shipped().unwrap(),
            &options,
        )
        .unwrap();
        let log = read_log(&path).unwrap();
        assert_eq!(
            log.summary,
            Some(result.metrics.to_json()),
            "run {run}: the summary is missing or differs"
        );
        assert!(!log.truncated && log.gaps == 0, "run {run}");
    }
}

#[cfg(target_os = "linux")]
#[test]
fn a_log_on_a_full_disk_is_refused_before_the_servo_starts() {
    let options = HeadlessOptions {
        log: Some(PathBuf::from("/dev/full")),
        ..HeadlessOptions::default()
    };
    let e = run_headless(
        phantom(),
        &insertion(10.0, 60.0),
        SessionConfig::shipped().unwrap(),
        &options,
    )
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "recording to /dev/full failed: No space left on device (os error 28)"
    );
}

/// A named pipe at `path` (created with `mkfifo`): writes to it fail with EPIPE once its
/// reader closes it.
#[cfg(unix)]
fn fifo(path: &Path) {
    let made = std::process::Command::new("mkfifo")
        .arg(path)
        .status()
        .unwrap();
    assert!(made.success(), "mkfifo {}", path.display());
}

/// Reads the log written into the pipe at `path` until a tick whose force is over `force_n`
/// (the needle pressing the skin), then closes the pipe: the recorder's next write fails.
/// Returns when it closed it.
#[cfg(unix)]
fn close_when_pressing(path: PathBuf, force_n: f64) -> std::thread::JoinHandle<Instant> {
    std::thread::spawn(move || {
        let lines = std::io::BufReader::new(std::fs::File::open(&path).unwrap()).lines();
        for line in lines {
            let v: serde_json::Value = serde_json::from_str(&line.unwrap()).unwrap();
            let pressing = v["kind"] == "tick"
                && v["f"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|c| c.as_f64().unwrap().powi(2))
                    .sum::<f64>()
                    .sqrt()
                    > force_n;
            if pressing {
                // Returning drops the reader: the pipe has no reader from here on.
                return Instant::now();
            }
        }
        panic!("the log ended before the needle pressed with {force_n} N");
    })
}

#[cfg(unix)]
#[test]
fn a_log_that_fails_mid_run_stops_the_run_within_the_bound() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.jsonl");
    fifo(&path);
    let reader = close_when_pressing(path.clone(), 0.3);
    let options = HeadlessOptions {
        log: Some(path.clone()),
        ..HeadlessOptions::default()
    };
    let e = run_headless(
        phantom(),
        &insertion(10.0, 60.0),
        SessionConfig::shipped().unwrap(),
        &options,
    )
    .unwrap_err();
    let ended = Instant::now();
    let closed = reader.join().unwrap();
    let took = ended - closed;
    eprintln!("the run stopped {took:?} after the log's reader closed");
    assert!(
        took < STOP_BOUND,
        "the run stopped {took:?} after the failure"
    );
    assert_eq!(
        e.to_string(),
        format!(
            "recording to {} failed: Broken pipe (os error 32)",
            path.display()
        )
    );
}

/// The servo side of the same: with the field watching the recorder, the force the servo
/// commands ramps from the needle's pressing force to zero and stays there.
#[cfg(unix)]
#[test]
fn a_failed_log_ramps_the_commanded_force_to_zero() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.jsonl");
    fifo(&path);
    let reader = close_when_pressing(path.clone(), 0.3);
    let config = SessionConfig::shipped().unwrap();
    let header = Header::new("builtin", &config).unwrap();
    let trajectory = insertion(10.0, 60.0).plan(phantom()).unwrap();
    let (records_tx, records_rx) = crossbeam_channel::bounded::<Record>(1 << 16);
    let (_summary_tx, summary_rx) = crossbeam_channel::bounded(1);
    let recorder = Recorder::start(&path, &header, records_rx, summary_rx).unwrap();
    let (mut field, _view) =
        session_field(Session::new(phantom(), config).unwrap(), Some(records_tx));
    field.watch_recorder(recorder.failure_flag());
    let device = VirtualDevice::scripted_poses(
        VirtualDeviceConfig {
            initial_position_mm: trajectory.start_mm(),
            ..VirtualDeviceConfig::default()
        },
        move |t| trajectory.at(t),
    );
    let mut handle = Servo::spawn(device, field, ServoConfig::default()).unwrap();
    // The commanded force, sampled until STOP_BOUND after the reader closed the pipe.
    let mut samples = Vec::new();
    let closed = loop {
        samples.push((Instant::now(), handle.state()));
        if reader.is_finished() {
            break reader.join().unwrap();
        }
        assert!(handle.is_running());
        std::thread::sleep(Duration::from_micros(200));
    };
    while closed.elapsed() < STOP_BOUND {
        samples.push((Instant::now(), handle.state()));
        std::thread::sleep(Duration::from_micros(200));
    }
    handle.stop().unwrap();
    assert!(recorder.failed());
    assert_eq!(
        recorder.finish().unwrap_err().to_string(),
        format!(
            "recording to {} failed: Broken pipe (os error 32)",
            path.display()
        )
    );
    let at_close = samples.iter().rev().find(|(t, _)| *t <= closed).unwrap().1;
    assert!(
        at_close.force_n.length() > 0.2 && at_close.safety.is_normal(),
        "the needle pressed when the log failed: {at_close:?}"
    );
    let after: Vec<_> = samples.iter().filter(|(t, _)| *t > closed).collect();
    let zero = after
        .iter()
        .position(|(_, s)| s.safety.mode == SafetyMode::Stopped)
        .expect("the watchdog ramped the force to zero within the bound");
    eprintln!(
        "the commanded force was zero {:?} after the log's reader closed",
        after[zero].0 - closed
    );
    // The ramp only decreases the force, and from its end on the servo commands none.
    let ramp = after
        .iter()
        .position(|(_, s)| s.safety.mode == SafetyMode::RampingDown)
        .expect("a sample of the ramp");
    for pair in after[ramp..=zero].windows(2) {
        assert!(pair[1].1.force_n.length() <= pair[0].1.force_n.length() + 1e-12);
    }
    for (t, s) in &after[zero..] {
        assert_eq!(
            s.force_n,
            clem_geom::DVec3::ZERO,
            "{:?} after the failure",
            *t - closed
        );
    }
}
