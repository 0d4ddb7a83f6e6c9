use glam::{DQuat, DVec3};

use crate::device::{Capabilities, DeviceError, DeviceModel, HapticDevice, ToolState};
use crate::slot::{SlotReader, SlotWriter, slot};

/// Mechanics of the simulated handle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VirtualHandle {
    /// Apparent mass at the tip, kg.
    pub mass_kg: f64,
    /// Viscous damping of the mechanism, N·s/m.
    pub damping_n_s_per_m: f64,
}

impl VirtualHandle {
    /// A Geomagic Touch / PHANToM Omni class handle: apparent tip mass about 45 g (3D Systems'
    /// Touch data sheet, "apparent mass at tip"), and a small mechanism damping of 0.1 N·s/m
    /// (backdrive friction is under 0.26 N on that device; viscous damping is small).
    pub fn touch() -> Self {
        Self {
            mass_kg: 0.045,
            damping_n_s_per_m: 0.1,
        }
    }
}

impl Default for VirtualHandle {
    fn default() -> Self {
        Self::touch()
    }
}

/// The simulated hand holding the handle: a spring-damper from the handle to the target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HandModel {
    /// Stiffness of the grip, N/mm.
    pub stiffness_n_per_mm: f64,
    /// Damping of the grip, N·s/m.
    pub damping_n_s_per_m: f64,
}

impl Default for HandModel {
    /// A firm grip: 0.5 N/mm and 2 N·s/m (the arm's passive impedance is of this order).
    fn default() -> Self {
        Self {
            stiffness_n_per_mm: 0.5,
            damping_n_s_per_m: 2.0,
        }
    }
}

/// A pose target for the hand, as set from the trainer (mouse) thread.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VirtualTarget {
    /// Where the hand wants the tip, mm, device frame.
    pub position_mm: DVec3,
    /// Stylus orientation reported as-is.
    pub orientation: DQuat,
    /// Buttons reported as-is.
    pub buttons: u32,
}

impl Default for VirtualTarget {
    fn default() -> Self {
        Self {
            position_mm: DVec3::ZERO,
            orientation: DQuat::IDENTITY,
            buttons: 0,
        }
    }
}

/// Sets a [`VirtualDevice`]'s target from another thread (lock-free; never blocks the servo).
#[derive(Debug)]
pub struct TargetSetter {
    writer: SlotWriter<VirtualTarget>,
}

impl TargetSetter {
    /// Publishes a new target.
    pub fn set(&mut self, target: VirtualTarget) {
        self.writer.write(target);
    }

    /// Publishes a new target position with identity orientation and the given buttons.
    pub fn set_position(&mut self, position_mm: DVec3, buttons: u32) {
        self.writer.write(VirtualTarget {
            position_mm,
            orientation: DQuat::IDENTITY,
            buttons,
        });
    }
}

/// A scripted trajectory: target position (mm) as a function of device time (s).
pub type Trajectory = Box<dyn FnMut(f64) -> DVec3 + Send>;

/// Where the hand's target comes from.
pub enum TargetSource {
    /// A fixed point, mm.
    Fixed(DVec3),
    /// A scripted trajectory of device time.
    Scripted(Trajectory),
    /// A scripted trajectory of whole targets (position, orientation, buttons) over device
    /// time, s.
    ScriptedPoses(Box<dyn FnMut(f64) -> VirtualTarget + Send>),
    /// Set from another thread through a [`TargetSetter`].
    Shared(SlotReader<VirtualTarget>),
}

impl std::fmt::Debug for TargetSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TargetSource::Fixed(p) => f.debug_tuple("Fixed").field(p).finish(),
            TargetSource::Scripted(_) => f.write_str("Scripted(..)"),
            TargetSource::ScriptedPoses(_) => f.write_str("ScriptedPoses(..)"),
            TargetSource::Shared(_) => f.write_str("Shared(..)"),
        }
    }
}

/// How the device's time advances.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum VirtualClock {
    /// Wall-clock time: each read integrates the time elapsed since the previous one.
    Real,
    /// Simulated time: each read advances exactly `dt_s` (deterministic tests, replays).
    Stepped {
        /// Seconds per read (one servo tick).
        dt_s: f64,
    },
}

