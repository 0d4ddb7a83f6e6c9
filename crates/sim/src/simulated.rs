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
use crate::headless::{HeadlessOptions, RECORD_CHANNEL, RunResult, scripted_device};
use crate::headless_run::HeadlessRun;
use crate::script::Script;
use crate::session::SessionConfig;
use clem_anatomy::Scene;
use clem_haptics::{HapticDevice, ServoCore, ServoStats, VirtualClock};
use std::time::Duration;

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
    let (mut device, duration_s) = scripted_device(
        scene,
        script,
        options,
        VirtualClock::Stepped {
            dt_s: SIMULATED_TICK_S,
        },
    )?;
    let until_s = duration_s + 0.5;
    // The forces are mapped for the device that renders them, as in a real-time run.
    let capabilities = device.capabilities();
    let mut core = ServoCore::new(&options.servo, &capabilities);
    let (mut run, mut field) = HeadlessRun::start(scene, config, capabilities, options)?;
    let frame_s = 1.0 / options.frame_hz.clamp(1.0, 1000.0);
    let mut next_frame_s = 0.0;
    let mut finished_at = None;
    let mut tick = 0u64;
    loop {
        let now_s = tick as f64 * SIMULATED_TICK_S;
        let state = core.tick(&mut device, &mut field, now_s, false);
        tick += 1;
        run.observe(&state);
        if run.failed() {
            break;
        }
        // This loop outruns the recorder thread: it waits for it rather than let the field
        // drop a record (a log must replay exactly).
        while run.backlog() > RECORD_CHANNEL / 2 && !run.recording_failed() {
            std::thread::sleep(Duration::from_micros(200));
        }
        if now_s + 1e-9 < next_frame_s {
            continue;
        }
        next_frame_s += frame_s;
        let snapshot = run.frame()?;
        if snapshot.metrics.finished() && finished_at.is_none() {
            finished_at = Some(now_s);
        }
        let done_lingering = finished_at.is_some_and(|f| now_s > f + options.linger_s);
        if done_lingering || now_s > until_s {
            break;
        }
    }
    core.release(&mut device);
    // Dropping the field drops its record sender, so the recorder finishes.
    drop(field);
    let servo = ServoStats {
        ticks: tick,
        elapsed_s: tick as f64 * SIMULATED_TICK_S,
        target_rate_hz: 1.0 / SIMULATED_TICK_S,
        ..ServoStats::default()
    };
    run.finish(servo, false)
}
