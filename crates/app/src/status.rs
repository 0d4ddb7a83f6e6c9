//! What the haptic device is doing, in words for the HUD and the panel: ok, stale, tripped
//! (with the cause), emergency stop.
//!
//! [`device_status`] reads one published [`ServoState`]. A trip lasts only a few ticks (a pose
//! jump trips one tick, the ramp to zero 50 ms, the fade back in 200 ms) and a window drawing
//! one or two frames a second would rarely see it in the latest state, so the trainer takes
//! every tick from the servo's record channel into a [`DeviceMonitor`]: it tracks how long
//! the device has sent no pose and keeps a trip on show for [`TRIP_HOLD_S`] after it cleared.

use clem_haptics::{DeviceErrorKind, PoseFault, SafetyMode, ServoState, TripCause};
use std::fmt;

/// How long a trip stays on show after the force came back, s.
pub const TRIP_HOLD_S: f64 = 3.0;

/// Why the servo's watchdog took the force away, as the window says it: the servo's
/// [`TripCause`] and, when the device failed, how.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TripReason {
    /// The cause seen on the tick that tripped; `None` when that tick was not received (the
    /// window then says "watchdog").
    pub cause: Option<TripCause>,
    /// How the device failed, for [`TripCause::DeviceStale`] (lost, I/O, a vendor fault).
    pub device_error: Option<DeviceErrorKind>,
}

impl TripReason {
    /// A trip whose cause was not seen.
    pub const WATCHDOG: Self = Self {
        cause: None,
        device_error: None,
    };

    /// A trip for `cause`.
    pub fn of(cause: TripCause) -> Self {
        Self {
            cause: Some(cause),
            device_error: None,
        }
    }
}

impl fmt::Display for TripReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self.cause {
            Some(TripCause::PoseTooFast) => "pose jump",
            Some(TripCause::PoseNonFinite | TripCause::PoseOutsideWorkspace) => {
                "pose outside the workspace or not finite"
            }
            Some(TripCause::InputsStale) => "simulation inputs stale",
            Some(TripCause::NonFiniteForce) => "non-finite force",
            Some(TripCause::DeviceStale) => {
                device_error_text(self.device_error.unwrap_or(DeviceErrorKind::Stale))
            }
            Some(TripCause::EmergencyStop) => "emergency stop",
            None => "watchdog",
        })
    }
}

fn device_error_text(kind: DeviceErrorKind) -> &'static str {
    match kind {
        DeviceErrorKind::Unavailable => "device unavailable",
        DeviceErrorKind::Io => "device I/O error",
        DeviceErrorKind::Stale => "device stale",
        DeviceErrorKind::Lost => "device lost",
        DeviceErrorKind::Fault => "device fault",
        DeviceErrorKind::InvalidState => "device state not finite",
    }
}

/// What the device is doing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum DeviceStatus {
    /// The servo has not run a tick yet.
    #[default]
    Starting,
    /// Poses arrive and the force is the simulation's.
    Ok,
    /// The force fades back in after a trip or a released emergency stop (or at start).
    FadingIn,
    /// The device sends no fresh pose; the force is ramped to zero.
    Stale {
        /// How long since the last fresh pose, s (`None`: none arrived since the servo
        /// started).
        for_s: Option<f64>,
    },
    /// The watchdog took the force away.
    Tripped {
        /// Why.
        cause: TripReason,
        /// How long ago the force came back, s (`None`: it has not yet).
        cleared_s: Option<f64>,
    },
    /// The emergency stop is engaged: no force until it is released.
    EmergencyStop,
}

impl DeviceStatus {
    /// How serious it is: 0 fine, 1 a warning (fading in, a trip that cleared), 2 the force
    /// is off.
    pub fn severity(&self) -> u8 {
        match self {
            Self::Starting | Self::Ok => 0,
            Self::FadingIn
            | Self::Tripped {
                cleared_s: Some(_), ..
            } => 1,
            Self::Stale { .. } | Self::Tripped { .. } | Self::EmergencyStop => 2,
        }
    }

