use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender, TrySendError, bounded};
use glam::DVec3;

use crate::device::{Capabilities, DeviceErrorKind, HapticDevice, ToolState};
use crate::field::ForceField;
use crate::pose_guard::{PoseFault, PoseGuard};
use crate::safety::{
    SafetyConfig, SafetyCounters, SafetyFilter, SafetyInputs, SafetyMode, SafetyStatus,
};
use crate::slot::{SlotReader, SlotWriter, slot};
use crate::stats::{ServoStats, TickStats};

/// Configuration of the servo loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ServoConfig {
    /// Tick rate, Hz.
    pub rate_hz: f64,
    /// Force limits and watchdog.
    pub safety: SafetyConfig,
    /// Cut-off of the low-pass filter on the servo's velocity estimate, Hz (used only when the
    /// device does not report velocity).
    pub velocity_filter_hz: f64,
    /// Capacity of the per-tick record channel (0: no channel).
    pub record_capacity: usize,
    /// Send a record every this many ticks (1: every tick; 10: 100 Hz at 1 kHz).
    pub record_every_ticks: u32,
    /// Publish a statistics snapshot every this many ticks.
    pub stats_every_ticks: u32,
}

impl Default for ServoConfig {
    /// 1 kHz, default safety, 50 Hz velocity filter, no records, stats every 250 ticks.
    fn default() -> Self {
        Self {
            rate_hz: 1000.0,
            safety: SafetyConfig::default(),
            velocity_filter_hz: 50.0,
            record_capacity: 0,
            record_every_ticks: 1,
            stats_every_ticks: 250,
        }
    }
}

impl ServoConfig {
    /// Nominal period, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// Refuses a rate, filter or safety setting that cannot run (one line naming it).
    pub fn validate(&self) -> Result<(), ServoError> {
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 100_000.0) {
            return Err(ServoError::InvalidConfig(
                "rate_hz must be finite, positive and at most 100 kHz",
            ));
        }
        if !(self.velocity_filter_hz.is_finite() && self.velocity_filter_hz > 0.0) {
            return Err(ServoError::InvalidConfig(
                "velocity_filter_hz must be finite and positive",
            ));
        }
        Ok(())
    }
}

/// Everything the servo knows after one tick; published to the frame thread and, optionally,
/// to a recorder (copyable, no heap data).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ServoState {
    /// Tick number, from 0.
    pub tick: u64,
    /// Servo time of the tick, s (from the servo's start, or the simulated clock).
    pub time_s: f64,
    /// The tool state used this tick (the last good one when the device failed), velocity
    /// filled in.
    pub tool: ToolState,
    /// What the force field asked for, N.
    pub field_force_n: DVec3,
    /// What was commanded to the device after safety, N.
    pub force_n: DVec3,
    /// What safety did.
    pub safety: SafetyStatus,
    /// The device error seen this tick, if any.
    pub device_error: Option<DeviceErrorKind>,
    /// Why the device's pose was refused this tick, if it was (the pose then touched no
    /// state; `tool` is the last good one).
    pub pose_fault: Option<PoseFault>,
}

/// A per-tick record for a recorder thread (the published state itself).
pub type TickRecord = ServoState;

