//! Which haptic device drives the trainer, and how a real device's frame is placed in the scene.
//!
//! The virtual device is driven by the mouse through a [`TargetSetter`]; its frame *is* the
//! scene frame (patient LPS, mm). A real device (UDP bridge, OpenHaptics) reports positions in
//! its own frame (for a Touch: x to the user's right, y up, z toward the user, origin at the
//! centre of its workspace); [`SceneMappedDevice`] maps that frame into the scene so that the
//! device's origin lies [`REAL_DEVICE_STANDOFF_MM`] in front of the skin at the insertion site
//! with the device's axes matching the front view (device x → patient left +x, device y →
//! superior +z, device z → anterior −y). Forces go back through the inverse rotation.

use anyhow::{Context, Result, bail};
use clem_haptics::udp::{UdpConfig, UdpDevice};
use clem_haptics::{
    Capabilities, DeviceError, DeviceModel, HapticDevice, OpenHapticsDevice, TargetSetter,
    ToolState, VirtualDevice, VirtualDeviceConfig,
};
use glam::{DMat3, DQuat, DVec3};
use std::fmt;
use std::str::FromStr;

/// How far in front of the skin (along −y, anterior) a real device's origin is placed, mm.
pub const REAL_DEVICE_STANDOFF_MM: f64 = 40.0;

/// The haptic device the trainer uses (`--device` of `clem sim`).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum DeviceChoice {
    /// The simulated Touch-like handle, driven by the mouse.
    #[default]
    Virtual,
    /// An external driver over the UDP protocol, listening on this address (`udp:ADDR`,
    /// e.g. `udp:127.0.0.1:47000`).
    Udp(String),
    /// A Geomagic Touch / PHANToM through OpenHaptics' libHD, loaded at run time.
    OpenHaptics,
}

impl DeviceChoice {
    /// The command-line spelling: `virtual`, `udp:ADDR`, `openhaptics`.
    pub fn name(&self) -> String {
        match self {
            Self::Virtual => "virtual".to_owned(),
            Self::Udp(addr) => format!("udp:{addr}"),
            Self::OpenHaptics => "openhaptics".to_owned(),
        }
    }
}

impl fmt::Display for DeviceChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

impl FromStr for DeviceChoice {
    type Err = String;

    /// Parses `virtual` (or `mouse`), `udp:ADDR` and `openhaptics` (or `touch`, `phantom`).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim();
        let lower = t.to_ascii_lowercase();
        match lower.as_str() {
            "virtual" | "mouse" => Ok(Self::Virtual),
            "openhaptics" | "touch" | "phantom" => Ok(Self::OpenHaptics),
            _ => match lower.strip_prefix("udp:") {
                Some(_) if t.len() > 4 => Ok(Self::Udp(t[4..].to_owned())),
                Some(_) => {
                    Err("--device udp:ADDR needs an address, e.g. udp:127.0.0.1:47000".to_owned())
                }
                None => Err(format!(
                    "unknown device '{t}': expected virtual, udp:ADDR or openhaptics"
                )),
            },
        }
    }
}

/// A real device with its frame mapped into the scene: positions, velocities and orientations
/// go through `scene_from_device`, forces through its inverse.
#[derive(Debug)]
pub struct SceneMappedDevice<D> {
    inner: D,
    rotation: DQuat,
    translation_mm: DVec3,
}

impl<D: HapticDevice> SceneMappedDevice<D> {
    /// Maps `inner` so that its origin lands at `origin_in_scene_mm` with the front-view axes
    /// (device x → patient left +x, device y → superior +z, device z → anterior −y; forces go
    /// back through the inverse rotation).
    pub fn front_view(inner: D, origin_in_scene_mm: DVec3) -> Self {
        // Columns: where the device's x, y, z axes point in the scene.
        let m = DMat3::from_cols(DVec3::X, DVec3::Z, DVec3::NEG_Y);
        Self {
            inner,
            rotation: DQuat::from_mat3(&m),
            translation_mm: origin_in_scene_mm,
        }
    }

    /// A device position in the scene, mm.
    pub fn to_scene(&self, device_mm: DVec3) -> DVec3 {
        self.rotation * device_mm + self.translation_mm
    }
}

impl<D: HapticDevice> HapticDevice for SceneMappedDevice<D> {
    fn read_state(&mut self) -> Result<ToolState, DeviceError> {
        let s = self.inner.read_state()?;
        Ok(ToolState {
            position_mm: self.to_scene(s.position_mm),
            orientation: self.rotation * s.orientation,
            velocity_mm_s: s.velocity_mm_s.map(|v| self.rotation * v),
            ..s
        })
    }

