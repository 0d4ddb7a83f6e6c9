//! Haptic devices, the 1 kHz servo loop, force rendering and its safety limits.
//!
//! - [`HapticDevice`]: the device trait (tool state in, force out) and its implementations:
//!   [`VirtualDevice`] (a simulated handle driven by a script or the mouse), [`UdpDevice`]
//!   (an external driver over the UDP protocol of `docs/udp-protocol.md`) and, with the
//!   `openhaptics` feature, `OpenHapticsDevice` (Geomagic Touch / PHANToM through libHD
//!   loaded at run time) and, with the `haply` feature (not default), `HaplyInverse3`.
//! - [`Servo`]: the 1 kHz servo thread; [`ServoCore`] is its per-tick logic on any clock.
//! - [`ForceField`]: what the servo asks for a force each tick (implemented by the simulation).
//! - [`safety`]: clamp, rate limit, watchdog ramp, fade-in and emergency stop;
//!   [`pose_guard`]: the check of every pose before it touches any state.
//! - [`render`]: god-object spring-damper on a local plane, a stiff layer under the skin, the
//!   needle axis constraint.
//!
//! Units everywhere: mm, N, s; stiffness N/mm; damping N·s/m (damping force `b · v_mm_s / 1000`).

pub mod device;
pub mod field;
#[cfg(feature = "haply")]
pub mod haply;
#[cfg(feature = "openhaptics")]
#[allow(unsafe_code)]
pub mod openhaptics;
pub mod pose_guard;
pub mod render;
pub mod safety;
pub mod safety_log;
pub mod servo;
pub mod slot;
pub mod stats;
pub mod udp;
pub mod virtual_device;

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
pub use openhaptics::OpenHapticsDevice;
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
pub use udp::{
    ForcePacket, PacketError, PosePacket, UdpConfig, UdpCounters, UdpCounts, UdpDevice,
    decode_force_packet, decode_pose_packet, encode_force_packet, encode_pose_packet,
};
pub use virtual_device::{
    HandModel, TargetSetter, TargetSource, VirtualClock, VirtualDevice, VirtualDeviceConfig,
    VirtualHandle, VirtualTarget,
};
