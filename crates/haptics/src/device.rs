use std::sync::Arc;

use glam::{DQuat, DVec3};

/// Button bit of the first (front) stylus button, as in OpenHaptics' `HD_DEVICE_BUTTON_1`.
pub const BUTTON_1: u32 = 1 << 0;
/// Button bit of the second stylus button (`HD_DEVICE_BUTTON_2`).
pub const BUTTON_2: u32 = 1 << 1;

/// What a device reports about its tool (the stylus tip) at one instant.
///
/// Frame: the device's own frame, in millimetres. Mapping it into the scene (`world_from_device`)
/// is the caller's job.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToolState {
    /// Tool-tip position in mm, device frame.
    pub position_mm: DVec3,
    /// Orientation of the stylus (device frame from stylus frame).
    pub orientation: DQuat,
    /// Linear velocity of the tip in mm/s when the device measures it; `None` when it does not.
    /// The servo fills it with its own filtered estimate before the force field sees it.
    pub velocity_mm_s: Option<DVec3>,
    /// Buttons pressed, one bit each ([`BUTTON_1`], [`BUTTON_2`], ...).
    pub buttons: u32,
    /// When the device sampled this state, in seconds on the device's own monotonic clock.
    pub timestamp_s: f64,
}

impl Default for ToolState {
    fn default() -> Self {
        Self {
            position_mm: DVec3::ZERO,
            orientation: DQuat::IDENTITY,
            velocity_mm_s: None,
            buttons: 0,
            timestamp_s: 0.0,
        }
    }
}

impl ToolState {
    /// True when every number in the state is finite (a NaN pose must never reach a force field).
    pub fn is_finite(&self) -> bool {
        self.position_mm.is_finite()
            && self.orientation.is_finite()
            && self.velocity_mm_s.is_none_or(|v| v.is_finite())
            && self.timestamp_s.is_finite()
    }
}

/// What a device can do. Units: N, N/mm, mm.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Capabilities {
    /// Human-readable device name (model or driver).
    pub name: String,
    /// The largest force the device may be commanded, N (peak).
    pub max_force_n: f64,
    /// The force the device can hold continuously without overheating, N, when known.
    pub max_continuous_force_n: Option<f64>,
    /// The largest rendering stiffness the device stays stable with, N/mm.
    pub max_stiffness_n_per_mm: f64,
    /// Lower corner of the usable workspace box, mm, device frame.
    #[serde(serialize_with = "crate::device::vec3")]
    pub workspace_min_mm: DVec3,
    /// Upper corner of the usable workspace box, mm, device frame.
    #[serde(serialize_with = "crate::device::vec3")]
    pub workspace_max_mm: DVec3,
}

impl Capabilities {
    /// The Geomagic Touch (formerly SensAble PHANToM Omni), from 3D Systems' Touch data sheet:
    /// peak force 3.3 N, continuous 0.88 N, stiffness X 1.26 / Y 2.31 / Z 1.02 N/mm (the
    /// smallest, 1.02 N/mm, is reported here so that every axis is safe), usable workspace
    /// about 160 W × 120 H × 70 D mm, centred on the device origin. Apparent mass at the tip
    /// about 45 g (see [`crate::VirtualHandle::touch`]).
    pub fn geomagic_touch() -> Self {
        Self {
            name: "Geomagic Touch (nominal)".to_string(),
            max_force_n: 3.3,
            max_continuous_force_n: Some(0.88),
            max_stiffness_n_per_mm: 1.02,
            workspace_min_mm: DVec3::new(-80.0, -60.0, -35.0),
            workspace_max_mm: DVec3::new(80.0, 60.0, 35.0),
        }
    }

    /// The Novint Falcon, from Novint's specification: force above 2 lb (8.9 N), a workspace
    /// of 4 × 4 × 4 in (101.6 mm cube) centred on the device origin. Novint publishes neither a
    /// continuous force nor a stiffness; 2 N/mm is chosen, about twice the Touch's, for a
    /// stiffer parallel mechanism of similar size (measure it on a device before relying on it).
    pub fn novint_falcon() -> Self {
        Self {
            name: "Novint Falcon (nominal)".to_string(),
            max_force_n: 8.9,
            max_continuous_force_n: None,
            max_stiffness_n_per_mm: 2.0,
            workspace_min_mm: DVec3::splat(-50.8),
            workspace_max_mm: DVec3::splat(50.8),
        }
    }