    fn command_force(&mut self, force_n: DVec3) -> Result<(), DeviceError> {
        self.inner.command_force(self.rotation.inverse() * force_n)
    }

    fn capabilities(&self) -> Capabilities {
        let c = self.inner.capabilities();
        let (lo, hi) = (c.workspace_min_mm, c.workspace_max_mm);
        let corners = (0..8).map(|i| {
            self.to_scene(DVec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            ))
        });
        let (min, max) = corners.fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(a, b), p| (a.min(p), b.max(p)),
        );
        Capabilities {
            workspace_min_mm: min,
            workspace_max_mm: max,
            ..c
        }
    }
}

/// An opened device: what the servo owns, and for the virtual one the mouse's setter.
pub struct OpenedDevice {
    /// The device, in the scene frame.
    pub device: Box<dyn HapticDevice>,
    /// The virtual device's target setter (`None` for real devices).
    pub setter: Option<TargetSetter>,
    /// What to show as the device's name.
    pub label: String,
}

impl fmt::Debug for OpenedDevice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("OpenedDevice")
            .field("label", &self.label)
            .field("virtual", &self.setter.is_some())
            .finish_non_exhaustive()
    }
}

/// A device opened before the scene is known: the trainer opens it before its window, so
/// that a device that cannot be opened (a UDP address that is taken or not an address, no
/// OpenHaptics) is one error line and a failed start, not a window that waits for nothing.
/// [`PendingDevice::place`] puts it in the scene once the scene is ready.
pub enum PendingDevice {
    /// The virtual device with a device model's limits (made when placed: it starts at the
    /// hover point).
    Virtual(DeviceModel),
    /// A real device in its own frame.
    Real {
        /// The device.
        device: Box<dyn HapticDevice>,
        /// What to show as its name.
        label: String,
    },
}

impl fmt::Debug for PendingDevice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Virtual(model) => write!(f, "PendingDevice::Virtual({})", model.name()),
            Self::Real { label, .. } => f
                .debug_struct("PendingDevice::Real")
                .field("label", label)
                .finish_non_exhaustive(),
        }
    }
}

impl PendingDevice {
    /// Opens the chosen device: binds the UDP bridge's socket, or opens OpenHaptics; the
    /// virtual device needs nothing yet (it takes the limits of `model`; a real device reports
    /// its own).
    pub fn open(choice: &DeviceChoice, model: DeviceModel) -> Result<Self> {
        match choice {
            DeviceChoice::Virtual => Ok(Self::Virtual(model)),
            DeviceChoice::Udp(addr) => {
                if addr.trim().is_empty() {
                    bail!("--device udp:ADDR needs an address");
                }
                let device =
                    UdpDevice::bind(addr.as_str(), UdpConfig::default()).with_context(|| {
                        format!("cannot listen for the UDP haptic bridge on {addr}")
                    })?;
                let label = format!("UDP bridge on {}", device.local_addr());
                Ok(Self::Real {
                    device: Box::new(device),
                    label,
                })
            }
            DeviceChoice::OpenHaptics => {
                let device = OpenHapticsDevice::open()
                    .context("cannot open the OpenHaptics (Touch) device")?;
                let label = device.capabilities().name;
                Ok(Self::Real {
                    device: Box::new(device),
                    label,
                })
            }
        }
    }

    /// Puts the device in the scene: the virtual handle starts at `rest_mm` (outside the
    /// skin); a real device's origin is placed [`REAL_DEVICE_STANDOFF_MM`] in front of
    /// `skin_point_mm`.
    pub fn place(self, rest_mm: DVec3, skin_point_mm: DVec3) -> OpenedDevice {
        match self {
            Self::Virtual(model) => {
                let (device, setter) = VirtualDevice::shared(VirtualDeviceConfig {
                    initial_position_mm: rest_mm,
                    ..VirtualDeviceConfig::for_model(model)
                });
                OpenedDevice {
                    device: Box::new(device),
                    setter: Some(setter),
                    label: "virtual (mouse)".to_owned(),
                }
            }
            Self::Real { device, label } => {
                let origin = skin_point_mm - REAL_DEVICE_STANDOFF_MM * DVec3::Y;
                OpenedDevice {
                    device: Box::new(SceneMappedDevice::front_view(device, origin)),
                    setter: None,
                    label,
                }
            }
        }
    }
}