/// Configuration of a [`VirtualDevice`].
#[derive(Clone, Debug, PartialEq)]
pub struct VirtualDeviceConfig {
    /// The handle's mechanics.
    pub handle: VirtualHandle,
    /// The simulated hand.
    pub hand: HandModel,
    /// What the device reports as its capabilities: by default the Geomagic Touch's force and
    /// stiffness limits with an unbounded workspace, since a virtual device goes wherever its
    /// target source (a script, the mouse in scene coordinates) takes it; set the workspace to
    /// simulate a real device's travel.
    pub capabilities: Capabilities,
    /// Where the handle starts, mm.
    pub initial_position_mm: DVec3,
    /// The longest integration sub-step, s (the commanded force is held over a tick and the
    /// handle integrated in sub-steps of at most this, so the sampled force loop is modelled).
    pub max_substep_s: f64,
    /// Whether to report the handle's velocity (`false` makes the servo estimate it, as with a
    /// device that reports only positions).
    pub report_velocity: bool,
    /// The clock.
    pub clock: VirtualClock,
}

impl VirtualDeviceConfig {
    /// The virtual device with the force and stiffness limits of `model` (and an unbounded
    /// workspace, see [`Self::capabilities`]); the handle's mechanics stay the Touch's.
    pub fn for_model(model: DeviceModel) -> Self {
        let limits = model.capabilities();
        Self {
            capabilities: Capabilities {
                name: format!("virtual ({})", limits.name),
                workspace_min_mm: DVec3::NEG_INFINITY,
                workspace_max_mm: DVec3::INFINITY,
                ..limits
            },
            ..Self::default()
        }
    }
}

impl Default for VirtualDeviceConfig {
    /// The Touch's limits (as [`Self::for_model`] with [`DeviceModel::Touch`]).
    fn default() -> Self {
        Self {
            handle: VirtualHandle::touch(),
            hand: HandModel::default(),
            capabilities: Capabilities {
                name: "virtual (Geomagic Touch (nominal))".to_string(),
                workspace_min_mm: DVec3::NEG_INFINITY,
                workspace_max_mm: DVec3::INFINITY,
                ..Capabilities::geomagic_touch()
            },
            initial_position_mm: DVec3::ZERO,
            max_substep_s: 1e-4,
            report_velocity: true,
            clock: VirtualClock::Real,
        }
    }
}

/// A simulated haptic device.
///
/// [`VirtualDevice`]: a simulated haptic handle (a point mass with damping) pulled toward a
/// target by a stiff "hand" spring, so that force rendering can be run and tested for stability
/// without hardware.
///
/// The target is a fixed point, a scripted trajectory (a function of time) or a value set from
/// another thread (the trainer's mouse) through a lock-free [`slot`](crate::slot()).
///
/// Physics, per sub-step `h` (semi-implicit Euler, force held constant over the servo tick as a
/// real device's amplifier does — a zero-order hold):
///
/// ```text
/// F_total = F_commanded + k_hand (x_target − x) − b_hand v − b_device v
/// v ← v + h F_total / m          x ← x + h v
/// ```
///
/// Units: x in mm, v in mm/s, forces in N, `k_hand` in N/mm, dampings in N·s/m (so the damping
/// force is `b · v_mm_s / 1000`), mass in kg.
#[derive(Debug)]
pub struct VirtualDevice {
    config: VirtualDeviceConfig,
    source: TargetSource,
    position_mm: DVec3,
    velocity_mm_s: DVec3,
    force_n: DVec3,
    time_s: f64,
    started: Option<std::time::Instant>,
    last_target: VirtualTarget,
}

/// The longest stretch of wall-clock time one read integrates, s (a stalled thread must not
/// make the next read integrate for seconds).
const MAX_CATCH_UP_S: f64 = 0.05;

impl VirtualDevice {
    /// A device whose hand follows `source`.
    pub fn new(config: VirtualDeviceConfig, source: TargetSource) -> Self {
        let position_mm = config.initial_position_mm;
        Self {
            config,
            source,
            position_mm,
            velocity_mm_s: DVec3::ZERO,
            force_n: DVec3::ZERO,
            time_s: 0.0,
            started: None,
            last_target: VirtualTarget {
                position_mm,
                ..VirtualTarget::default()
            },
        }
    }

    /// A device following a scripted trajectory.
    pub fn scripted(
        config: VirtualDeviceConfig,
        trajectory: impl FnMut(f64) -> DVec3 + Send + 'static,
    ) -> Self {
        Self::new(config, TargetSource::Scripted(Box::new(trajectory)))
    }

    /// A device following a scripted trajectory of whole targets: position, orientation and
    /// buttons (e.g. a needle's axis and the palpation button) as functions of device time.
    pub fn scripted_poses(
        config: VirtualDeviceConfig,
        trajectory: impl FnMut(f64) -> VirtualTarget + Send + 'static,
    ) -> Self {
        Self::new(config, TargetSource::ScriptedPoses(Box::new(trajectory)))
    }

