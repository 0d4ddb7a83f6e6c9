use crate::SimError;
use crate::field::{SessionField, SessionView, session_field};
use crate::layers::TissueIndex;
use crate::mapping::HapticMapping;
use crate::metrics::Metrics;
use crate::probe::ProbePlacement;
use crate::record::{Header, Record, Recorder};
use crate::session::{Session, SessionConfig, SkinMechanics, Snapshot};
use crate::skin_view::SkinView;
use crate::trace::{TraceRow, Tracer, trace_channel};
use clem_geom::DVec3;
use clem_haptics::{
    HapticDevice, SafetyMode, Servo, ServoConfig, ServoCore, ServoHandle, ServoState, ServoStats,
    TickRecord,
};
use clem_scene::Scene;
use crossbeam_channel::{Receiver, Sender};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Room in the recorder's channel, records (about 65 s of ticks at 1 kHz).
pub const RECORD_CHANNEL: usize = 1 << 16;

/// Room for the servo's per-tick states between two frames: 4 s at 1 kHz, so that frames as
/// slow as software rendering draws miss none (more are dropped and counted by the servo).
pub const SERVO_STATES: usize = 1 << 12;

/// The simulated clock's tick, s (exactly the real servo's 1 kHz period).
pub const SIMULATED_TICK_S: f64 = 1e-3;

/// Which clock runs the servo.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LiveClock {
    /// The real 1 kHz servo thread.
    #[default]
    RealTime,
    /// This thread, at exact [`SIMULATED_TICK_S`] steps, when [`LiveSession::advance_to`] asks.
    Simulated,
}

/// Where and how a session log is written.
#[derive(Debug, Clone, PartialEq)]
pub struct LogTarget {
    /// The JSON Lines file (truncated).
    pub path: PathBuf,
    /// What names the scene in the header (`"builtin"` or its folder).
    pub scene_label: String,
}

/// How a [`LiveSession`] runs.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LiveOptions {
    /// The servo (its record channel is set by the live session: every tick, [`crate::SERVO_STATES`]).
    pub servo: ServoConfig,
    /// Which clock.
    pub clock: LiveClock,
    /// Write the first attempt's session log here (a [restart](LiveSession::restart) ends it;
    /// [`LiveSession::log_next_attempt`] names the next attempt's).
    pub log: Option<LogTarget>,
}

/// The servo as it runs.
enum Drive {
    /// On its thread; every tick's state comes on `states`.
    Thread {
        handle: ServoHandle,
        states: Option<Receiver<TickRecord>>,
    },
    /// Stepped here; `pending` holds the states of the ticks run since the last drain.
    Stepped {
        core: Box<ServoCore>,
        device: Box<dyn HapticDevice>,
        field: Box<SessionField>,
        ticks: u64,
        last: ServoState,
        pending: Vec<ServoState>,
    },
}

/// The session log being written, with its summary's channel.
struct Recording {
    recorder: Recorder,
    summary: Sender<serde_json::Value>,
    /// A sender of the recorder's channel, to see how full it is (dropped at the end).
    records: Sender<Record>,
}

/// What one frame gets from a [`LiveSession`].
#[derive(Debug)]
pub struct LiveFrame<'a> {
    /// The session's latest snapshot (what is drawn and shown).
    pub snapshot: Snapshot,
    /// The servo's latest state: the force after the mapping and the safety, the safety's mode.
    pub state: ServoState,
    /// The skin vertices whose positions changed since the last frame, exactly (each once).
    pub moved: &'a [u32],
    /// The skin's positions, mm.
    pub positions: &'a [DVec3],
}

/// What a [`LiveSession`] leaves when it ends.
pub struct LiveEnd {
    /// The last attempt's metrics.
    pub metrics: Metrics,
    /// The servo's statistics (for a simulated clock only the ticks and the time are set).
    pub servo: ServoStats,
    /// Whether the servo thread got the OS's real-time scheduling policy.
    pub realtime_priority: bool,
    /// Records the recorder could not keep (0 for an exact replay).
    pub dropped_records: u64,
    /// The log written, if any.
    pub log: Option<PathBuf>,
    /// The device, released (zero force commanded).
    pub device: Box<dyn HapticDevice>,
}