    /// The same status with durations left out: two states of one kind compare equal (for
    /// telling a change of state from time passing).
    pub fn kind(&self) -> Self {
        match *self {
            Self::Stale { .. } => Self::Stale { for_s: None },
            Self::Tripped { cause, cleared_s } => Self::Tripped {
                cause,
                cleared_s: cleared_s.map(|_| 0.0),
            },
            other => other,
        }
    }
}

impl fmt::Display for DeviceStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Starting => f.write_str("starting"),
            Self::Ok => f.write_str("ok"),
            Self::FadingIn => f.write_str("ok (force fading in)"),
            Self::Stale { for_s: Some(t) } => write!(f, "stale (no pose for {t:.1} s)"),
            Self::Stale { for_s: None } => f.write_str("stale (no pose yet)"),
            Self::Tripped {
                cause,
                cleared_s: None,
            } => write!(f, "tripped: {cause}"),
            Self::Tripped {
                cause,
                cleared_s: Some(t),
            } => write!(f, "tripped: {cause} (cleared {t:.1} s ago)"),
            Self::EmergencyStop => f.write_str("emergency stop"),
        }
    }
}

/// The cause of a trip this state shows, if any (the device's own staleness aside).
fn trip_cause(s: &ServoState) -> Option<TripReason> {
    let i = &s.safety.inputs;
    if i.pose_jump {
        Some(TripReason::of(TripCause::PoseTooFast))
    } else if i.pose_fault {
        Some(TripReason::of(match s.pose_fault {
            Some(PoseFault::NonFinite) => TripCause::PoseNonFinite,
            _ => TripCause::PoseOutsideWorkspace,
        }))
    } else if let Some(kind) = s.device_error.filter(|k| *k != DeviceErrorKind::Stale) {
        Some(TripReason {
            cause: Some(TripCause::DeviceStale),
            device_error: Some(kind),
        })
    } else if i.inputs_stale {
        Some(TripReason::of(TripCause::InputsStale))
    } else if s.safety.non_finite_force {
        Some(TripReason::of(TripCause::NonFiniteForce))
    } else {
        None
    }
}

/// The status one published state shows on its own: the emergency stop first, then a stale
/// device, then a trip with the cause seen on this tick (a ramp or hold whose cause was on an
/// earlier tick is [`TripReason::WATCHDOG`]). A stale device's duration is unknown here
/// (`for_s: None`); [`DeviceMonitor`] knows it.
pub fn device_status(s: &ServoState) -> DeviceStatus {
    let i = &s.safety.inputs;
    if *s == ServoState::default() {
        return DeviceStatus::Starting;
    }
    if i.emergency_stop || s.safety.mode == SafetyMode::EmergencyStop {
        return DeviceStatus::EmergencyStop;
    }
    let cause = trip_cause(s);
    let stale = i.device_stale && matches!(s.device_error, None | Some(DeviceErrorKind::Stale));
    match (stale, cause, s.safety.mode) {
        (true, None, _) => DeviceStatus::Stale { for_s: None },
        (_, Some(cause), _) => DeviceStatus::Tripped {
            cause,
            cleared_s: None,
        },
        (false, None, SafetyMode::RampingDown | SafetyMode::Stopped) => DeviceStatus::Tripped {
            cause: TripReason::WATCHDOG,
            cleared_s: None,
        },
        (false, None, SafetyMode::FadingIn) => DeviceStatus::FadingIn,
        (false, None, SafetyMode::Normal | SafetyMode::EmergencyStop) => DeviceStatus::Ok,
    }
}

/// Follows the servo's states (every tick from the record channel, or just the latest) and
/// says what the device is doing: how long it has been stale, and the last trip's cause kept
/// on show for [`TRIP_HOLD_S`] after the force came back.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DeviceMonitor {
    latest: Option<ServoState>,
    /// Servo time of the latest state with a fresh pose, s.
    last_fresh_s: Option<f64>,
    /// The latest trip's cause, and the servo time the force came back (`None`: not yet).
    trip: Option<(TripReason, Option<f64>)>,
}