    /// A device driven from another thread (the trainer's mouse), with the setter for it.
    /// The target starts at the handle's initial position.
    pub fn shared(config: VirtualDeviceConfig) -> (Self, TargetSetter) {
        let initial = VirtualTarget {
            position_mm: config.initial_position_mm,
            ..VirtualTarget::default()
        };
        let (writer, reader) = slot(initial);
        (
            Self::new(config, TargetSource::Shared(reader)),
            TargetSetter { writer },
        )
    }

    /// Handle position, mm.
    pub fn position_mm(&self) -> DVec3 {
        self.position_mm
    }

    /// Handle velocity, mm/s.
    pub fn velocity_mm_s(&self) -> DVec3 {
        self.velocity_mm_s
    }

    /// Device time, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// The force last commanded, N.
    pub fn commanded_force_n(&self) -> DVec3 {
        self.force_n
    }

    /// Kinetic energy of the handle, J (m v² / 2 with v in m/s).
    pub fn kinetic_energy_j(&self) -> f64 {
        let v_m_s = self.velocity_mm_s * 1e-3;
        0.5 * self.config.handle.mass_kg * v_m_s.length_squared()
    }

    /// Energy stored in the hand spring, J (k x² / 2, k in N/m, x in m).
    pub fn hand_spring_energy_j(&self) -> f64 {
        let stretch_m = (self.last_target.position_mm - self.position_mm) * 1e-3;
        0.5 * self.config.hand.stiffness_n_per_mm * 1e3 * stretch_m.length_squared()
    }

    /// The configuration.
    pub fn config(&self) -> &VirtualDeviceConfig {
        &self.config
    }

    fn target_at(&mut self, t_s: f64) -> VirtualTarget {
        match &mut self.source {
            TargetSource::Fixed(p) => VirtualTarget {
                position_mm: *p,
                ..VirtualTarget::default()
            },
            TargetSource::Scripted(f) => VirtualTarget {
                position_mm: f(t_s),
                ..VirtualTarget::default()
            },
            TargetSource::ScriptedPoses(f) => f(t_s),
            TargetSource::Shared(reader) => *reader.read(),
        }
    }

    /// Integrates the handle over `duration_s` with the commanded force held constant.
    pub fn advance(&mut self, duration_s: f64) {
        if !(duration_s.is_finite() && duration_s > 0.0) {
            return;
        }
        let h_max = if self.config.max_substep_s.is_finite() && self.config.max_substep_s > 0.0 {
            self.config.max_substep_s
        } else {
            1e-4
        };
        let steps = (duration_s / h_max).ceil().max(1.0);
        let h = duration_s / steps;
        let m = self.config.handle.mass_kg.max(1e-6);
        let k_hand = self.config.hand.stiffness_n_per_mm;
        let b_total = self.config.hand.damping_n_s_per_m + self.config.handle.damping_n_s_per_m;
        // `steps` is at most MAX_CATCH_UP_S / h_max plus one in practice; the cast saturates.
        let n = steps as u64;
        for _ in 0..n {
            let target = self.target_at(self.time_s + h);
            let target_mm = if target.position_mm.is_finite() {
                target.position_mm
            } else {
                self.last_target.position_mm
            };
            self.last_target = VirtualTarget {
                position_mm: target_mm,
                ..target
            };
            let force_n = self.force_n + k_hand * (target_mm - self.position_mm)
                - b_total * self.velocity_mm_s * 1e-3;
            // a [m/s²] = F / m; in mm/s² times 1000.
            self.velocity_mm_s += h * force_n / m * 1e3;
            self.position_mm += h * self.velocity_mm_s;
            self.time_s += h;
        }
    }

    fn state(&self) -> ToolState {
        ToolState {
            position_mm: self.position_mm,
            orientation: self.last_target.orientation,
            velocity_mm_s: self.config.report_velocity.then_some(self.velocity_mm_s),
            buttons: self.last_target.buttons,
            timestamp_s: self.time_s,
        }
    }
}

impl HapticDevice for VirtualDevice {
    fn read_state(&mut self) -> Result<ToolState, DeviceError> {
        let dt_s = match self.config.clock {
            VirtualClock::Stepped { dt_s } => dt_s,
            VirtualClock::Real => {
                let now = std::time::Instant::now();
                match self.started {
                    None => {
                        self.started = Some(now);
                        0.0
                    }
                    Some(start) => {
                        let t = now.duration_since(start).as_secs_f64();
                        (t - self.time_s).min(MAX_CATCH_UP_S)
                    }
                }
            }
        };
        self.advance(dt_s);
        if let VirtualClock::Real = self.config.clock {
            // Keep device time on the wall clock even when catch-up was truncated.
            if let Some(start) = self.started {
                self.time_s = self.time_s.max(start.elapsed().as_secs_f64());
            }
        }
        let state = self.state();
        if state.is_finite() {
            Ok(state)
        } else {
            Err(DeviceError::InvalidState)
        }
    }