/// Opens the chosen device and puts it in the scene (a real device through
/// [`SceneMappedDevice::front_view`]).
pub fn open_device(
    choice: &DeviceChoice,
    model: DeviceModel,
    rest_mm: DVec3,
    skin_point_mm: DVec3,
) -> Result<OpenedDevice> {
    Ok(PendingDevice::open(choice, model)?.place(rest_mm, skin_point_mm))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_command_line_spellings() {
        assert_eq!("virtual".parse::<DeviceChoice>(), Ok(DeviceChoice::Virtual));
        assert_eq!(
            "udp:127.0.0.1:47000".parse::<DeviceChoice>(),
            Ok(DeviceChoice::Udp("127.0.0.1:47000".to_owned()))
        );
        assert_eq!(
            "OpenHaptics".parse::<DeviceChoice>(),
            Ok(DeviceChoice::OpenHaptics)
        );
        assert!("udp:".parse::<DeviceChoice>().is_err());
        let e = "haply".parse::<DeviceChoice>().unwrap_err();
        assert!(e.contains("virtual, udp:ADDR or openhaptics"), "{e}");
        for c in [
            DeviceChoice::Virtual,
            DeviceChoice::Udp("1.2.3.4:5".into()),
            DeviceChoice::OpenHaptics,
        ] {
            assert_eq!(c.name().parse::<DeviceChoice>(), Ok(c));
        }
    }

    #[test]
    fn a_udp_address_taken_or_not_an_address_is_refused_naming_it() {
        let taken = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let addr = taken.local_addr().unwrap().to_string();
        for bad in [addr.as_str(), "not-an-address"] {
            let e = PendingDevice::open(&DeviceChoice::Udp(bad.to_owned()), DeviceModel::Touch)
                .unwrap_err();
            let m = format!("{e:#}");
            assert!(m.contains(&format!("UDP haptic bridge on {bad}")), "{m}");
            assert!(!m.contains('\n'), "{m}");
        }
        let free = PendingDevice::open(
            &DeviceChoice::Udp("127.0.0.1:0".to_owned()),
            DeviceModel::Touch,
        )
        .unwrap();
        let opened = free.place(DVec3::ZERO, DVec3::new(0.0, 10.0, 0.0));
        assert!(
            opened.label.starts_with("UDP bridge on 127.0.0.1:"),
            "{}",
            opened.label
        );
        assert!(opened.setter.is_none());
        let virtual_device =
            PendingDevice::open(&DeviceChoice::Virtual, DeviceModel::Touch).unwrap();
        assert!(
            virtual_device
                .place(DVec3::ZERO, DVec3::ZERO)
                .setter
                .is_some()
        );
    }

    struct Fixed(ToolState, DVec3);
    impl HapticDevice for Fixed {
        fn read_state(&mut self) -> Result<ToolState, DeviceError> {
            Ok(self.0)
        }
        fn command_force(&mut self, force_n: DVec3) -> Result<(), DeviceError> {
            self.1 = force_n;
            Ok(())
        }
        fn capabilities(&self) -> Capabilities {
            Capabilities::geomagic_touch()
        }
    }

    #[test]
    fn mapped_device_points_toward_the_patient_and_returns_forces() {
        let state = ToolState {
            // The stylus 10 mm toward the user and 5 mm up.
            position_mm: DVec3::new(0.0, 5.0, 10.0),
            velocity_mm_s: Some(DVec3::new(0.0, 0.0, -1.0)),
            ..ToolState::default()
        };
        let origin = DVec3::new(1.0, 2.0, 3.0);
        let mut d = SceneMappedDevice::front_view(Fixed(state, DVec3::ZERO), origin);
        let s = d.read_state().unwrap();
        // Toward the user is anterior (−y); up is superior (+z).
        assert!((s.position_mm - (origin + DVec3::new(0.0, -10.0, 5.0))).length() < 1e-12);
        // Pushing away from the user goes posterior, into the patient.
        assert!((s.velocity_mm_s.unwrap() - DVec3::Y).length() < 1e-12);
        d.command_force(DVec3::new(0.0, -2.0, 0.0)).unwrap();
        // A force pushing the tool out of the patient (−y) pushes it toward the user (+z).
        assert!((d.inner.1 - DVec3::new(0.0, 0.0, 2.0)).length() < 1e-12);
        let c = d.capabilities();
        assert!(c.contains(origin));
        assert!((c.workspace_max_mm.z - origin.z - 60.0).abs() < 1e-9);
    }
}
