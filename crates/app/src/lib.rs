//! The clem trainer window (eframe/egui): the 3D view, the stylus, the procedure's panels.
//! Its public API is what the `clem` command needs: [`run_trainer`] with its
//! [`TrainerOptions`], the device and material choices a command line makes, the records a
//! headless run writes, the frame-cost measurement, the scene cache, and (feature `bench`) the
//! rendering figures `clem bench` prints.
//!
//! - [`run_trainer`] opens the window (scene folder or CT, device, stereo, skin opacity);
//!   without a display it returns a one-line error pointing to `clem render --out FILE.png`
//!   and `clem sim --headless --script FILE`.
//! - The scene is built on a background thread behind a loading screen; the session runs in
//!   the 1 kHz servo thread (`clem_haptics::Servo`) on the chosen device ([`DeviceChoice`],
//!   [`open_device`]); the mouse drives the virtual stylus through a hand-speed driver thread.
//! - Each frame takes the servo's latest snapshot and draws exactly that: the skin deformed
//!   for its contact (only the moved vertices uploaded), the needle and the tip at its tool
//!   pose; the panels and the force plot show the same snapshot, and the device's status (ok,
//!   stale, tripped with the cause, emergency stop) is in the view's corner, the panel, and on
//!   stderr when it changes.
//! - [`scene_cache`]: where the built-in phantom's and generated patients' scenes are cached
//!   (`$CLEM_CACHE_DIR`, else the user's cache folder) and how.
//! - [`measure_frame_cost`]: the per-frame CPU path without a window, for `clem bench`.
//!
//! Panels are functions of a `&mut egui::Ui` and plain state, so that `egui_kittest` renders
//! them in the crate's tests without a window.
//!
//! # Example
//!
//! The trainer on the built-in phantom with the mouse as the stylus; on a machine without a
//! display it refuses in one line instead of opening (as on a CI machine):
//!
//! ```
//! let options = clem_app::TrainerOptions::default();
//! assert_eq!(options.device, clem_app::DeviceChoice::Virtual);
//! let headless = std::env::var_os("DISPLAY").is_none() && std::env::var_os("WAYLAND_DISPLAY").is_none();
//! if headless {
//!     let refused = clem_app::run_trainer(options).unwrap_err().to_string();
//!     assert!(refused.contains("clem sim --headless --script FILE"), "{refused}");
//! }
//! ```

mod app;
#[cfg(feature = "bench")]
pub mod bench;
mod device;
mod frame_cost;
mod history;
mod input;
mod loading;
mod material;
mod panels;
mod plot;
mod recording;
mod replay;
pub mod scene_cache;
mod settings;
mod status;
#[cfg(test)]
mod tests;
mod trainer;
mod ultrasound_view;
mod view3d;

pub use app::{STATUS_EVERY_ENV, TrainerOptions, run_trainer};
pub use device::{DeviceChoice, REAL_DEVICE_STANDOFF_MM, SceneMappedDevice, open_device};
pub use frame_cost::{FrameCost, FrameCostOptions, Quantiles, measure_frame_cost};
pub use loading::SceneSource;
pub use material::{
    FINGER_SET, MaterialChoice, NEEDLE_SET, choose_materials, params_json, profile_of_set,
};
pub use recording::{RecordsOptions, RunInfo, record_procedure};
pub use replay::ReplaySource;
pub use view3d::display_mesh;
