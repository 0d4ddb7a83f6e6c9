use crate::SimError;
use crate::live::{LiveClock, LiveEnd, LiveOptions, LiveSession, LogTarget, SIMULATED_TICK_S};
use crate::mapping::HapticMapping;
use crate::metrics::Metrics;
use crate::probe::ProbePlacement;
use crate::record::{Log, config_hash};
use crate::script::{MAX_DURATION_S, Script};
use crate::session::{Session, SessionConfig};
use crate::trace::{TraceFile, TraceRow};
use clem_haptics::{
    HapticDevice, SafetyLog, ServoConfig, ServoState, ServoStats, VirtualClock, VirtualDevice,
    VirtualDeviceConfig,
};
use clem_scene::Scene;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// How a headless run is made.
#[derive(Debug, Clone)]
pub struct HeadlessOptions {
    /// Write the session log here (JSON Lines).
    pub log: Option<PathBuf>,
    /// Write the force trace here (CSV, one row per servo tick: [`crate::TraceRow`]).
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

/// Runs `script` on `scene` in real time.
///
/// A plan longer than `options.max_duration_s` is refused before anything starts. When writing
/// the log fails mid-run, the servo's watchdog ramps the force to zero, the run stops (within
/// [`FLUSH_EVERY`](crate::record::FLUSH_EVERY) and the ramp's duration of the failed write)
/// and the error is [`SimError::Recording`].
///
/// Headless runs: a script drives a virtual device through the real 1 kHz servo thread while
/// this thread plays the frame loop (deforming the skin at 60 Hz); and replays of recorded
/// sessions. A run can write the force trace (`HeadlessOptions::trace`, [`crate::TraceRow`]).
pub fn run_headless(
    scene: &Scene,
    script: &Script,
    config: SessionConfig,
    options: &HeadlessOptions,
) -> Result<RunResult, SimError> {
    run_scripted(scene, script, config, options, LiveClock::RealTime)
}

/// `script` on `scene` through the virtual device of `options`, its hand moved along the
/// script's plan (refused when longer than `options.max_duration_s`) on `clock`: in real time
/// ([`run_headless`]) or on exact simulated ticks ([`crate::run_simulated`]). The run ends
/// `linger_s` after the outcome, or 0.5 s after the plan's end.
pub(crate) fn run_scripted(
    scene: &Scene,
    script: &Script,
    config: SessionConfig,
    options: &HeadlessOptions,
    clock: LiveClock,
) -> Result<RunResult, SimError> {
    let trajectory = script.plan(scene)?;
    trajectory.check_duration(options.max_duration_s)?;
    let run = RunLength {
        until_s: trajectory.duration_s() + 0.5,
        stop_at_outcome: true,
    };
    let probes = trajectory.probes().to_vec();
    let device = VirtualDevice::scripted_poses(
        VirtualDeviceConfig {
            initial_position_mm: trajectory.start_mm(),
            clock: match clock {
                LiveClock::RealTime => VirtualClock::Real,
                LiveClock::Simulated => VirtualClock::Stepped {
                    dt_s: SIMULATED_TICK_S,
                },
            },
            ..options.device.clone()
        },
        move |t| trajectory.at(t),
    );
    run_device(
        scene,
        Box::new(device),
        config,
        options,
        run,
        clock,
        &probes,
    )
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
    let run = RunLength {
        until_s: duration_s,
        stop_at_outcome: false,
    };
    run_device(
        scene,
        Box::new(device),
        config,
        options,
        run,
        LiveClock::RealTime,
        &[],
    )
}

/// The servo on `device` with the session as its field ([`LiveSession`], on `clock`), and
/// this thread as the frame loop (the skin deformed at `frame_hz`, of real or simulated time),
/// for at most `until_s` or, with `stop_at_outcome`, until `linger_s` after the outcome. The
/// probe's `probes` go into the log as their times pass.
pub(crate) fn run_device(
    scene: &Scene,
    device: Box<dyn HapticDevice>,
    config: SessionConfig,
    options: &HeadlessOptions,
    run: RunLength,
    clock: LiveClock,
    probes: &[ProbePlacement],
) -> Result<RunResult, SimError> {
    let log = options.log.as_ref().map(|path| LogTarget {
        path: path.clone(),
        scene_label: options.scene_label.clone(),
    });
    let live_options = LiveOptions {
        servo: options.servo,
        clock,
        log,
    };
    // The forces are mapped for the device that renders them (its own limits).
    let mut live = LiveSession::start(scene, device, config, live_options)?;
    let mapping = live.mapping().clone();
    let mut watch = RunWatch::new(options.trace.as_deref())?;
    let frame_s = 1.0 / options.frame_hz.clamp(1.0, 1000.0);
    let start = Instant::now();
    let mut next_frame_s = 0.0;
    let mut finished_at = None;
    let mut next_probe = 0;
    while live.is_running() {
        live.advance_to(next_frame_s);
        live.drain_ticks(|state, row| watch.observe(state, row));
        if live.recording_failed() {
            live.wait_for_zero_force();
            break;
        }
        if watch.trace_failed.is_some() {
            break;
        }
        let t = Instant::now();
        let snapshot = live.frame()?.snapshot;
        watch.frame(t.elapsed());
        let now_s = live
            .simulated_time_s()
            .unwrap_or_else(|| start.elapsed().as_secs_f64());
        while let Some(p) = probes.get(next_probe)
            && p.t_s <= now_s
        {
            live.log_probe(*p);
            next_probe += 1;
        }
        if run.stop_at_outcome && snapshot.metrics.finished() && finished_at.is_none() {
            finished_at = Some(now_s);
        }
        let done_lingering = finished_at.is_some_and(|f| now_s > f + options.linger_s);
        if done_lingering || now_s > run.until_s {
            break;
        }
        next_frame_s += frame_s;
        if clock == LiveClock::RealTime {
            std::thread::sleep(Duration::from_secs_f64(frame_s).saturating_sub(t.elapsed()));
        }
    }
    let missing_facts = live.missing_facts();
    let end = live.finish(|state, row| watch.observe(state, row))?;
    watch.finish(end, mapping, missing_facts)
}

/// How long a headless run lasts.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RunLength {
    /// At most this long, s.
    pub until_s: f64,
    /// Stop `linger_s` after the outcome.
    pub stop_at_outcome: bool,
}

