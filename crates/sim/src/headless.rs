//! Headless runs: a script drives a virtual device through the real 1 kHz servo thread while
//! this thread plays the frame loop (deforming the skin at 60 Hz); and replays of recorded
//! sessions. A run can write the force trace (`HeadlessOptions::trace`, [`crate::trace`]).

use crate::SimError;
use crate::headless_run::HeadlessRun;
use crate::mapping::HapticMapping;
use crate::metrics::Metrics;
use crate::record::Log;
use crate::script::{MAX_DURATION_S, Script};
use crate::session::{Session, SessionConfig};
use clem_anatomy::Scene;
use clem_geom::DVec3;
use clem_haptics::{
    HapticDevice, SafetyLog, SafetyMode, Servo, ServoConfig, ServoHandle, ServoStats, VirtualClock,
    VirtualDevice, VirtualDeviceConfig,
};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Room in the recorder's channel, records (about 65 s of ticks at 1 kHz).
pub(crate) const RECORD_CHANNEL: usize = 1 << 16;

/// Room for the servo's per-tick states between two frames (about 4 s at 1 kHz; a frame
/// drains them all).
const SERVO_RECORDS: usize = 1 << 12;

/// How a headless run is made.
#[derive(Debug, Clone)]
pub struct HeadlessOptions {
    /// Write the session log here (JSON Lines).
    pub log: Option<PathBuf>,
    /// Write the force trace here (CSV, one row per servo tick: [`crate::trace`]).
    pub trace: Option<PathBuf>,
    /// What names the scene in the log (`"builtin"` or its folder).
    pub scene_label: String,
    /// The servo.
    pub servo: ServoConfig,
    /// The simulated device and hand.
    pub device: VirtualDeviceConfig,
    /// Frame rate of the frame loop that deforms the skin, Hz.
    pub frame_hz: f64,
    /// Keep running this long after an outcome, s (the needle stays put).
    pub linger_s: f64,
    /// Refuse a script whose plan lasts longer than this, s ([`MAX_DURATION_S`] by default).
    pub max_duration_s: f64,
}

impl Default for HeadlessOptions {
    fn default() -> Self {
        Self {
            log: None,
            trace: None,
            scene_label: "builtin".to_owned(),
            servo: ServoConfig::default(),
            device: VirtualDeviceConfig::default(),
            frame_hz: 60.0,
            linger_s: 0.1,
            max_duration_s: MAX_DURATION_S,
        }
    }
}

/// What a headless run gives.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The session's metrics.
    pub metrics: Metrics,
    /// The servo's statistics.
    pub servo: ServoStats,
    /// What the servo's safety did, from every tick's state.
    pub safety: SafetyLog,
    /// Frames the frame loop drew (deformed).
    pub frames: u64,
    /// Median time of a frame's skin deformation, µs.
    pub deform_p50_us: f64,
    /// Records the recorder could not keep (0 for an exact replay).
    pub dropped_records: u64,
    /// The log written, if any.
    pub log: Option<PathBuf>,
    /// The trace written, if any.
    pub trace: Option<TraceSummary>,
    /// Whether the servo thread got the OS's real-time scheduling policy.
    pub realtime_priority: bool,
    /// How the session's forces were rendered on the device.
    pub mapping: HapticMapping,
}

/// The force trace a run wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceSummary {
    /// The CSV file.
    pub path: PathBuf,
    /// Rows written: one per servo tick the frame loop received.
    pub rows: u64,
    /// Ticks whose session facts did not reach the trace (their row repeats the tick before's).
    pub missing_facts: u64,
}

/// The configuration text a log's header carries (a replay must use the same).
pub fn config_text(config: &SessionConfig) -> String {
    format!("{config:?}")
}

/// Runs `script` on `scene` in real time.
///
/// A plan longer than `options.max_duration_s` is refused before anything starts. When writing
/// the log fails mid-run, the servo's watchdog ramps the force to zero, the run stops (within
/// [`FLUSH_EVERY`](crate::record::FLUSH_EVERY) and the ramp's duration of the failed write)
/// and the error is [`SimError::Recording`].
pub fn run_headless(
    scene: &Scene,
    script: &Script,
    config: SessionConfig,
    options: &HeadlessOptions,
) -> Result<RunResult, SimError> {
    let (device, duration_s) = scripted_device(scene, script, options, VirtualClock::Real)?;
    run_device(scene, device, config, options, duration_s + 0.5, true)
}

/// The virtual device of `options` on `clock`, its hand moved along `script`'s plan on
/// `scene` (refused when longer than `options.max_duration_s`), and the plan's duration, s.
pub(crate) fn scripted_device(
    scene: &Scene,
    script: &Script,
    options: &HeadlessOptions,
    clock: VirtualClock,
) -> Result<(VirtualDevice, f64), SimError> {
    let trajectory = script.plan(scene)?;
    trajectory.check_duration(options.max_duration_s)?;
    let duration_s = trajectory.duration_s();
    let device = VirtualDevice::scripted_poses(
        VirtualDeviceConfig {
            initial_position_mm: trajectory.start_mm(),
            clock,
            ..options.device.clone()
        },
        move |t| trajectory.at(t),
    );
    Ok((device, duration_s))
}