/// Errors starting or stopping the servo.
#[derive(Debug, thiserror::Error, Clone)]
pub enum ServoError {
    /// A configuration value is out of range.
    #[error("invalid servo configuration: {0}")]
    InvalidConfig(&'static str),
    /// The OS refused to start the thread.
    #[error("servo thread could not be started: {0}")]
    Spawn(#[source] Arc<std::io::Error>),
    /// The force field or device panicked; the servo commanded zero force and stopped.
    #[error("the servo thread panicked (force set to zero and the loop stopped)")]
    Panicked,
}

/// The per-tick logic of the servo, independent of the clock (see [`Servo`]).
#[derive(Debug)]
pub struct ServoCore {
    period_s: f64,
    velocity_filter_hz: f64,
    guard: PoseGuard,
    safety: SafetyFilter,
    last_tool: ToolState,
    have_tool: bool,
    velocity_mm_s: DVec3,
    last_field_force_n: DVec3,
    last_now_s: Option<f64>,
    tick: u64,
    device_errors: u64,
}

impl ServoCore {
    /// A core for a device with `capabilities` (its `max_force_n` bounds the clamp).
    pub fn new(config: &ServoConfig, capabilities: &Capabilities) -> Self {
        let period_s = if config.rate_hz.is_finite() && config.rate_hz > 0.0 {
            1.0 / config.rate_hz
        } else {
            1e-3
        };
        Self {
            period_s,
            velocity_filter_hz: if config.velocity_filter_hz > 0.0 {
                config.velocity_filter_hz
            } else {
                50.0
            },
            guard: PoseGuard::new(&config.safety, capabilities, period_s),
            safety: SafetyFilter::new(&config.safety, capabilities.max_force_n, period_s),
            last_tool: ToolState::default(),
            have_tool: false,
            velocity_mm_s: DVec3::ZERO,
            last_field_force_n: DVec3::ZERO,
            last_now_s: None,
            tick: 0,
            device_errors: 0,
        }
    }

    /// The safety filter (its clamp, mode and counters).
    pub fn safety(&self) -> &SafetyFilter {
        &self.safety
    }

    /// Ticks run.
    pub fn ticks(&self) -> u64 {
        self.tick
    }

    /// Ticks on which the device failed.
    pub fn device_errors(&self) -> u64 {
        self.device_errors
    }

    /// Runs one tick at servo time `now_s`: read `device`, check its pose (see
    /// [`crate::PoseGuard`]), compute `field`'s force, apply safety (with the emergency stop
    /// engaged when `emergency_stop`), command the device. When safety trips (or the emergency
    /// stop engages) the field is told to [restart its contact](ForceField::restart_contact).
    /// Allocation-free.
    pub fn tick<D, F>(
        &mut self,
        device: &mut D,
        field: &mut F,
        now_s: f64,
        emergency_stop: bool,
    ) -> ServoState
    where
        D: HapticDevice + ?Sized,
        F: ForceField + ?Sized,
    {
        let dt_s = match self.last_now_s {
            Some(last) if now_s > last => now_s - last,
            _ => self.period_s,
        };
        self.last_now_s = Some(now_s);

        let mut device_error = None;
        let mut pose_fault = None;
        let mut fresh_tool = None;
        match device.read_state() {
            Ok(state) => match self
                .guard
                .check(state.position_mm, state.is_finite(), now_s)
            {
                Ok(()) => fresh_tool = Some(state),
                Err(fault) => pose_fault = Some(fault),
            },
            Err(e) => device_error = Some(e.kind()),
        }

        let field_force_n = if let Some(mut tool) = fresh_tool {
            tool.velocity_mm_s = Some(self.velocity(&tool, dt_s));
            self.last_tool = tool;
            self.have_tool = true;
            let f = field.force(&tool, dt_s);
            self.last_field_force_n = f;
            f
        } else {
            if device_error.is_some() {
                self.device_errors += 1;
            } else {
                // A refused pose: the velocity estimate restarts from the next good one.
                self.have_tool = false;
            }
            self.last_field_force_n
        };
        let inputs = SafetyInputs {
            device_stale: device_error.is_some(),
            inputs_stale: !field.inputs_fresh(),
            pose_jump: pose_fault == Some(PoseFault::TooFast),
            pose_fault: matches!(
                pose_fault,
                Some(PoseFault::NonFinite | PoseFault::OutsideWorkspace)
            ),
            emergency_stop,
        };
        let was_rendering = matches!(
            self.safety.mode(),
            SafetyMode::Normal | SafetyMode::FadingIn
        );
        let (force_n, safety) = self.safety.apply(field_force_n, inputs, now_s, dt_s);
        if was_rendering
            && matches!(
                safety.mode,
                SafetyMode::RampingDown | SafetyMode::EmergencyStop
            )
        {
            // What the field held from earlier poses (a tenting contact point, a proxy) is not
            // to be trusted once the force stopped: contact is re-acquired from the next pose.
            field.restart_contact();
        }
        if let Err(e) = device.command_force(force_n)
            && device_error.is_none()
        {
            self.device_errors += 1;
            device_error = Some(e.kind());
        }
        let state = ServoState {
            tick: self.tick,
            time_s: now_s,
            tool: self.last_tool,
            field_force_n,
            force_n,
            safety,
            device_error,
            pose_fault,
        };
        self.tick += 1;
        state
    }

    /// The tool velocity: the device's when it reports one, else a low-passed backward
    /// difference of positions (timed by the device's timestamps when they advance).
    fn velocity(&mut self, tool: &ToolState, servo_dt_s: f64) -> DVec3 {
        if let Some(v) = tool.velocity_mm_s {
            self.velocity_mm_s = v;
            return v;
        }
        if !self.have_tool {
            self.velocity_mm_s = DVec3::ZERO;
            return DVec3::ZERO;
        }
        let device_dt = tool.timestamp_s - self.last_tool.timestamp_s;
        let dt = if device_dt > 0.0 {
            device_dt
        } else if self.last_tool.timestamp_s == tool.timestamp_s && tool.timestamp_s != 0.0 {
            // The same sample again (no new packet): keep the estimate.
            return self.velocity_mm_s;
        } else {
            servo_dt_s
        };
        let raw = (tool.position_mm - self.last_tool.position_mm) / dt;
        let tau = 1.0 / (2.0 * std::f64::consts::PI * self.velocity_filter_hz);
        let alpha = dt / (dt + tau);
        self.velocity_mm_s += alpha * (raw - self.velocity_mm_s);
        self.velocity_mm_s
    }

    /// Commands zero force (used when the loop ends).
    pub fn release<D: HapticDevice + ?Sized>(&mut self, device: &mut D) {
        // Best effort: a device that cannot take a command cannot push either.
        let _ = device.command_force(DVec3::ZERO);
    }

    fn fill_counters(&self, stats: &mut ServoStats) {
        let SafetyCounters {
            watchdog_trips,
            clamped_ticks,
            rate_limited_ticks,
            non_finite_forces,
        } = self.safety.counters();
        stats.watchdog_trips = watchdog_trips;
        stats.clamped_ticks = clamped_ticks;
        stats.rate_limited_ticks = rate_limited_ticks;
        stats.non_finite_forces = non_finite_forces;
        stats.device_errors = self.device_errors;
    }
}

/// A clonable switch for the emergency stop (an atomic flag): engaging it zeroes the force on
/// the next tick and keeps it zero until [`reset`](Self::reset).
#[derive(Clone, Debug, Default)]
pub struct EmergencyStop {
    flag: Arc<AtomicBool>,
}

impl EmergencyStop {
    /// A released switch.
    pub fn new() -> Self {
        Self::default()
    }
    /// Engages the emergency stop (latched).
    pub fn engage(&self) {
        self.flag.store(true, Ordering::Release);
    }
    /// Releases it; the force then fades back in.
    pub fn reset(&self) {
        self.flag.store(false, Ordering::Release);
    }
    /// Whether it is engaged.
    pub fn is_engaged(&self) -> bool {
        self.flag.load(Ordering::Acquire)
    }
}

/// What the servo thread hands back when it stops.
pub struct ServoReport {
    /// Final statistics.
    pub stats: ServoStats,
    /// The last published state.
    pub last_state: ServoState,
    /// The device, released (zero force commanded).
    pub device: Box<dyn HapticDevice>,
    /// The force field.
    pub field: Box<dyn ForceField>,
}

impl std::fmt::Debug for ServoReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServoReport")
            .field("stats", &self.stats)
            .field("last_state", &self.last_state)
            .finish_non_exhaustive()
    }
}