/// What a headless run keeps from its ticks and frames: the safety log, the force trace's
/// file, the frame count and the deformation's times.
struct RunWatch {
    safety: SafetyLog,
    trace: Option<TraceFile>,
    trace_failed: Option<SimError>,
    frames: u64,
    deform_us: Vec<f64>,
}

impl RunWatch {
    fn new(trace: Option<&std::path::Path>) -> Result<Self, SimError> {
        Ok(Self {
            safety: SafetyLog::new(),
            trace: trace.map(TraceFile::create).transpose()?,
            trace_failed: None,
            frames: 0,
            deform_us: Vec::new(),
        })
    }

    /// One servo tick: the safety log and the trace's row (after a failed trace write nothing
    /// more is written, and the run stops).
    fn observe(&mut self, state: &ServoState, row: &TraceRow) {
        self.safety.observe(state);
        let Some(file) = &mut self.trace else {
            return;
        };
        if let Err(e) = file.write(row) {
            self.trace = None;
            self.trace_failed.get_or_insert(e);
        }
    }

    /// One frame whose skin deformation took `took`.
    fn frame(&mut self, took: Duration) {
        self.frames += 1;
        self.deform_us.push(took.as_secs_f64() * 1e6);
    }

    fn finish(
        mut self,
        end: LiveEnd,
        mapping: HapticMapping,
        missing_facts: u64,
    ) -> Result<RunResult, SimError> {
        if let Some(e) = self.trace_failed {
            return Err(e);
        }
        let trace = match self.trace {
            Some(file) => {
                let (path, rows) = file.finish()?;
                Some(TraceSummary {
                    path,
                    rows,
                    missing_facts,
                })
            }
            None => None,
        };
        self.deform_us.sort_by(f64::total_cmp);
        Ok(RunResult {
            metrics: end.metrics,
            servo: end.servo,
            safety: self.safety,
            frames: self.frames,
            deform_p50_us: self
                .deform_us
                .get(self.deform_us.len() / 2)
                .copied()
                .unwrap_or(0.0),
            dropped_records: end.dropped_records,
            log: end.log,
            trace,
            realtime_priority: end.realtime_priority,
            mapping,
        })
    }
}

/// Replays a log on `scene`: the recorded tool states and time steps through a new session
/// with `config`, which must be the one recorded. Returns the metrics, which equal the
/// recorded run's exactly when no record was dropped.
pub fn replay(scene: &Scene, log: &Log, config: SessionConfig) -> Result<Metrics, SimError> {
    if log.header.config_hash != config_hash(&config)? {
        return Err(SimError::Config(
            "the log was recorded with a different session configuration (its header's \
             config_hash differs)"
                .to_owned(),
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