    /// The Haply Inverse3 as `HaplyConfig::default` describes it (crates/haptics/src/haply.rs):
    /// deliberately conservative 3 N and 1 N/mm until measured on a device, a ±200 mm box.
    pub fn haply_inverse3() -> Self {
        Self {
            name: "Haply Inverse3 (conservative)".to_string(),
            max_force_n: 3.0,
            max_continuous_force_n: None,
            max_stiffness_n_per_mm: 1.0,
            workspace_min_mm: DVec3::splat(-200.0),
            workspace_max_mm: DVec3::splat(200.0),
        }
    }

    /// No limits: any force and stiffness, an unbounded workspace (forces are rendered as the
    /// tissue makes them; for studying the model, not for a real device).
    pub fn ideal() -> Self {
        Self {
            name: "ideal (no limits)".to_string(),
            max_force_n: f64::INFINITY,
            max_continuous_force_n: None,
            max_stiffness_n_per_mm: f64::INFINITY,
            workspace_min_mm: DVec3::NEG_INFINITY,
            workspace_max_mm: DVec3::INFINITY,
        }
    }

    /// True when `position_mm` lies inside the workspace box (faces included).
    pub fn contains(&self, position_mm: DVec3) -> bool {
        position_mm.cmpge(self.workspace_min_mm).all()
            && position_mm.cmple(self.workspace_max_mm).all()
    }
}

/// A device whose limits the virtual device takes (`--device-model`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum DeviceModel {
    /// [`Capabilities::geomagic_touch`].
    #[default]
    Touch,
    /// [`Capabilities::novint_falcon`].
    Falcon,
    /// [`Capabilities::haply_inverse3`].
    Inverse3,
    /// [`Capabilities::ideal`].
    Ideal,
}

impl DeviceModel {
    /// Every model, in the order `--device-model` lists them.
    pub const ALL: [Self; 4] = [Self::Touch, Self::Falcon, Self::Inverse3, Self::Ideal];

    /// The name on the command line: `touch`, `falcon`, `inverse3`, `ideal`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Touch => "touch",
            Self::Falcon => "falcon",
            Self::Inverse3 => "inverse3",
            Self::Ideal => "ideal",
        }
    }

    /// The model called `name` (as [`Self::name`] gives it).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }

    /// Its limits.
    pub fn capabilities(self) -> Capabilities {
        match self {
            Self::Touch => Capabilities::geomagic_touch(),
            Self::Falcon => Capabilities::novint_falcon(),
            Self::Inverse3 => Capabilities::haply_inverse3(),
            Self::Ideal => Capabilities::ideal(),
        }
    }
}

/// Why a device could not be opened, read or commanded.
///
/// The variants a servo tick can see (`Stale`, `Lost`, `Fault`, `InvalidState`) carry no
/// heap data, so reporting them never allocates.
#[derive(Debug, thiserror::Error, Clone)]
pub enum DeviceError {
    /// No device of that kind is attached or answering.
    #[error("haptic device not found: {0}")]
    NotFound(String),
    /// The device's runtime library could not be loaded.
    #[error(
        "{library} was not found (tried: {tried}); install the vendor runtime or point {env_var} at it"
    )]
    LibraryNotFound {
        /// The library's name, e.g. `libHD`.
        library: &'static str,
        /// Every file name or path tried, comma-separated.
        tried: String,
        /// The environment variable that may hold an explicit path.
        env_var: &'static str,
    },
    /// The library loaded but lacks a symbol this crate needs (an incompatible version).
    #[error("{library} lacks the function {symbol}: incompatible version")]
    MissingSymbol {
        /// The library's name.
        library: &'static str,
        /// The missing function.
        symbol: &'static str,
    },
    /// The device was found but could not be initialised.
    #[error("haptic device could not be initialised: {0}")]
    InitFailed(String),
    /// A network device could not bind or use its socket.
    #[error("haptic device socket error on {address}: {source}")]
    Socket {
        /// The address involved.
        address: String,
        /// What the OS said (shared, so that the error stays `Clone`).
        #[source]
        source: Arc<std::io::Error>,
    },
    /// No fresh state for longer than the device's timeout: the last state is too old to use.
    #[error("haptic device is stale: no fresh state for {age_ms:.1} ms")]
    Stale {
        /// Age of the newest state, ms (infinite when none ever arrived).
        age_ms: f64,
    },
    /// The device stopped answering or was disconnected.
    #[error("haptic device lost: {0}")]
    Lost(&'static str),
    /// The device or its driver reported an error code.
    #[error("haptic device fault: error code {code:#06x}")]
    Fault {
        /// The vendor's error code (e.g. OpenHaptics `HD_COMM_ERROR` = 0x0302).
        code: u32,
    },
    /// The device returned a state with non-finite numbers.
    #[error("haptic device returned a non-finite tool state")]
    InvalidState,
}