struct ThreadOutput {
    report: Option<ServoReport>,
}

/// Starts servo threads.
///
/// The servo loop: a dedicated thread at 1 kHz that reads the device, asks the force field for
/// a force, applies [safety](crate::SafetyFilter), commands the device and publishes its state.
///
/// The per-tick logic is [`ServoCore::tick`], which takes the time as an argument, so that it can
/// be run on a simulated clock (deterministic tests, replays) exactly as the thread runs it on
/// the wall clock. [`Servo::spawn`] wraps it in the real-time thread:
///
/// - the period is kept with absolute deadlines (`t0 + k·T`) and `spin_sleep`, so timing error
///   does not accumulate; a tick that starts a whole period late counts as an overrun and the
///   schedule skips the missed deadlines instead of bursting;
/// - in a tick nothing allocates, no mutex is shared with other threads and no IO is done:
///   the latest [`ServoState`] goes out through a lock-free slot, per-tick records (optional)
///   through a bounded channel with `try_send` (a full channel drops and counts);
/// - statistics ([`ServoStats`]) are kept in histograms allocated before the loop starts and
///   published through a slot every `stats_every_ticks` ticks;
/// - on stop (or if the force field panics) the device is commanded zero force before the
///   thread ends.
#[derive(Debug)]
pub struct Servo;