/// Runs the session on `scene` for `duration_s` with `device` (in the scene frame) moved by
/// whoever holds it, e.g. a driver on the UDP bridge: no script, the run does not stop at an
/// outcome. Recording and its failures as for [`run_headless`].
pub fn run_driven<D: HapticDevice + 'static>(
    scene: &Scene,
    device: D,
    config: SessionConfig,
    options: &HeadlessOptions,
    duration_s: f64,
) -> Result<RunResult, SimError> {
    if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= options.max_duration_s) {
        return Err(SimError::Config(format!(
            "a driven run of {duration_s} s: the duration must be positive and at most {} s",
            options.max_duration_s
        )));
    }
    run_device(scene, device, config, options, duration_s, false)
}

/// The servo on `device` with the session as its field, and this thread as the frame loop
/// (the skin deformed at `frame_hz`), for at most `until_s` or, with `stop_at_outcome`, until
/// `linger_s` after the outcome.
fn run_device<D: HapticDevice + 'static>(
    scene: &Scene,
    device: D,
    config: SessionConfig,
    options: &HeadlessOptions,
    until_s: f64,
    stop_at_outcome: bool,
) -> Result<RunResult, SimError> {
    // The forces are mapped for the device that renders them (its own limits).
    let capabilities = device.capabilities();
    let (mut run, field) = HeadlessRun::start(scene, config, capabilities, options)?;
    let servo_config = ServoConfig {
        record_capacity: SERVO_RECORDS,
        record_every_ticks: 1,
        ..options.servo
    };
    let mut handle = Servo::spawn(device, field, servo_config)?;
    let servo_states = handle.take_records();
    let frame = Duration::from_secs_f64(1.0 / options.frame_hz.clamp(1.0, 1000.0));
    let start = Instant::now();
    let mut finished_at = None;
    while handle.is_running() {
        for state in servo_states.iter().flat_map(|rx| rx.try_iter()) {
            run.observe(&state);
        }
        if run.recording_failed() {
            wait_for_zero_force(&mut handle, options.servo.safety.ramp_down_s);
            break;
        }
        if run.failed() {
            break;
        }
        let t = Instant::now();
        let snapshot = run.frame()?;
        let elapsed = start.elapsed().as_secs_f64();
        if stop_at_outcome && snapshot.metrics.finished() && finished_at.is_none() {
            finished_at = Some(elapsed);
        }
        let done_lingering = finished_at.is_some_and(|f| elapsed > f + options.linger_s);
        if done_lingering || elapsed > until_s {
            break;
        }
        std::thread::sleep(frame.saturating_sub(t.elapsed()));
    }
    let realtime_priority = handle.realtime_priority();
    let report = handle.stop()?;
    for state in servo_states.iter().flat_map(|rx| rx.try_iter()) {
        run.observe(&state);
    }
    // Dropping the field drops its record sender, so the recorder finishes.
    drop(report.field);
    run.finish(report.stats, realtime_priority)
}

/// Waits until the servo commands zero force with its watchdog stopped (the field reports
/// stale inputs, so the watchdog ramps over `ramp_down_s`), at most the ramp and 50 ms.
fn wait_for_zero_force(handle: &mut ServoHandle, ramp_down_s: f64) {
    let ramp_s = if ramp_down_s.is_finite() && ramp_down_s > 0.0 {
        ramp_down_s.min(1.0)
    } else {
        0.05
    };
    let deadline = Instant::now() + Duration::from_secs_f64(ramp_s + 0.05);
    while handle.is_running() && Instant::now() < deadline {
        let state = handle.state();
        let stopped = matches!(
            state.safety.mode,
            SafetyMode::Stopped | SafetyMode::EmergencyStop
        );
        if stopped && state.force_n == DVec3::ZERO {
            return;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Replays a log on `scene`: the recorded tool states and time steps through a new session
/// with `config`, which must be the one recorded. Returns the metrics, which equal the
/// recorded run's exactly when no record was dropped.
pub fn replay(scene: &Scene, log: &Log, config: SessionConfig) -> Result<Metrics, SimError> {
    if log.header.config != config_text(&config) {
        return Err(SimError::Config(
            "the log was recorded with a different session configuration".to_owned(),
        ));
    }
    let mut session = Session::new(scene, config)?;
    let mut restarts = log.contact_restarts.iter().peekable();
    for (i, (tool, dt)) in log.ticks.iter().enumerate() {
        let n = i as u64 + 1;
        if log.aborted_at == Some(n) {
            session.abort();
        }
        while restarts.next_if(|&&r| r <= n).is_some() {
            session.restart_contact();
        }
        session.tick(tool, *dt);
    }
    Ok(*session.metrics())
}
