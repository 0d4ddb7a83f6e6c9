use crate::SimError;
use crate::headless::{HeadlessOptions, RunResult, run_scripted};
use crate::live::LiveClock;
use crate::script::Script;
use crate::session::SessionConfig;
use clem_scene::Scene;

/// Runs `script` on `scene` on a simulated clock: the plan, the
/// limits, the log, the trace and the end (`linger_s` after the outcome, or the plan's end
/// and 0.5 s) as for [`crate::run_headless`].
///
/// # Errors
/// As [`crate::run_headless`].
///
/// Headless runs on a simulated clock: the same scripted session as [`crate::run_headless`]
/// (the same [`SessionField`](crate::SessionField), scripted
/// [`VirtualDevice`](clem_haptics::VirtualDevice), [`SkinView`](crate::SkinView) and recorder,
/// in a [`LiveSession`](crate::LiveSession)), but this thread runs the servo's per-tick
/// logic ([`ServoCore`](clem_haptics::ServoCore)) itself at exact 1 ms ticks of simulated time, as fast as the CPU
/// allows, and updates the skin every 1/60 s of simulated time. Real-time runs have ticks
/// that vary by some µs and frames that land where the OS wakes the frame thread; these have
/// none of that, so a simulated run gives the real-time run's outcome and attempts, its time
/// to flashback within a few ms and its depth within a few hundredths of a mm, and it replays
/// exactly ([`crate::replay`]). The servo's timing figures (rate, period error, compute time)
/// have no meaning here and are left at zero in [`RunResult::servo`], apart from the ticks.
pub fn run_simulated(
    scene: &Scene,
    script: &Script,
    config: SessionConfig,
    options: &HeadlessOptions,
) -> Result<RunResult, SimError> {
    run_scripted(scene, script, config, options, LiveClock::Simulated)
}