impl Servo {
    /// Starts the servo thread with `device` and `field` (both moved to it).
    pub fn spawn<D, F>(device: D, field: F, config: ServoConfig) -> Result<ServoHandle, ServoError>
    where
        D: HapticDevice + 'static,
        F: ForceField + 'static,
    {
        config.validate()?;
        let capabilities = device.capabilities();
        let (state_writer, state_reader) = slot(ServoState::default());
        let (stats_writer, stats_reader) = slot(ServoStats {
            target_rate_hz: config.rate_hz,
            ..ServoStats::default()
        });
        let (record_tx, record_rx) = if config.record_capacity > 0 {
            let (tx, rx) = bounded(config.record_capacity);
            (Some(tx), Some(rx))
        } else {
            (None, None)
        };
        let estop = EmergencyStop::new();
        let stop = Arc::new(AtomicBool::new(false));
        let running = Arc::new(AtomicBool::new(true));
        let ctx = ThreadContext {
            config,
            capabilities,
            state_writer,
            stats_writer,
            record_tx,
            estop: estop.clone(),
            stop: stop.clone(),
            running: running.clone(),
        };
        let mut device: Box<dyn HapticDevice> = Box::new(device);
        let mut field: Box<dyn ForceField> = Box::new(field);
        let realtime = Arc::new(AtomicBool::new(false));
        let realtime_flag = Arc::clone(&realtime);
        let join = std::thread::Builder::new()
            .name("clem-servo".to_string())
            .spawn(move || {
                realtime_flag.store(raise_priority(), Ordering::Release);
                let result = catch_unwind(AssertUnwindSafe(|| {
                    run_loop(ctx, device.as_mut(), field.as_mut())
                }));
                match result {
                    Ok((stats, last_state)) => ThreadOutput {
                        report: Some(ServoReport {
                            stats,
                            last_state,
                            device,
                            field,
                        }),
                    },
                    Err(_) => {
                        // The field or device panicked mid-tick: make sure nothing pushes.
                        let _ = catch_unwind(AssertUnwindSafe(|| {
                            let _ = device.command_force(DVec3::ZERO);
                        }));
                        ThreadOutput { report: None }
                    }
                }
            })
            .map_err(|e| ServoError::Spawn(Arc::new(e)))?;
        Ok(ServoHandle {
            realtime,
            state: state_reader,
            stats: stats_reader,
            estop,
            stop,
            running,
            records: record_rx,
            join: Some(join),
        })
    }
}

struct ThreadContext {
    config: ServoConfig,
    capabilities: Capabilities,
    state_writer: SlotWriter<ServoState>,
    stats_writer: SlotWriter<ServoStats>,
    record_tx: Option<Sender<TickRecord>>,
    estop: EmergencyStop,
    stop: Arc<AtomicBool>,
    running: Arc<AtomicBool>,
}