impl std::fmt::Debug for LiveEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveEnd")
            .field("metrics", &self.metrics)
            .field("servo", &self.servo)
            .field("log", &self.log)
            .finish_non_exhaustive()
    }
}

/// A running procedure: the servo on a device with a session, the skin view, the log.
///
/// One runtime for a running procedure, whoever shows it: the window, the headless runs (real
/// time and simulated), the frame-cost measurement and `clem bench` all hold a
/// [`LiveSession`]. It starts the servo on a device with a [`Session`] mapped for that device,
/// keeps the deformed skin ([`SkinView`]), the session log ([`Recorder`]) and the force trace's
/// pairing ([`Tracer`]); restarts an attempt; applies a parameter set (the session's
/// [`HapticMapping`] is derived again, in [`Session::new`], the one place the rendered
/// stiffnesses are set); and per frame gives the snapshot, the servo's post-safety state and
/// the exact skin vertices that moved.
///
/// The servo runs either on its own real-time thread ([`LiveClock::RealTime`]) or, for
/// `clem sim --fast`, tick by tick on this thread at exact 1 ms steps of simulated time
/// ([`LiveClock::Simulated`], [`LiveSession::advance_to`]).
pub struct LiveSession {
    index: Arc<TissueIndex>,
    config: SessionConfig,
    options: LiveOptions,
    mapping: HapticMapping,
    drive: Option<Drive>,
    view: SessionView,
    tracer: Tracer,
    skin: SkinView,
    recording: Option<Recording>,
    /// Vertices a replaced skin view had moved (drawn deformed until uploaded at rest).
    stale: Vec<u32>,
    moved: Vec<u32>,
    realtime_priority: bool,
}

impl std::fmt::Debug for LiveSession {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveSession")
            .field("clock", &self.options.clock)
            .field("mapping", &self.mapping)
            .field("recording", &self.recording.is_some())
            .finish_non_exhaustive()
    }
}

impl LiveSession {
    /// Starts a session on `scene` (which needs a skin) with `config`, its forces mapped for
    /// `device`'s own limits (`config.device` is replaced by them), the servo on `device`.
    pub fn start(
        scene: &Scene,
        device: Box<dyn HapticDevice>,
        config: SessionConfig,
        mut options: LiveOptions,
    ) -> Result<Self, SimError> {
        let index = Arc::new(TissueIndex::new(scene)?);
        let skin = SkinView::new(&scene.skin()?.mesh, config.skin.clone())?;
        let config = SessionConfig {
            device: device.capabilities(),
            ..config
        };
        let session = Session::with_index(scene, Arc::clone(&index), config.clone())?;
        let recording = match options.log.take() {
            Some(target) => Some(Recording::start(&target, &config)?),
            None => None,
        };
        let mapping = session.mapping().clone();
        let (mut field, view) = logged_field(session, recording.as_ref());
        let (facts, tracer) = trace_channel();
        field.trace_to(facts);
        let mut live = Self {
            index,
            config,
            options,
            mapping,
            drive: None,
            view,
            tracer,
            skin,
            recording,
            stale: Vec::new(),
            moved: Vec::new(),
            realtime_priority: false,
        };
        live.drive = Some(live.spawn(device, field)?);
        Ok(live)
    }

    /// The servo on `device` with `field`, on the options' clock.
    fn spawn(
        &mut self,
        device: Box<dyn HapticDevice>,
        field: SessionField,
    ) -> Result<Drive, SimError> {
        let config = ServoConfig {
            record_capacity: SERVO_STATES,
            record_every_ticks: 1,
            ..self.options.servo
        };
        Ok(match self.options.clock {
            LiveClock::RealTime => {
                let mut handle = Servo::spawn(device, field, config)?;
                self.realtime_priority = handle.realtime_priority();
                let states = handle.take_records();
                Drive::Thread { handle, states }
            }
            LiveClock::Simulated => {
                config.validate()?;
                Drive::Stepped {
                    core: Box::new(ServoCore::new(&config, &device.capabilities())),
                    device,
                    field: Box::new(field),
                    ticks: 0,
                    last: ServoState::default(),
                    pending: Vec::with_capacity(64),
                }
            }
        })
    }

