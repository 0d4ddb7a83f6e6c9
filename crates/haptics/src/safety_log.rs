use crate::device::DeviceErrorKind;
use crate::pose_guard::PoseFault;
use crate::safety::SafetyMode;
use crate::servo::ServoState;

/// At most this many trips are kept with their times (the count goes on past it).
const MAX_TRIPS_KEPT: usize = 1000;

/// Why the force stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TripCause {
    /// The emergency stop was engaged.
    EmergencyStop,
    /// The device reported no fresh state (or failed).
    DeviceStale,
    /// A pose was refused: it was not finite.
    PoseNonFinite,
    /// A pose was refused: outside the workspace.
    PoseOutsideWorkspace,
    /// A pose was refused: faster than a hand.
    PoseTooFast,
    /// The force field's own inputs went stale (e.g. its recorder failed).
    InputsStale,
    /// The force field returned a non-finite force.
    NonFiniteForce,
}

impl TripCause {
    /// The cause of the trip on tick `s` (the first that holds, in the order of the variants).
    pub fn of(s: &ServoState) -> Self {
        let i = s.safety.inputs;
        if i.emergency_stop {
            Self::EmergencyStop
        } else if i.device_stale {
            Self::DeviceStale
        } else if let Some(fault) = s.pose_fault {
            match fault {
                PoseFault::NonFinite => Self::PoseNonFinite,
                PoseFault::OutsideWorkspace => Self::PoseOutsideWorkspace,
                PoseFault::TooFast => Self::PoseTooFast,
            }
        } else if i.inputs_stale {
            Self::InputsStale
        } else {
            Self::NonFiniteForce
        }
    }

    /// The name used in reports (`snake_case`).
    pub fn name(self) -> &'static str {
        match self {
            Self::EmergencyStop => "emergency_stop",
            Self::DeviceStale => "device_stale",
            Self::PoseNonFinite => "pose_non_finite",
            Self::PoseOutsideWorkspace => "pose_outside_workspace",
            Self::PoseTooFast => "pose_too_fast",
            Self::InputsStale => "inputs_stale",
            Self::NonFiniteForce => "non_finite_force",
        }
    }
}

impl std::fmt::Display for TripCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One trip: the force began to ramp to zero (or was cut by the emergency stop).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trip {
    /// Servo time of the trip, s.
    pub time_s: f64,
    /// Why.
    pub cause: TripCause,
}

/// The safety record of a run; fed every servo state in order.
///
/// What the servo's safety did over a run, read from its per-tick states on another thread
/// (the recorder's or the frame loop's): each trip with its time and cause, the stale periods
/// of the device, the largest force that reached the device, and any non-finite command.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SafetyLog {
    /// The trips, at most the first 1000 of them.
    pub trips: Vec<Trip>,
    /// Trips in all (more than `trips.len()` when the list is full).
    pub trip_count: u64,
    /// Periods during which the device was stale (rising edges of the stale condition).
    pub stale_periods: u64,
    /// The largest force magnitude commanded to the device, N.
    pub max_rendered_force_n: f64,
    /// Ticks on which the commanded force was not finite (never, by construction).
    pub non_finite_forces: u64,
    /// Ticks seen.
    pub ticks: u64,
    rendering: bool,
    stale: bool,
}

impl SafetyLog {
    /// An empty log (the servo starts as if rendering: a fault on its first tick is a trip).
    pub fn new() -> Self {
        Self {
            rendering: true,
            ..Self::default()
        }
    }

    /// Takes the servo's state of one tick (ticks in order; a gap in the ticks, e.g. dropped
    /// records, can hide a trip).
    pub fn observe(&mut self, s: &ServoState) {
        self.ticks += 1;
        let rendering = matches!(s.safety.mode, SafetyMode::Normal | SafetyMode::FadingIn);
        let cut = matches!(
            s.safety.mode,
            SafetyMode::RampingDown | SafetyMode::EmergencyStop
        );
        if self.rendering && cut {
            self.trip_count += 1;
            if self.trips.len() < MAX_TRIPS_KEPT {
                self.trips.push(Trip {
                    time_s: s.time_s,
                    cause: TripCause::of(s),
                });
            }
        }
        if cut || rendering {
            self.rendering = rendering;
        }
        let stale = s.safety.inputs.device_stale
            || matches!(
                s.device_error,
                Some(DeviceErrorKind::Stale | DeviceErrorKind::Lost)
            );
        if stale && !self.stale {
            self.stale_periods += 1;
        }
        self.stale = stale;
        let f = s.force_n.length();
        if f.is_finite() {
            self.max_rendered_force_n = self.max_rendered_force_n.max(f);
        } else {
            self.non_finite_forces += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::device::{Capabilities, DeviceError, HapticDevice, ToolState};
    use crate::servo::{ServoConfig, ServoCore};
    use glam::DVec3;

    /// Poses from a function of the tick (`None`: stale).
    struct Scripted<F>(F, u64);
    impl<F: FnMut(u64) -> Option<DVec3> + Send> HapticDevice for Scripted<F> {
        fn read_state(&mut self) -> Result<ToolState, DeviceError> {
            self.1 += 1;
            (self.0)(self.1)
                .map(|position_mm| ToolState {
                    position_mm,
                    ..ToolState::default()
                })
                .ok_or(DeviceError::Stale { age_ms: 60.0 })
        }
        fn command_force(&mut self, _: DVec3) -> Result<(), DeviceError> {
            Ok(())
        }
        fn capabilities(&self) -> Capabilities {
            Capabilities::geomagic_touch()
        }
    }

    #[test]
    fn trips_stale_periods_and_the_largest_force_are_counted() {
        let mut device = Scripted(
            |k| match k {
                500 => Some(DVec3::new(1e9, 0.0, 0.0)),
                1000..1100 | 1500..1600 => None,
                2000..2003 => Some(DVec3::new(40.0, 0.0, 0.0)),
                _ => Some(DVec3::ZERO),
            },
            0,
        );
        let mut core = ServoCore::new(&ServoConfig::default(), &device.capabilities());
        let mut field = |_: &ToolState, _: f64| DVec3::new(0.0, 5.0, 0.0);
        let mut log = SafetyLog::new();
        for k in 0..3000 {
            let estop = (2500..2600).contains(&k);
            log.observe(&core.tick(&mut device, &mut field, k as f64 * 1e-3, estop));
        }
        let causes: Vec<_> = log.trips.iter().map(|t| t.cause).collect();
        assert_eq!(
            causes,
            [
                TripCause::PoseOutsideWorkspace,
                TripCause::DeviceStale,
                TripCause::DeviceStale,
                TripCause::PoseTooFast,
                TripCause::EmergencyStop
            ]
        );
        assert!(
            (log.trips[0].time_s - 0.499).abs() < 1e-9,
            "{:?}",
            log.trips[0]
        );
        assert_eq!(log.trip_count, 5);
        assert_eq!(log.stale_periods, 2);
        assert!((log.max_rendered_force_n - 3.3).abs() < 1e-12);
        assert_eq!(log.non_finite_forces, 0);
        assert_eq!(log.ticks, 3000);
    }
}