/// Marks the servo as not running when the loop ends, however it ends.
struct RunningGuard(Arc<AtomicBool>);
impl Drop for RunningGuard {
    fn drop(&mut self) {
        self.0.store(false, Ordering::Release);
    }
}

fn run_loop(
    mut ctx: ThreadContext,
    device: &mut dyn HapticDevice,
    field: &mut dyn ForceField,
) -> (ServoStats, ServoState) {
    let _guard = RunningGuard(ctx.running.clone());
    let config = ctx.config;
    let mut core = ServoCore::new(&config, &ctx.capabilities);
    let mut stats = TickStats::new(config.rate_hz);
    let period = Duration::from_secs_f64(config.period_s());
    let period_s = config.period_s();
    let record_every = u64::from(config.record_every_ticks.max(1));
    let stats_every = u64::from(config.stats_every_ticks.max(1));
    let mut records_dropped = 0u64;
    let mut last_state = ServoState::default();
    let mut last_start_s: Option<f64> = None;

    let start = Instant::now();
    let mut deadline = start;
    while !ctx.stop.load(Ordering::Acquire) {
        spin_sleep::sleep_until(deadline);
        let wake = Instant::now();
        let lateness = wake.saturating_duration_since(deadline);
        if lateness >= period {
            stats.record_overrun();
            let missed = lateness.as_nanos() / period.as_nanos().max(1);
            deadline += period * u32::try_from(missed).unwrap_or(u32::MAX);
        }
        deadline += period;

        let now_s = wake.duration_since(start).as_secs_f64();
        let state = core.tick(device, field, now_s, ctx.estop.is_engaged());
        ctx.state_writer.write(state);
        if let Some(tx) = &ctx.record_tx
            && state.tick.is_multiple_of(record_every)
        {
            match tx.try_send(state) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                    records_dropped += 1;
                }
            }
        }
        last_state = state;
        let compute_s = wake.elapsed().as_secs_f64();
        let period_error_s = last_start_s.map(|last| (now_s - last) - period_s);
        last_start_s = Some(now_s);
        stats.record(now_s, period_error_s, compute_s);
        if state.tick.is_multiple_of(stats_every) {
            let mut summary = stats.summary();
            core.fill_counters(&mut summary);
            summary.records_dropped = records_dropped;
            ctx.stats_writer.write(summary);
        }
    }
    core.release(device);
    let mut summary = stats.summary();
    core.fill_counters(&mut summary);
    summary.records_dropped = records_dropped;
    ctx.stats_writer.write(summary);
    (summary, last_state)
}

/// The owner's side of a running servo: latest state and statistics (lock-free), emergency stop,
/// records, and stop. Dropping it stops the servo (zero force) and joins the thread.
pub struct ServoHandle {
    state: SlotReader<ServoState>,
    stats: SlotReader<ServoStats>,
    estop: EmergencyStop,
    stop: Arc<AtomicBool>,
    running: Arc<AtomicBool>,
    realtime: Arc<AtomicBool>,
    records: Option<Receiver<TickRecord>>,
    join: Option<JoinHandle<ThreadOutput>>,
}

/// Asks the OS to run the calling (servo) thread under a real-time policy (SCHED_FIFO, high
/// priority), so that other threads of the trainer cannot delay its ticks; otherwise at the
/// highest normal priority. Returns whether the real-time policy was granted (it needs
/// CAP_SYS_NICE or an rtprio limit, e.g. in /etc/security/limits.conf).
fn raise_priority() -> bool {
    #[cfg(unix)]
    {
        use thread_priority::unix::{
            RealtimeThreadSchedulePolicy, ThreadSchedulePolicy, set_thread_priority_and_policy,
            thread_native_id,
        };
        use thread_priority::{ThreadPriority, ThreadPriorityValue};
        if let Ok(value) = ThreadPriorityValue::try_from(80u8)
            && set_thread_priority_and_policy(
                thread_native_id(),
                ThreadPriority::Crossplatform(value),
                ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
            )
            .is_ok()
        {
            return true;
        }
    }
    let _ = thread_priority::set_current_thread_priority(thread_priority::ThreadPriority::Max);
    false
}

