//! Headless runs on a simulated clock: the same scripted session as [`crate::run_headless`]
//! (the same [`SessionField`](crate::SessionField), scripted
//! [`VirtualDevice`], [`SkinView`] and recorder), but this thread runs the servo's per-tick
//! logic ([`ServoCore`]) itself at exact 1 ms ticks of simulated time, as fast as the CPU
//! allows, and updates the skin every 1/60 s of simulated time. Real-time runs have ticks
//! that vary by some µs and frames that land where the OS wakes the frame thread; these have
//! none of that, so a simulated run gives the real-time run's outcome and attempts, its time
//! to flashback within a few ms and its depth within a few hundredths of a mm, and it replays
//! exactly ([`crate::replay`]). The servo's timing figures (rate, period error, compute time)
//! have no meaning here and are left at zero in [`RunResult::servo`], apart from the ticks.

use crate::SimError;
use crate::field::session_field;
use crate::headless::{
    HeadlessOptions, RECORD_CHANNEL, RunResult, TraceSummary, config_text, trace_tick,
};
use crate::record::{Header, LOG_VERSION, Record, Recorder};
use crate::script::Script;
use crate::session::{Session, SessionConfig};
use crate::skin_view::SkinView;
use crate::trace::{TraceFile, trace_channel};
use clem_anatomy::Scene;
use clem_haptics::{
    HapticDevice, SafetyLog, ServoCore, ServoStats, VirtualClock, VirtualDevice,
    VirtualDeviceConfig,
};
use std::time::{Duration, Instant};

/// The simulated servo period, s: exactly the 1 kHz of [`clem_haptics::ServoConfig`]'s
/// default rate.
pub const SIMULATED_TICK_S: f64 = 1e-3;

/// Runs `script` on `scene` on a simulated clock (see the [module docs](self)): the plan, the
/// limits, the log, the trace and the end (`linger_s` after the outcome, or the plan's end
/// and 0.5 s) as for [`crate::run_headless`].
pub fn run_simulated(
    scene: &Scene,
    script: &Script,
    config: SessionConfig,
    options: &HeadlessOptions,
) -> Result<RunResult, SimError> {
    let trajectory = script.plan(scene)?;
    trajectory.check_duration(options.max_duration_s)?;
    let until_s = trajectory.duration_s() + 0.5;
    let mut device = VirtualDevice::scripted_poses(
        VirtualDeviceConfig {
            initial_position_mm: trajectory.start_mm(),
            clock: VirtualClock::Stepped {
                dt_s: SIMULATED_TICK_S,
            },
            ..options.device.clone()
        },
        move |t| trajectory.at(t),
    );
    // The forces are mapped for the device that renders them, as in a real-time run.
    let config = SessionConfig {
        device: device.capabilities(),
        ..config
    };
    let mechanics = config.skin.clone();
    let header = Header {
        version: LOG_VERSION,
        scene: options.scene_label.clone(),
        config: config_text(&config),
    };
    let session = Session::new(scene, config)?;
    let mapping = session.mapping().clone();
    let mut skin = SkinView::new(&scene.skin()?.mesh, mechanics)?;
    let (records_tx, records_rx) = crossbeam_channel::bounded::<Record>(RECORD_CHANNEL);
    let (summary_tx, summary_rx) = crossbeam_channel::bounded(1);
    let recorder = match &options.log {
        Some(path) => Some(Recorder::start(path, &header, records_rx, summary_rx)?),
        None => None,
    };
    let (mut field, mut view) =
        session_field(session, recorder.as_ref().map(|_| records_tx.clone()));
    // Kept to see how full the recorder's channel is: this loop outruns the recorder thread,
    // and waits for it rather than let the field drop a record (a log must replay exactly).
    let backlog = records_tx;
    if let Some(r) = &recorder {
        field.watch_recorder(r.failure_flag());
    }
    let mut trace = match &options.trace {
        Some(path) => {
            let file = TraceFile::create(path)?;
            let (facts, tracer) = trace_channel();
            field.trace_to(facts);
            Some((file, tracer))
        }
        None => None,
    };
    let mut core = ServoCore::new(&options.servo, &device.capabilities());
    let frame_s = 1.0 / options.frame_hz.clamp(1.0, 1000.0);
    let mut next_frame_s = 0.0;
    let mut safety = SafetyLog::new();
    let mut frames = 0u64;
    let mut deform_us = Vec::new();
    let mut finished_at = None;
    let mut tick = 0u64;
    loop {
        let now_s = tick as f64 * SIMULATED_TICK_S;
        let state = core.tick(&mut device, &mut field, now_s, false);
        tick += 1;
        safety.observe(&state);
        trace_tick(&mut trace, &state)?;
        if recorder.as_ref().is_some_and(Recorder::failed) {
            break;
        }
        while backlog.len() > RECORD_CHANNEL / 2 && !recorder.as_ref().is_some_and(Recorder::failed)
        {
            std::thread::sleep(Duration::from_micros(200));
        }
        if now_s + 1e-9 < next_frame_s {
            continue;
        }
        next_frame_s += frame_s;
        let snapshot = view.latest();
        let t = Instant::now();
        skin.update(&snapshot)?;
        deform_us.push(t.elapsed().as_secs_f64() * 1e6);
        frames += 1;
        if snapshot.metrics.finished() && finished_at.is_none() {
            finished_at = Some(now_s);
        }
        let done_lingering = finished_at.is_some_and(|f| now_s > f + options.linger_s);
        if done_lingering || now_s > until_s {
            break;
        }
    }
    core.release(&mut device);
    // Dropping the field and the probe drops every record sender, so the recorder finishes.
    drop(field);
    drop(backlog);
    let metrics = view.latest().metrics;
    let log = match recorder {
        Some(recorder) => {
            let path = recorder.path().to_path_buf();
            // The recorder waits for this after the last record (a failed one has stopped and
            // takes nothing).
            let _ = summary_tx.send(metrics.to_json());
            drop(summary_tx);
            recorder.finish()?;
            Some(path)
        }
        None => None,
    };
    let trace = match trace {
        Some((file, tracer)) => {
            let (path, rows) = file.finish()?;
            Some(TraceSummary {
                path,
                rows,
                missing_facts: tracer.missing_facts(),
            })
        }
        None => None,
    };
    deform_us.sort_by(f64::total_cmp);
    Ok(RunResult {
        metrics,
        servo: ServoStats {
            ticks: tick,
            elapsed_s: tick as f64 * SIMULATED_TICK_S,
            target_rate_hz: 1.0 / SIMULATED_TICK_S,
            ..ServoStats::default()
        },
        safety,
        frames,
        deform_p50_us: deform_us.get(deform_us.len() / 2).copied().unwrap_or(0.0),
        dropped_records: view.dropped_records(),
        log,
        trace,
        realtime_priority: false,
        mapping,
    })
}
