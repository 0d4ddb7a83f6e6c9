//! Haptic devices, the 1 kHz servo loop, force rendering and its safety limits.
//!
//! - [`HapticDevice`]: the device trait (tool state in, force out) and its implementations:
//!   [`VirtualDevice`] (a simulated handle driven by a script or the mouse), [`udp::UdpDevice`]
//!   (an external driver over the UDP protocol of `docs/udp-protocol.md`) and, with the
//!   `openhaptics` feature, `OpenHapticsDevice` (Geomagic Touch / PHANToM through libHD
//!   loaded at run time) and, with the `haply` feature (not default), `HaplyInverse3`.
//! - [`Servo`]: the 1 kHz servo thread; [`ServoCore`] is its per-tick logic on any clock.
//! - [`ForceField`]: what the servo asks for a force each tick (implemented by the simulation).
//! - [`SafetyFilter`]: clamp, rate limit, watchdog ramp, fade-in and emergency stop;
//!   [`PoseGuard`]: the check of every pose before it touches any state.
//! - [`GodObject`]: god-object spring-damper on a local plane, a stiff layer under the skin, the
//!   needle axis constraint.
//!
//! Units everywhere: mm, N, s; stiffness N/mm; damping N·s/m (damping force `b · v_mm_s / 1000`).
//!
//! # Example
//!
//! A simulated Touch-class handle on a stepped 1 ms clock, its hand pulling the tip from 5 mm
//! above the skin (the plane z = 0, normal +z) to 5 mm under it; the servo's per-tick logic
//! renders the skin against the contact the frame thread publishes (here every 16 ticks, about
//! 60 Hz). After a second of servo time the tip rests in the skin, the start-up fade-in is over,
//! and the force pushes the tip back out along the normal: the skin's stiffness times the depth.
//!
//! ```
//! use clem_haptics::{
//!     ContactPlane, HapticDevice, LocalContact, SafetyMode, ServoConfig, ServoCore, ServoState,
//!     SurfaceField, SurfaceFieldConfig, SurfaceParams, TargetSource, VirtualClock,
//!     VirtualDevice, VirtualDeviceConfig,
//! };
//! use glam::DVec3;
//!
//! let mut device = VirtualDevice::new(
//!     VirtualDeviceConfig {
//!         clock: VirtualClock::Stepped { dt_s: 1e-3 },
//!         initial_position_mm: DVec3::new(0.0, 0.0, 5.0),
//!         ..VirtualDeviceConfig::default()
//!     },
//!     TargetSource::Fixed(DVec3::new(0.0, 0.0, -5.0)),
//! );
//! let (mut skin, mut publisher) = SurfaceField::new(SurfaceFieldConfig::default());
//! let contact = LocalContact {
//!     plane: ContactPlane::new(DVec3::ZERO, DVec3::Z),
//!     layer: None,
//! };
//! let mut servo = ServoCore::new(&ServoConfig::default(), &device.capabilities());
//! let mut state = ServoState::default();
//! for tick in 0..1000 {
//!     if tick % 16 == 0 {
//!         publisher.publish(contact);
//!     }
//!     state = servo.tick(&mut device, &mut skin, tick as f64 * 1e-3, false);
//! }
//! let depth_mm = -state.tool.position_mm.z;
//! assert!(depth_mm > 1.0, "the hand pressed the tip {depth_mm} mm into the skin");
//! assert_eq!(state.safety.mode, SafetyMode::Normal);
//! let pushback_n = DVec3::Z * SurfaceParams::default().stiffness_n_per_mm * depth_mm;
//! assert!(
//!     (state.force_n - pushback_n).length() < 0.01,
//!     "force {} N, expected {pushback_n} N",
//!     state.force_n
//! );
//! ```

mod device;
mod field;
#[cfg(feature = "haply")]
mod haply;
#[cfg(feature = "openhaptics")]
#[allow(unsafe_code)]
mod openhaptics;
mod pose_guard;
mod render;
mod safety;
mod safety_log;
mod servo;
mod slot;
mod stats;
pub mod udp;
mod virtual_device;

pub use device::{
    BUTTON_1, BUTTON_2, Capabilities, DeviceError, DeviceErrorKind, DeviceModel, HapticDevice,
    ToolState,
};
pub use field::{
    ContactPublisher, ForceField, LocalContact, NoForce, ReferenceField, SurfaceField,
    SurfaceFieldConfig,
};
#[cfg(feature = "haply")]
pub use haply::{HaplyConfig, HaplyInverse3};
#[cfg(feature = "openhaptics")]
pub use openhaptics::{LIBHD_ENV, OpenHapticsDevice, default_library_names};
pub use pose_guard::{PoseFault, PoseGuard};
pub use render::{
    AxisConstraintParams, AxisForce, ContactPlane, GodObject, LayeredSurface, NeedleAxis,
    NeedleAxisConstraint, StiffLayer, SurfaceForce, SurfaceParams,
};
pub use safety::{SafetyConfig, SafetyFilter, SafetyInputs, SafetyMode, SafetyStatus};
pub use safety_log::{SafetyLog, Trip, TripCause};
pub use servo::{
    EmergencyStop, Servo, ServoConfig, ServoCore, ServoError, ServoHandle, ServoReport, ServoState,
    TickRecord, measure_servo,
};
pub use slot::{SlotReader, SlotWriter, slot};
pub use stats::{Histogram, ServoStats, TickStats};
pub use virtual_device::{
    HandModel, TargetSetter, TargetSource, VirtualClock, VirtualDevice, VirtualDeviceConfig,
    VirtualHandle, VirtualTarget,
};