impl std::fmt::Debug for ServoHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServoHandle")
            .field("running", &self.is_running())
            .field("emergency_stop", &self.estop.is_engaged())
            .finish_non_exhaustive()
    }
}

impl ServoHandle {
    /// The latest published state (never blocks).
    pub fn state(&mut self) -> ServoState {
        *self.state.read()
    }

    /// Whether the servo thread runs under the OS's real-time scheduling policy (set when the
    /// thread starts; `false` until then, or when the OS refused it).
    pub fn realtime_priority(&self) -> bool {
        self.realtime.load(Ordering::Acquire)
    }

    /// The latest statistics snapshot (published every `stats_every_ticks` ticks).
    pub fn stats(&mut self) -> ServoStats {
        *self.stats.read()
    }

    /// Engages the emergency stop: zero force from the next tick, latched.
    pub fn emergency_stop(&self) {
        self.estop.engage();
    }

    /// Releases the emergency stop; the force fades back in.
    pub fn reset_emergency_stop(&self) {
        self.estop.reset();
    }

    /// A clonable switch for the emergency stop (for a UI button or a foot pedal thread).
    pub fn emergency_stop_switch(&self) -> EmergencyStop {
        self.estop.clone()
    }

    /// The per-tick record channel (once; `None` when `record_capacity` was 0 or it was taken).
    pub fn take_records(&mut self) -> Option<Receiver<TickRecord>> {
        self.records.take()
    }

    /// Whether the servo thread is still running.
    pub fn is_running(&self) -> bool {
        self.running.load(Ordering::Acquire)
    }

    /// Stops the loop (zero force is commanded), joins the thread and returns the final
    /// statistics, state, device and field.
    pub fn stop(mut self) -> Result<ServoReport, ServoError> {
        self.stop_and_join()
    }

    fn stop_and_join(&mut self) -> Result<ServoReport, ServoError> {
        self.stop.store(true, Ordering::Release);
        let join = self.join.take().ok_or(ServoError::Panicked)?;
        match join.join() {
            Ok(ThreadOutput {
                report: Some(report),
            }) => Ok(report),
            Ok(ThreadOutput { report: None }) | Err(_) => Err(ServoError::Panicked),
        }
    }
}

impl Drop for ServoHandle {
    fn drop(&mut self) {
        if self.join.is_some() {
            let _ = self.stop_and_join();
        }
    }
}