    /// How the session's forces are rendered on the device.
    pub fn mapping(&self) -> &HapticMapping {
        &self.mapping
    }

    /// The configuration the running session has (its device the one it runs on).
    pub fn config(&self) -> &SessionConfig {
        &self.config
    }

    /// The skin as drawn now.
    pub fn skin(&self) -> &SkinView {
        &self.skin
    }

    /// The latest snapshot, without deforming the skin.
    pub fn snapshot(&mut self) -> Snapshot {
        self.view.latest()
    }

    /// Runs the simulated clock's ticks up to servo time `t_s` (nothing on the real-time
    /// clock). Waits for the recorder rather than let a record drop (a log must replay
    /// exactly); stops early once writing the log has failed.
    pub fn advance_to(&mut self, t_s: f64) {
        let backlog = self.recording.as_ref().map(|r| r.records.clone());
        let failed = self.recording.as_ref().map(|r| r.recorder.failure_flag());
        let Some(Drive::Stepped {
            core,
            device,
            field,
            ticks,
            last,
            pending,
        }) = &mut self.drive
        else {
            return;
        };
        let failed = || {
            failed
                .as_ref()
                .is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed))
        };
        loop {
            let now_s = *ticks as f64 * SIMULATED_TICK_S;
            if now_s > t_s + 1e-9 || failed() {
                return;
            }
            *last = core.tick(device, field.as_mut(), now_s, false);
            *ticks += 1;
            pending.push(*last);
            while backlog
                .as_ref()
                .is_some_and(|b| b.len() > RECORD_CHANNEL / 2)
                && !failed()
            {
                std::thread::sleep(Duration::from_micros(200));
            }
        }
    }

    /// The simulated clock's time, s (`None` on the real-time clock).
    pub fn simulated_time_s(&self) -> Option<f64> {
        match &self.drive {
            Some(Drive::Stepped { ticks, .. }) => Some(*ticks as f64 * SIMULATED_TICK_S),
            _ => None,
        }
    }

    /// Every servo tick's state since the last call, in order, each with its force-trace row.
    pub fn drain_ticks(&mut self, mut each: impl FnMut(&ServoState, &TraceRow)) {
        let tracer = &mut self.tracer;
        match &mut self.drive {
            Some(Drive::Thread {
                states: Some(rx), ..
            }) => {
                for state in rx.try_iter() {
                    let row = tracer.row(&state);
                    each(&state, &row);
                }
            }
            Some(Drive::Stepped { pending, .. }) => {
                for state in pending.drain(..) {
                    let row = tracer.row(&state);
                    each(&state, &row);
                }
            }
            _ => {}
        }
    }

    /// Ticks whose session facts did not reach the trace pairing.
    pub fn missing_facts(&self) -> u64 {
        self.tracer.missing_facts()
    }

    /// One frame: the latest snapshot, the servo's latest state, the skin deformed for the
    /// snapshot's contact and the vertices that moved.
    pub fn frame(&mut self) -> Result<LiveFrame<'_>, SimError> {
        let snapshot = self.view.latest();
        let state = self.state();
        self.moved.clear();
        self.moved.append(&mut self.stale);
        self.moved.extend_from_slice(self.skin.update(&snapshot)?);
        Ok(LiveFrame {
            snapshot,
            state,
            moved: &self.moved,
            positions: self.skin.positions(),
        })
    }

    /// The servo's latest state.
    pub fn state(&mut self) -> ServoState {
        match &mut self.drive {
            Some(Drive::Thread { handle, .. }) => handle.state(),
            Some(Drive::Stepped { last, .. }) => *last,
            None => ServoState::default(),
        }
    }

    /// The servo's statistics so far (`None` before the first tick).
    pub fn servo_stats(&mut self) -> Option<ServoStats> {
        let stats = match &mut self.drive {
            Some(Drive::Thread { handle, .. }) => handle.stats(),
            Some(Drive::Stepped { ticks, .. }) => simulated_stats(*ticks),
            None => return None,
        };
        (stats.ticks > 0).then_some(stats)
    }

    /// Whether the servo runs (a stepped one always does until it ends).
    pub fn is_running(&self) -> bool {
        match &self.drive {
            Some(Drive::Thread { handle, .. }) => handle.is_running(),
            Some(Drive::Stepped { .. }) => true,
            None => false,
        }
    }

    /// Engages (`true`) or resets the emergency stop (the real-time servo's switch).
    pub fn set_emergency_stop(&self, engage: bool) {
        if let Some(Drive::Thread { handle, .. }) = &self.drive {
            if engage {
                handle.emergency_stop();
            } else {
                handle.reset_emergency_stop();
            }
        }
    }

    /// Whether the emergency stop is engaged.
    pub fn emergency_stop_engaged(&self) -> bool {
        match &self.drive {
            Some(Drive::Thread { handle, .. }) => handle.emergency_stop_switch().is_engaged(),
            _ => false,
        }
    }

    /// Whether writing the log has failed (the run should stop: the field reports stale inputs
    /// and the servo's watchdog ramps the force to zero).
    pub fn recording_failed(&self) -> bool {
        self.recording.as_ref().is_some_and(|r| r.recorder.failed())
    }

    /// Waits until the servo commands zero force with its watchdog stopped, at most the
    /// safety's ramp and 50 ms (real-time clock; a stepped servo is simply not ticked again).
    pub fn wait_for_zero_force(&mut self) {
        let ramp_down_s = self.options.servo.safety.ramp_down_s;
        let Some(Drive::Thread { handle, .. }) = &mut self.drive else {
            return;
        };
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

    /// Stops the servo (draining its last states into `each`) and gives back the device,
    /// released, with the servo's figures.
    fn stop(
        &mut self,
        each: &mut dyn FnMut(&ServoState, &TraceRow),
    ) -> Result<(Box<dyn HapticDevice>, ServoStats), SimError> {
        let drive = self
            .drive
            .take()
            .ok_or_else(|| SimError::Config("the live session has no servo".to_owned()))?;
        let (device, stats, states) = match drive {
            Drive::Thread { handle, states } => {
                let report = handle.stop()?;
                drop(report.field);
                (
                    report.device,
                    report.stats,
                    states.map(|rx| rx.try_iter().collect()),
                )
            }
            Drive::Stepped {
                mut core,
                mut device,
                field,
                ticks,
                pending,
                ..
            } => {
                core.release(&mut device);
                drop(field);
                (device, simulated_stats(ticks), Some(pending))
            }
        };
        for state in states.into_iter().flatten() {
            let row = self.tracer.row(&state);
            each(&state, &row);
        }
        Ok((device, stats))
    }

    /// Starts a new attempt with the same configuration: the servo stopped and started again
    /// with a new session on `scene` (the one this session started on), on `device` when given,
    /// else on the one it ran on. A log being written is ended (with its summary); the new
    /// attempt is logged only where [`Self::log_next_attempt`] said.
    pub fn restart(
        &mut self,
        scene: &Scene,
        device: Option<Box<dyn HapticDevice>>,
    ) -> Result<(), SimError> {
        let (old, _) = self.stop(&mut |_, _| {})?;
        let metrics = self.view.latest().metrics;
        if let Some(r) = self.recording.take() {
            r.finish(&metrics)?;
        }
        let device = device.unwrap_or(old);
        let config = SessionConfig {
            device: device.capabilities(),
            ..self.config.clone()
        };
        let session = Session::with_index(scene, Arc::clone(&self.index), config.clone())?;
        self.mapping = session.mapping().clone();
        self.recording = match self.options.log.take() {
            Some(target) => Some(Recording::start(&target, &config)?),
            None => None,
        };
        let (mut field, view) = logged_field(session, self.recording.as_ref());
        let (facts, tracer) = trace_channel();
        field.trace_to(facts);
        self.config = config;
        self.view = view;
        self.tracer = tracer;
        self.drive = Some(self.spawn(device, field)?);
        Ok(())
    }

    /// Keeps `placement` of the ultrasound probe in the session log being written (if one
    /// is), among the servo's records. Returns whether it was kept: `false` without a log, or
    /// when the record channel is full (the servo's own records come first).
    pub fn log_probe(&self, placement: ProbePlacement) -> bool {
        self.recording
            .as_ref()
            .is_some_and(|r| r.records.try_send(Record::Probe(placement)).is_ok())
    }

    /// Writes the next attempt's session log (the one the next [`Self::restart`] or
    /// [`Self::apply`] starts) at `target`.
    pub fn log_next_attempt(&mut self, target: LogTarget) {
        self.options.log = Some(target);
    }

    /// Applies the skin parameter sets `skin` (the palpation's stiffnesses follow them, as in
    /// [`SessionConfig::with_skin`]) and restarts the attempt as [`Self::restart`] does. The
    /// skin is put back at rest first; the next frame reports the vertices that moved back.
    pub fn apply(
        &mut self,
        scene: &Scene,
        skin: SkinMechanics,
        device: Option<Box<dyn HapticDevice>>,
    ) -> Result<(), SimError> {
        let view = SkinView::new(&scene.skin()?.mesh, skin.clone())?;
        let released = self.skin.release();
        self.stale.extend_from_slice(released);
        self.skin = view;
        self.config = SessionConfig {
            needle: self.config.needle.clone(),
            lateral: self.config.lateral,
            device: self.config.device.clone(),
            ..SessionConfig::with_skin(skin)
        };
        self.restart(scene, device)
    }

    /// Ends the session: the servo stopped (its last states drained into `each`), the log's
    /// summary written and the log closed.
    pub fn finish(
        mut self,
        mut each: impl FnMut(&ServoState, &TraceRow),
    ) -> Result<LiveEnd, SimError> {
        let (device, servo) = self.stop(&mut each)?;
        let metrics = self.view.latest().metrics;
        let log = match self.recording.take() {
            Some(r) => Some(r.finish(&metrics)?),
            None => None,
        };
        Ok(LiveEnd {
            metrics,
            servo,
            realtime_priority: self.realtime_priority,
            dropped_records: self.view.dropped_records(),
            log,
            device,
        })
    }
}