    fn command_force(&mut self, force_n: DVec3) -> Result<(), DeviceError> {
        self.force_n = if force_n.is_finite() {
            force_n
        } else {
            DVec3::ZERO
        };
        Ok(())
    }

    fn capabilities(&self) -> Capabilities {
        self.config.capabilities.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stepped() -> VirtualDeviceConfig {
        VirtualDeviceConfig {
            clock: VirtualClock::Stepped { dt_s: 1e-3 },
            ..VirtualDeviceConfig::default()
        }
    }

    #[test]
    fn hand_pulls_handle_to_fixed_target_and_it_settles() {
        let target = DVec3::new(10.0, 0.0, 0.0);
        let mut d = VirtualDevice::new(stepped(), TargetSource::Fixed(target));
        for _ in 0..2000 {
            d.read_state().unwrap();
        }
        let s = d.read_state().unwrap();
        assert!(
            (s.position_mm - target).length() < 0.05,
            "{:?}",
            s.position_mm
        );
        assert!((s.timestamp_s - 2.001).abs() < 1e-9);
    }

    #[test]
    fn constant_force_moves_handle_against_hand_spring() {
        // Equilibrium: F = k_hand x  =>  x = 1 N / 0.5 N/mm = 2 mm.
        let mut d = VirtualDevice::new(stepped(), TargetSource::Fixed(DVec3::ZERO));
        d.command_force(DVec3::new(0.0, 0.0, 1.0)).unwrap();
        for _ in 0..3000 {
            d.read_state().unwrap();
        }
        assert!(
            (d.position_mm().z - 2.0).abs() < 1e-3,
            "{}",
            d.position_mm()
        );
    }

    #[test]
    fn free_mass_accelerates_by_newton() {
        // No hand, no damping: x = F t² / (2 m); F = 0.045 N on 45 g gives 1 m/s² = 1000 mm/s².
        let cfg = VirtualDeviceConfig {
            hand: HandModel {
                stiffness_n_per_mm: 0.0,
                damping_n_s_per_m: 0.0,
            },
            handle: VirtualHandle {
                mass_kg: 0.045,
                damping_n_s_per_m: 0.0,
            },
            ..stepped()
        };
        let mut d = VirtualDevice::new(cfg, TargetSource::Fixed(DVec3::ZERO));
        d.command_force(DVec3::new(0.045, 0.0, 0.0)).unwrap();
        for _ in 0..100 {
            d.read_state().unwrap();
        }
        // t = 0.1 s: x = 0.5 * 1000 * 0.01 = 5 mm (semi-implicit Euler: within a sub-step's error).
        assert!(
            (d.position_mm().x - 5.0).abs() < 0.01,
            "{}",
            d.position_mm()
        );
        assert!((d.velocity_mm_s().x - 100.0).abs() < 1e-9);
    }

    #[test]
    fn scripted_and_shared_targets() {
        let mut d = VirtualDevice::scripted(stepped(), |t| DVec3::new(0.0, 5.0 * t, 0.0));
        for _ in 0..1000 {
            d.read_state().unwrap();
        }
        assert!(d.position_mm().y > 3.0);

        let (mut d, mut setter) = VirtualDevice::shared(stepped());
        setter.set_position(DVec3::new(0.0, 0.0, -4.0), crate::BUTTON_1);
        for _ in 0..2000 {
            d.read_state().unwrap();
        }
        let s = d.read_state().unwrap();
        assert!((s.position_mm.z + 4.0).abs() < 0.05);
        assert_eq!(s.buttons, crate::BUTTON_1);
    }

    #[test]
    fn non_finite_inputs_are_refused() {
        let mut d = VirtualDevice::scripted(stepped(), |_| DVec3::splat(f64::NAN));
        d.command_force(DVec3::new(f64::INFINITY, 0.0, 0.0))
            .unwrap();
        let s = d.read_state().unwrap();
        assert!(s.is_finite());
        assert_eq!(d.commanded_force_n(), DVec3::ZERO);
    }

    #[test]
    fn real_clock_advances() {
        let mut d = VirtualDevice::new(
            VirtualDeviceConfig::default(),
            TargetSource::Fixed(DVec3::X),
        );
        let a = d.read_state().unwrap().timestamp_s;
        std::thread::sleep(std::time::Duration::from_millis(5));
        let b = d.read_state().unwrap().timestamp_s;
        assert!(b > a);
    }
}