impl DeviceMonitor {
    /// A monitor that has seen nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes one state (in tick order; a state older than the latest one seen is ignored, and
    /// so is the empty state a servo shows before its first tick).
    pub fn observe(&mut self, s: &ServoState) {
        if device_status(s) == DeviceStatus::Starting {
            return;
        }
        if self
            .latest
            .is_some_and(|l| s.tick < l.tick || (s.tick == l.tick && s.time_s <= l.time_s))
        {
            return;
        }
        self.latest = Some(*s);
        if !s.safety.inputs.device_stale {
            self.last_fresh_s = Some(s.time_s);
        }
        match device_status(s) {
            DeviceStatus::Tripped { cause, .. } => {
                // A ramp or hold whose cause was seen on an earlier tick keeps that cause.
                let known = matches!(self.trip, Some((c, None)) if c.cause.is_some());
                if cause.cause.is_some() || !known {
                    self.trip = Some((cause, None));
                }
            }
            DeviceStatus::Stale { .. } | DeviceStatus::EmergencyStop => self.trip = None,
            DeviceStatus::Ok | DeviceStatus::FadingIn | DeviceStatus::Starting => {
                if let Some((_, cleared @ None)) = &mut self.trip {
                    *cleared = Some(s.time_s);
                }
            }
        }
    }