impl Recording {
    /// The log at `target` with its header for `config`, its thread started.
    fn start(target: &LogTarget, config: &SessionConfig) -> Result<Self, SimError> {
        let header = Header::new(target.scene_label.clone(), config)?;
        let (records, records_rx) = crossbeam_channel::bounded::<Record>(RECORD_CHANNEL);
        let (summary, summary_rx) = crossbeam_channel::bounded(1);
        let recorder = Recorder::start(&target.path, &header, records_rx, summary_rx)?;
        Ok(Self {
            recorder,
            summary,
            records,
        })
    }

    /// Ends the log once the field (the other record sender) is gone: the summary sent after
    /// the last record, the file closed. Returns its path.
    fn finish(self, metrics: &Metrics) -> Result<PathBuf, SimError> {
        let Self {
            recorder,
            summary,
            records,
        } = self;
        drop(records);
        let path = recorder.path().to_path_buf();
        // The recorder waits for this after the last record (a failed one has stopped and
        // takes nothing).
        let _ = summary.send(metrics.to_json());
        drop(summary);
        recorder.finish()?;
        Ok(path)
    }
}

/// The session as the servo's field, sending its records to `recording`'s log (whose failure
/// it watches) when given.
fn logged_field(session: Session, recording: Option<&Recording>) -> (SessionField, SessionView) {
    let (mut field, view) = session_field(session, recording.map(|r| r.records.clone()));
    if let Some(r) = recording {
        field.watch_recorder(r.recorder.failure_flag());
    }
    (field, view)
}

/// A simulated clock's figures after `ticks` ticks: timing figures have no meaning there.
fn simulated_stats(ticks: u64) -> ServoStats {
    ServoStats {
        ticks,
        elapsed_s: ticks as f64 * SIMULATED_TICK_S,
        target_rate_hz: 1.0 / SIMULATED_TICK_S,
        ..ServoStats::default()
    }
}