/// Runs a servo for `duration` and returns its final statistics: the measurement behind
/// `clem bench`'s servo figures. `load` runs on the calling thread meanwhile (e.g. deforming
/// and rendering, or a synthetic CPU load) and is given the handle; the servo stops when
/// `duration` has passed and `load` has returned.
pub fn measure_servo<D, F, L>(
    device: D,
    field: F,
    config: ServoConfig,
    duration: Duration,
    load: L,
) -> Result<ServoStats, ServoError>
where
    D: HapticDevice + 'static,
    F: ForceField + 'static,
    L: FnOnce(&mut ServoHandle, Instant),
{
    let mut handle = Servo::spawn(device, field, config)?;
    let deadline = Instant::now() + duration;
    load(&mut handle, deadline);
    let now = Instant::now();
    if now < deadline {
        std::thread::sleep(deadline - now);
    }
    handle.stop().map(|r| r.stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::device::DeviceError;
    use crate::safety::SafetyMode;
    use crate::virtual_device::{TargetSource, VirtualClock, VirtualDevice, VirtualDeviceConfig};

    /// A device replaying a fixed script of results.
    struct Scripted {
        states: Vec<Result<ToolState, DeviceError>>,
        k: usize,
        forces: Vec<DVec3>,
    }
    impl HapticDevice for Scripted {
        fn read_state(&mut self) -> Result<ToolState, DeviceError> {
            let r = self.states[self.k.min(self.states.len() - 1)].clone();
            self.k += 1;
            r
        }
        fn command_force(&mut self, force_n: DVec3) -> Result<(), DeviceError> {
            self.forces.push(force_n);
            Ok(())
        }
        fn capabilities(&self) -> Capabilities {
            Capabilities::geomagic_touch()
        }
    }

    fn at(p: DVec3, t: f64) -> ToolState {
        ToolState {
            position_mm: p,
            timestamp_s: t,
            ..ToolState::default()
        }
    }

    fn no_fade() -> ServoConfig {
        ServoConfig {
            safety: SafetyConfig {
                fade_in_at_start: false,
                ..SafetyConfig::default()
            },
            ..ServoConfig::default()
        }
    }

    #[test]
    fn velocity_is_estimated_when_the_device_has_none() {
        let states = (0..200)
            .map(|k| Ok(at(DVec3::new(0.1 * k as f64, 0.0, 0.0), k as f64 * 1e-3)))
            .collect();
        let mut dev = Scripted {
            states,
            k: 0,
            forces: vec![],
        };
        let mut core = ServoCore::new(&no_fade(), &dev.capabilities());
        let mut field = |_: &ToolState, _: f64| DVec3::ZERO;
        let mut last = ServoState::default();
        for k in 0..200 {
            last = core.tick(&mut dev, &mut field, k as f64 * 1e-3, false);
        }
        // 0.1 mm per ms = 100 mm/s.
        let v = last.tool.velocity_mm_s.unwrap();
        assert!((v.x - 100.0).abs() < 1e-6, "{v}");
    }

    #[test]
    fn device_errors_trip_the_watchdog_and_keep_the_last_tool_state() {
        let mut states: Vec<_> = (0..10).map(|_| Ok(at(DVec3::ONE, 0.0))).collect();
        states.extend((0..100).map(|_| Err(DeviceError::Stale { age_ms: 60.0 })));
        let mut dev = Scripted {
            states,
            k: 0,
            forces: vec![],
        };
        let mut core = ServoCore::new(&no_fade(), &dev.capabilities());
        let mut field = |_: &ToolState, _: f64| DVec3::new(0.0, 0.0, 1.0);
        let mut states = vec![];
        for k in 0..110 {
            states.push(core.tick(&mut dev, &mut field, k as f64 * 1e-3, false));
        }
        assert_eq!(states[9].force_n.z, 1.0);
        assert_eq!(states[10].device_error, Some(DeviceErrorKind::Stale));
        assert_eq!(states[10].safety.mode, SafetyMode::RampingDown);
        assert_eq!(states[30].tool.position_mm, DVec3::ONE);
        assert!((states[35].force_n.z - 0.5).abs() < 1e-9);
        assert_eq!(states[109].force_n, DVec3::ZERO);
        assert_eq!(core.device_errors(), 100);
        assert_eq!(dev.forces.len(), 110, "force commanded on every tick");
    }

    #[test]
    fn pose_jump_trips_the_watchdog() {
        let mut states: Vec<_> = (0..10).map(|k| Ok(at(DVec3::ZERO, k as f64))).collect();
        states.extend((0..100).map(|k| Ok(at(DVec3::new(50.0, 0.0, 0.0), 10.0 + k as f64))));
        let mut dev = Scripted {
            states,
            k: 0,
            forces: vec![],
        };
        let mut core = ServoCore::new(&no_fade(), &dev.capabilities());
        let mut field = |t: &ToolState, _: f64| DVec3::new(0.0, 1.0, 0.0) + t.position_mm * 0.0;
        let s: Vec<_> = (0..110)
            .map(|k| core.tick(&mut dev, &mut field, k as f64 * 1e-3, false))
            .collect();
        assert!(!s[9].safety.inputs.pose_jump);
        assert!(s[10].safety.inputs.pose_jump);
        assert_eq!(s[10].safety.mode, SafetyMode::RampingDown);
        assert!(s[60].force_n.length() < 1e-9);
        // Ramp done at 50 ms (to within a tick of rounding), then it fades back in.
        let fade = s
            .iter()
            .position(|x| x.safety.mode == SafetyMode::FadingIn)
            .unwrap();
        assert!((61..=62).contains(&fade), "{fade}");
    }

    #[test]
    fn real_time_servo_runs_and_reports_stats() {
        let device = VirtualDevice::new(
            VirtualDeviceConfig::default(),
            TargetSource::Fixed(DVec3::new(0.0, 0.0, -3.0)),
        );
        let field = |t: &ToolState, _: f64| {
            if t.position_mm.z < 0.0 {
                DVec3::new(0.0, 0.0, -0.3 * t.position_mm.z)
            } else {
                DVec3::ZERO
            }
        };
        let config = ServoConfig {
            record_capacity: 64,
            ..ServoConfig::default()
        };
        let mut handle = Servo::spawn(device, field, config).unwrap();
        let records = handle.take_records().unwrap();
        assert!(handle.take_records().is_none());
        std::thread::sleep(Duration::from_millis(300));
        assert!(handle.is_running());
        let state = handle.state();
        assert!(state.tick > 0);
        let mid = handle.stats();
        assert!(mid.ticks > 0);
        let report = handle.stop().unwrap();
        let stats = report.stats;
        assert!(stats.ticks >= 10, "{stats:?}");
        assert!(stats.rate_hz > 0.0);
        assert!(stats.compute_p99_us > 0.0);
        assert!(report.last_state.force_n.length() <= 3.3);
        // The 64-slot channel was never drained: it filled and the rest were counted.
        assert_eq!(records.len(), 64);
        assert_eq!(stats.records_dropped, stats.ticks - 64);
        eprintln!("300 ms real-time servo (not asserted): {stats:?}");
    }

    #[test]
    fn panicking_field_stops_the_servo_with_zero_force() {
        let cfg = VirtualDeviceConfig {
            clock: VirtualClock::Real,
            ..VirtualDeviceConfig::default()
        };
        let device = VirtualDevice::new(cfg, TargetSource::Fixed(DVec3::ZERO));
        let mut n = 0;
        let field = move |_: &ToolState, _: f64| {
            n += 1;
            if n > 20 {
                panic!("field bug");
            }
            DVec3::Z
        };
        let handle = Servo::spawn(device, field, ServoConfig::default()).unwrap();
        while handle.is_running() {
            std::thread::sleep(Duration::from_millis(5));
        }
        assert!(matches!(handle.stop(), Err(ServoError::Panicked)));
    }

    #[test]
    fn bad_config_is_refused() {
        let device = VirtualDevice::new(
            VirtualDeviceConfig::default(),
            TargetSource::Fixed(DVec3::ZERO),
        );
        let config = ServoConfig {
            rate_hz: 0.0,
            ..ServoConfig::default()
        };
        let e = Servo::spawn(device, crate::NoForce, config).unwrap_err();
        assert!(matches!(e, ServoError::InvalidConfig(_)));
    }

    #[test]
    fn a_spawn_error_keeps_the_os_reason_as_its_source_in_one_line() {
        let os = std::io::Error::from(std::io::ErrorKind::OutOfMemory);
        let reason = os.to_string();
        let e = ServoError::Spawn(Arc::new(os));
        let source = std::error::Error::source(&e).expect("the io error is the source");
        assert_eq!(source.to_string(), reason);
        assert_eq!(
            e.to_string(),
            format!("servo thread could not be started: {reason}")
        );
        assert!(!e.to_string().contains('\n'));
    }

    #[test]
    fn measure_servo_runs_for_the_duration() {
        let device = VirtualDevice::new(
            VirtualDeviceConfig::default(),
            TargetSource::Fixed(DVec3::ZERO),
        );
        let stats = measure_servo(
            device,
            crate::NoForce,
            ServoConfig::default(),
            Duration::from_millis(100),
            |handle, _deadline| {
                let _ = handle.state();
            },
        )
        .unwrap();
        assert!(stats.ticks > 0);
        assert!(stats.elapsed_s > 0.05);
    }
}
