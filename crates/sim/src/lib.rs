//! The training procedure for clem: a needle (or a palpating finger) against the scene's
//! tissues, at the servo rate.
//!
//! - [`Session`]: per tick, the tool state in, the force out, with events and [`Metrics`];
//!   deterministic, so recorded sessions replay exactly ([`replay`]; the log: [`Recorder`],
//!   [`read_log`]).
//! - [`needle`]: approach → skin contact (the skin tents with the fitted C-LEM stiffness) →
//!   puncture → insertion through the layers along the axis ([`layers`], by ray casts against
//!   the scene's meshes) with friction and cutting per tissue ([`tissue`], values with their
//!   sources) → the vein's lumen (flashback), or the artery, the pleura, bone.
//! - [`palpation`]: the skin and the clavicle under it felt as a stiffer layer.
//! - [`SessionField`]: the session as the servo's force field, publishing [`Snapshot`]s to
//!   the frame thread lock-free and records to the [`Recorder`] thread.
//! - [`script`]: procedure scripts (TOML), planned into a hand trajectory for a virtual
//!   device; [`run_headless`] runs one through the real 1 kHz servo thread.
//! - [`SkinView`]: the Deformer applied to the skin with the contact the servo renders.
//! - [`LiveSession`]: the one runtime of a running procedure (servo, session, skin view, log)
//!   that the window, the headless runs, the frame-cost measurement and `clem bench` use.
//! - [`PlaybackDevice`]: a recorded session's tool states as a device, to watch it again.
//! - [`TraceRow`], [`Tracer`]: the per-tick force trace (CSV), the tissue's force beside the
//!   device's.
//!
//! # Example
//!
//! A scripted procedure on a simulated clock (exact 1 ms servo ticks, as fast as the CPU
//! allows; [`run_headless`] runs the same through the real 1 kHz servo thread): a needle
//! driven from the insertion site towards a vein lying 25–35 mm deep in a block of tissue
//! reaches its lumen, with no complication, about 1.3 s in (the approach from 15 mm outside
//! the skin plus 25 mm at 20 mm/s).
//!
//! ```
//! use clem_geom::{DVec3, TriMesh};
//! use clem_scene::{Scene, Tissue, TissueRole};
//! use clem_sim::script::Script;
//! use clem_sim::{HeadlessOptions, Outcome, SessionConfig, run_simulated};
//!
//! let block = |lo: [f64; 3], hi: [f64; 3]| TriMesh::closed_box(lo.into(), hi.into());
//! let scene = Scene {
//!     name: "block".to_owned(),
//!     tissues: vec![
//!         Tissue::new("skin", TissueRole::Skin, block([0.0; 3], [100.0; 3])?),
//!         Tissue::new("vein", TissueRole::Vein, block([40.0, 25.0, 40.0], [60.0, 35.0, 60.0])?),
//!     ],
//!     landmarks: vec![
//!         ("insertion_site".to_owned(), DVec3::new(50.0, 0.0, 50.0)),
//!         ("vein_target".to_owned(), DVec3::new(50.0, 30.0, 50.0)),
//!     ],
//! };
//! let script = Script::parse(
//!     "[[step]]\naction = 'insert'\nentry = 'insertion_site'\naim = 'vein_target'\n\
//!      speed_mm_s = 20.0\ndepth_mm = 32.0\n",
//! )?;
//! let run = run_simulated(&scene, &script, SessionConfig::shipped()?, &HeadlessOptions::default())?;
//! assert_eq!(run.metrics.outcome(), Outcome::Success);
//! let t = run.metrics.time_to_flashback_s().expect("flashback");
//! assert!(t > 0.5 && t < 3.0, "{t} s");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#[cfg(feature = "bench")]
#[cfg(feature = "bench")]
pub mod bench;
mod error;
mod field;
mod headless;
pub mod layers;
mod live;
pub mod mapping;
mod metrics;
pub mod needle;
pub mod palpation;
mod playback;
mod probe;
mod record;
pub mod script;
mod session;
mod simulated;
mod skin_view;
pub mod tissue;
mod trace;

pub use error::{SimError, TraceRowError};
pub use field::{SessionField, SessionView, session_field};
pub use headless::{HeadlessOptions, RunResult, TraceSummary, replay, run_driven, run_headless};
pub use live::{
    LiveClock, LiveEnd, LiveFrame, LiveOptions, LiveSession, LogTarget, SERVO_STATES,
    SIMULATED_TICK_S,
};
pub use metrics::{Metrics, NEAR_MISS_RANGE_MM, Outcome};
pub use playback::PlaybackDevice;
pub use probe::{ProbePlacement, ProbePlane, placement_at};
pub use record::{
    FLUSH_EVERY, Header, LOG_VERSION, Log, Record, Recorder, config_hash, config_json, read_log,
};
pub use session::{Session, SessionConfig, SkinMechanics, Snapshot, ToolMaterial, ToolMode};
pub use simulated::run_simulated;
pub use skin_view::SkinView;
pub use trace::{
    TRACE_HEADER, TickFacts, TraceEvent, TraceRow, Tracer, field_ran, read_trace, trace_channel,
};