    /// Forgets everything (a new servo starts its clock at zero).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// What the device is doing as of the latest state.
    pub fn status(&self) -> DeviceStatus {
        let Some(s) = &self.latest else {
            return DeviceStatus::Starting;
        };
        match device_status(s) {
            DeviceStatus::Stale { .. } => DeviceStatus::Stale {
                for_s: self.last_fresh_s.map(|t| (s.time_s - t).max(0.0)),
            },
            DeviceStatus::Tripped { .. } => match self.trip {
                Some((cause, _)) => DeviceStatus::Tripped {
                    cause,
                    cleared_s: None,
                },
                None => device_status(s),
            },
            now @ (DeviceStatus::Ok | DeviceStatus::FadingIn) => match self.trip {
                Some((cause, Some(at))) if s.time_s - at < TRIP_HOLD_S => DeviceStatus::Tripped {
                    cause,
                    cleared_s: Some((s.time_s - at).max(0.0)),
                },
                _ => now,
            },
            other => other,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clem_haptics::{SafetyInputs, SafetyStatus};

    fn state(tick: u64, mode: SafetyMode, inputs: SafetyInputs) -> ServoState {
        ServoState {
            tick,
            time_s: tick as f64 * 1e-3,
            safety: SafetyStatus {
                mode,
                inputs,
                ..SafetyStatus::default()
            },
            ..ServoState::default()
        }
    }

    fn stale() -> SafetyInputs {
        SafetyInputs {
            device_stale: true,
            ..SafetyInputs::default()
        }
    }

    #[test]
    fn one_state_says_ok_stale_tripped_or_stopped() {
        assert_eq!(
            device_status(&ServoState::default()),
            DeviceStatus::Starting
        );
        let ok = state(5, SafetyMode::Normal, SafetyInputs::default());
        assert_eq!(device_status(&ok).to_string(), "ok");
        let mut s = state(5, SafetyMode::RampingDown, stale());
        s.device_error = Some(DeviceErrorKind::Stale);
        assert_eq!(device_status(&s).to_string(), "stale (no pose yet)");
        let jump = state(
            5,
            SafetyMode::RampingDown,
            SafetyInputs {
                pose_jump: true,
                ..SafetyInputs::default()
            },
        );
        assert_eq!(device_status(&jump).to_string(), "tripped: pose jump");
        let fault = state(
            5,
            SafetyMode::Stopped,
            SafetyInputs {
                pose_fault: true,
                ..SafetyInputs::default()
            },
        );
        assert_eq!(
            device_status(&fault).to_string(),
            "tripped: pose outside the workspace or not finite"
        );
        let mut lost = state(5, SafetyMode::RampingDown, stale());
        lost.device_error = Some(DeviceErrorKind::Lost);
        assert_eq!(device_status(&lost).to_string(), "tripped: device lost");
        let estop = state(
            5,
            SafetyMode::EmergencyStop,
            SafetyInputs {
                emergency_stop: true,
                device_stale: true,
                ..SafetyInputs::default()
            },
        );
        assert_eq!(device_status(&estop).to_string(), "emergency stop");
        assert_eq!(device_status(&estop).severity(), 2);
        let held = state(5, SafetyMode::Stopped, SafetyInputs::default());
        assert_eq!(device_status(&held).to_string(), "tripped: watchdog");
        let fading = state(5, SafetyMode::FadingIn, SafetyInputs::default());
        assert_eq!(device_status(&fading), DeviceStatus::FadingIn);
        assert_eq!(device_status(&fading).severity(), 1);
    }

    #[test]
    fn monitor_times_a_stale_device_from_its_last_pose() {
        let mut m = DeviceMonitor::new();
        assert_eq!(m.status(), DeviceStatus::Starting);
        // What the servo's state slot holds before its first tick is no fresh pose.
        m.observe(&ServoState::default());
        assert_eq!(m.status(), DeviceStatus::Starting);
        m.observe(&state(0, SafetyMode::RampingDown, stale()));
        assert_eq!(m.status().to_string(), "stale (no pose yet)");
        m.observe(&state(30, SafetyMode::Stopped, stale()));
        assert_eq!(m.status().to_string(), "stale (no pose yet)");
        m.observe(&state(100, SafetyMode::Normal, SafetyInputs::default()));
        assert_eq!(m.status(), DeviceStatus::Ok);
        m.observe(&state(2600, SafetyMode::Stopped, stale()));
        assert_eq!(m.status().to_string(), "stale (no pose for 2.5 s)");
        // An older state (out of order) changes nothing.
        m.observe(&state(50, SafetyMode::Normal, SafetyInputs::default()));
        assert_eq!(m.status().to_string(), "stale (no pose for 2.5 s)");
        assert_eq!(m.status().kind(), DeviceStatus::Stale { for_s: None });
        m.reset();
        assert_eq!(m.status(), DeviceStatus::Starting);
    }

    #[test]
    fn monitor_keeps_a_trips_cause_through_the_ramp_and_for_a_while_after() {
        let jump = SafetyInputs {
            pose_jump: true,
            ..SafetyInputs::default()
        };
        let clear = SafetyInputs::default();
        let mut m = DeviceMonitor::new();
        m.observe(&state(1000, SafetyMode::Normal, clear));
        // One tick shows the jump; the ramp and the hold that follow do not.
        m.observe(&state(1001, SafetyMode::RampingDown, jump));
        m.observe(&state(1020, SafetyMode::RampingDown, clear));
        assert_eq!(m.status().to_string(), "tripped: pose jump");
        m.observe(&state(1060, SafetyMode::Stopped, clear));
        assert_eq!(m.status().to_string(), "tripped: pose jump");
        m.observe(&state(1061, SafetyMode::FadingIn, clear));
        m.observe(&state(2561, SafetyMode::Normal, clear));
        assert_eq!(
            m.status().to_string(),
            "tripped: pose jump (cleared 1.5 s ago)"
        );
        assert_eq!(m.status().severity(), 1);
        m.observe(&state(1061 + 3001, SafetyMode::Normal, clear));
        assert_eq!(m.status(), DeviceStatus::Ok);
        // A ramp whose cause was never received.
        m.observe(&state(5000, SafetyMode::RampingDown, clear));
        assert_eq!(m.status().to_string(), "tripped: watchdog");
        // The emergency stop overrides and forgets the trip.
        let estop = SafetyInputs {
            emergency_stop: true,
            ..SafetyInputs::default()
        };
        m.observe(&state(5001, SafetyMode::EmergencyStop, estop));
        assert_eq!(m.status(), DeviceStatus::EmergencyStop);
        m.observe(&state(5002, SafetyMode::FadingIn, clear));
        assert_eq!(m.status(), DeviceStatus::FadingIn);
    }
}
