//! The servo's timing figures while it runs a procedure; `clem bench` runs this (alone and
//! with a busy render thread beside it, which the caller starts) and prints what it returns.

use crate::script::Script;
use crate::{HeadlessOptions, SessionConfig, SimError, run_headless};
use clem_haptics::ServoStats;
use clem_scene::Scene;
use serde::Serialize;

/// The 1 kHz servo running a scripted procedure with the shipped configuration while the
/// frame loop deforms the skin at 60 Hz.
#[derive(Debug, Serialize)]
pub struct ServoFigures {
    /// What ran beside the servo (the caller's words).
    pub load: &'static str,
    /// The procedure's outcome.
    pub outcome: String,
    /// The servo's own statistics (rate, period error, overruns, tick compute times).
    #[serde(flatten)]
    pub servo: ServoStats,
    /// Frame loop: median skin deformation per frame, µs.
    pub deform_p50_us: f64,
    /// Whether the servo thread ran under the real-time scheduling policy.
    pub realtime_priority: bool,
}

/// Runs `script` on `scene` in real time (as `clem sim --headless` does) and reports the
/// servo's timing; `load` names what the caller runs beside it.
///
/// # Errors
/// As [`run_headless`]; also when the shipped configuration cannot be built.
pub fn servo(scene: &Scene, script: &Script, load: &'static str) -> Result<ServoFigures, SimError> {
    let r = run_headless(
        scene,
        script,
        SessionConfig::shipped()?,
        &HeadlessOptions::default(),
    )?;
    Ok(ServoFigures {
        load,
        outcome: r.metrics.outcome().name().to_owned(),
        servo: r.servo,
        deform_p50_us: r.deform_p50_us,
        realtime_priority: r.realtime_priority,
    })
}
