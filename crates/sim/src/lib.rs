//! The training procedure for clem: a needle (or a palpating finger) against the scene's
//! tissues, at the servo rate.
//!
//! - [`Session`]: per tick, the tool state in, the force out, with events and [`Metrics`];
//!   deterministic, so recorded sessions replay exactly ([`replay`]).
//! - [`needle`]: approach → skin contact (the skin tents with the fitted C-LEM stiffness) →
//!   puncture → insertion through the layers along the axis ([`layers`], by ray casts against
//!   the scene's meshes) with friction and cutting per tissue ([`tissue`], values with their
//!   sources) → the vein's lumen (flashback), or the artery, the pleura, bone.
//! - [`palpation`]: the skin and the clavicle under it felt as a stiffer layer.
//! - [`SessionField`]: the session as the servo's force field, publishing [`Snapshot`]s to
//!   the frame thread lock-free and records to the [`Recorder`] thread.
//! - [`Script`]: procedure scripts (TOML), planned into a hand trajectory for a virtual
//!   device; [`run_headless`] runs one through the real 1 kHz servo thread.
//! - [`SkinView`]: the Deformer applied to the skin with the contact the servo renders.
//! - [`LiveSession`]: the one runtime of a running procedure (servo, session, skin view, log)
//!   that the window, the headless runs, the frame-cost measurement and `clem bench` use.
//! - [`PlaybackDevice`]: a recorded session's tool states as a device, to watch it again.
//! - [`trace`]: the per-tick force trace (CSV), the tissue's force beside the device's.

pub mod bench;
mod error;
pub mod field;
pub mod headless;
pub mod layers;
pub mod live;
pub mod mapping;
pub mod metrics;
pub mod needle;
pub mod palpation;
pub mod playback;
pub mod probe;
pub mod record;
pub mod script;
pub mod session;
pub mod simulated;
pub mod skin_view;
pub mod tissue;
pub mod trace;

pub use error::SimError;
pub use field::{SessionField, SessionView, session_field};
pub use headless::{HeadlessOptions, RunResult, TraceSummary, replay, run_driven, run_headless};
pub use live::{LiveClock, LiveEnd, LiveFrame, LiveOptions, LiveSession, LogTarget};
pub use mapping::HapticMapping;
pub use metrics::{Metrics, Outcome};
pub use playback::PlaybackDevice;
pub use probe::{ProbePlacement, ProbePlane, placement_at};
pub use record::{Header, Log, Recorder, config_hash, config_json, read_log};
pub use script::{Script, Trajectory};
pub use session::{Session, SessionConfig, SkinMechanics, Snapshot, ToolMaterial, ToolMode};
pub use simulated::run_simulated;
pub use skin_view::SkinView;
pub use tissue::{NeedleModel, NeedleTissue};
pub use trace::{TRACE_HEADER, TraceEvent, TraceRow, Tracer, read_trace, trace_channel};
