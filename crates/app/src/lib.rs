//! The clem trainer window (eframe/egui): the 3D view, the stylus, the procedure's panels.
//!
//! - [`run_trainer`] opens the window ([`TrainerOptions`]: scene folder or CT, device, stereo,
//!   skin opacity); without a display it returns a one-line error pointing to
//!   `clem render --out FILE.png` and `clem sim --headless --script FILE`.
//! - The scene is built on a background thread with a loading screen ([`loading`]); the
//!   session runs in the 1 kHz servo thread (`clem_haptics::Servo`) on the chosen device
//!   ([`device`]); the mouse drives the virtual stylus ([`input`]).
//! - Each frame takes the servo's latest snapshot and draws exactly that: the skin deformed
//!   for its contact (only the changed vertex range uploaded), the needle and the tip at its
//!   tool pose ([`view3d`]); the panels ([`panels`], [`plot`]) show the same snapshot.
//! - What the device is doing (ok, stale, tripped with the cause, emergency stop: [`status`])
//!   is shown in the 3D view's corner and in the panel, and written to stderr when it changes.
//! - [`scene_cache`]: where the built-in phantom's and generated patients' scenes are cached
//!   (`$CLEM_CACHE_DIR`, `$XDG_CACHE_HOME/clem` or `$HOME/.cache/clem`) and how.
//! - [`measure_frame_cost`]: the per-frame CPU path without a window, for `clem bench`.
//!
//! Panels are functions of a `&mut egui::Ui` and plain state, so that `egui_kittest` renders
//! them in tests without a window.

mod app;
pub mod bench;
pub mod device;
pub mod frame_cost;
pub mod history;
pub mod input;
pub mod loading;
pub mod material;
pub mod panels;
pub mod plot;
pub mod recording;
pub mod replay;
pub mod scene_cache;
pub mod settings;
pub mod status;
mod trainer;
pub mod ultrasound_view;
pub mod view3d;

pub use app::{
    STATUS_EVERY_ENV, TrainerOptions, WINDOW_TITLE, check_display, no_display_message, run_trainer,
    status_every_from_env,
};
pub use device::DeviceChoice;
pub use frame_cost::{FrameCost, FrameCostOptions, Quantiles, measure_frame_cost};
pub use loading::SceneSource;
pub use panels::{PanelAction, PanelState};
pub use status::{DeviceMonitor, DeviceStatus, device_status};

/// Re-exported so that callers (tests, `clem`) name the same egui.
pub use eframe::egui;