impl DeviceError {
    /// The allocation-free kind of this error, for publishing in servo state.
    pub fn kind(&self) -> DeviceErrorKind {
        match self {
            DeviceError::NotFound(_)
            | DeviceError::LibraryNotFound { .. }
            | DeviceError::MissingSymbol { .. }
            | DeviceError::InitFailed(_) => DeviceErrorKind::Unavailable,
            DeviceError::Socket { .. } => DeviceErrorKind::Io,
            DeviceError::Stale { .. } => DeviceErrorKind::Stale,
            DeviceError::Lost(_) => DeviceErrorKind::Lost,
            DeviceError::Fault { .. } => DeviceErrorKind::Fault,
            DeviceError::InvalidState => DeviceErrorKind::InvalidState,
        }
    }
}

/// A copyable summary of a [`DeviceError`] (what published servo state carries).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DeviceErrorKind {
    /// Not found, library missing, or initialisation failed.
    Unavailable,
    /// Socket or OS error.
    Io,
    /// No fresh state within the timeout.
    Stale,
    /// Disconnected.
    Lost,
    /// A vendor error code.
    Fault,
    /// Non-finite numbers in the state.
    InvalidState,
}

/// A haptic device: something that reports a tool pose and accepts a force.
///
/// The servo thread owns the device and calls [`read_state`](Self::read_state) then
/// [`command_force`](Self::command_force) once per tick (1 kHz). Implementations must not
/// allocate, block or sleep in those two calls; socket IO must be non-blocking.
///
/// The [`HapticDevice`] trait every device implements, the tool state it reports, its
/// capabilities and its errors.
pub trait HapticDevice: Send {
    /// The device's current tool state. `Err(DeviceError::Stale { .. })` when the newest state is
    /// older than the device's timeout; the servo then ramps the force to zero.
    fn read_state(&mut self) -> Result<ToolState, DeviceError>;

    /// Commands a force on the tool, N, device frame. The servo has already clamped it.
    fn command_force(&mut self, force_n: DVec3) -> Result<(), DeviceError>;

    /// What the device can do (called once when the servo starts, may allocate).
    fn capabilities(&self) -> Capabilities;
}

impl HapticDevice for Box<dyn HapticDevice> {
    fn read_state(&mut self) -> Result<ToolState, DeviceError> {
        (**self).read_state()
    }
    fn command_force(&mut self, force_n: DVec3) -> Result<(), DeviceError> {
        (**self).command_force(force_n)
    }
    fn capabilities(&self) -> Capabilities {
        (**self).capabilities()
    }
}

/// A vector as `[x, y, z]` (for serde, without glam's serde feature).
pub(crate) fn vec3<S: serde::Serializer>(v: &DVec3, s: S) -> Result<S::Ok, S::Error> {
    serde::Serialize::serialize(&v.to_array(), s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_messages_are_one_line() {
        let errors = [
            DeviceError::NotFound("x".into()),
            DeviceError::LibraryNotFound {
                library: "libHD",
                tried: "libHD.so".into(),
                env_var: "CLEM_LIBHD",
            },
            DeviceError::Stale { age_ms: 51.0 },
            DeviceError::Lost("peer gone"),
            DeviceError::Fault { code: 0x302 },
            DeviceError::InvalidState,
            DeviceError::Socket {
                address: "127.0.0.1:7777".into(),
                source: Arc::new(std::io::Error::from(std::io::ErrorKind::AddrInUse)),
            },
        ];
        for e in errors {
            let m = e.to_string();
            assert!(!m.contains('\n'), "{m}");
            assert!(!m.is_empty());
        }
        assert_eq!(
            DeviceError::Fault { code: 0x302 }.to_string(),
            "haptic device fault: error code 0x0302"
        );
    }

    #[test]
    fn finite_check_and_workspace() {
        let mut s = ToolState::default();
        assert!(s.is_finite());
        s.velocity_mm_s = Some(DVec3::new(f64::NAN, 0.0, 0.0));
        assert!(!s.is_finite());
        let c = Capabilities::geomagic_touch();
        assert!(c.contains(DVec3::ZERO));
        assert!(!c.contains(DVec3::new(0.0, 0.0, 100.0)));
    }
}
