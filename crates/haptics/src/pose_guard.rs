use glam::DVec3;

use crate::device::Capabilities;
use crate::safety::SafetyConfig;

/// The most poses kept in the speed history (20 ms at 1 kHz needs 21; at higher servo rates
/// the window is covered by this many of the most recent poses, i.e. it shortens to
/// `HISTORY / rate`, which still catches any jump at 5 m/s above 0.3 mm per tick).
const HISTORY: usize = 64;

/// Why a pose was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PoseFault {
    /// A coordinate, the orientation, velocity or timestamp is NaN or infinite.
    NonFinite,
    /// The position lies farther than the margin outside the workspace box.
    OutsideWorkspace,
    /// The position implies a speed above the limit over some window.
    TooFast,
}

/// The check. Allocation-free after construction.
///
/// The servo's check of every pose a device reports, before the pose touches any state: a pose
/// that is not finite, lies outside the device's workspace (with a margin), or implies a speed
/// above a hand's over any window up to [`SafetyConfig::speed_window_s`] is refused. A refused
/// pose is never seen by the velocity estimate, the force field or the speed history: later
/// poses are judged against the good poses before it, so every step of a split jump is
/// refused, and once those are older than the window (20 ms) any pose inside the workspace is
/// accepted again (a device that really was moved, or re-zeroed, is not locked out).
///
/// Why a window and not a per-tick jump: a 100 mm jump sent as five 20 mm steps 1 ms apart
/// passes a 20 mm per-tick threshold on every tick, but is 20 m/s over any window. Checking
/// the new pose against every accepted pose of the last 20 ms catches a jump however it is
/// split (over windows longer than 20 ms a fast but real movement and a slow drift are not
/// told apart; the workspace check bounds where a slow drift can go).
#[derive(Clone, Debug)]
pub struct PoseGuard {
    min_mm: DVec3,
    max_mm: DVec3,
    max_speed_mm_s: f64,
    window_s: f64,
    period_s: f64,
    /// Accepted poses `(servo time s, position mm)`, a ring of [`HISTORY`] entries.
    history: [(f64, DVec3); HISTORY],
    len: usize,
    next: usize,
}

impl PoseGuard {
    /// A guard for a device with `capabilities` under the limits of `config`, for a servo of
    /// nominal period `period_s` (the shortest interval a speed is judged over).
    pub fn new(config: &SafetyConfig, capabilities: &Capabilities, period_s: f64) -> Self {
        let margin = if config.workspace_margin_mm.is_nan() {
            f64::INFINITY
        } else {
            config.workspace_margin_mm.max(0.0)
        };
        let speed = if config.max_speed_mm_s.is_nan() {
            f64::INFINITY
        } else {
            config.max_speed_mm_s.max(0.0)
        };
        let window = if config.speed_window_s.is_finite() {
            config.speed_window_s.max(0.0)
        } else {
            0.02
        };
        Self {
            min_mm: capabilities.workspace_min_mm - DVec3::splat(margin),
            max_mm: capabilities.workspace_max_mm + DVec3::splat(margin),
            max_speed_mm_s: speed,
            window_s: window,
            period_s: if period_s.is_finite() && period_s > 0.0 {
                period_s
            } else {
                1e-3
            },
            history: [(0.0, DVec3::ZERO); HISTORY],
            len: 0,
            next: 0,
        }
    }

    /// Checks `position_mm` (with `finite` telling whether the whole state is finite) at servo
    /// time `now_s`. Only an accepted pose enters the history.
    pub fn check(&mut self, position_mm: DVec3, finite: bool, now_s: f64) -> Result<(), PoseFault> {
        let verdict = self.judge(position_mm, finite, now_s);
        if verdict.is_ok() {
            self.history[self.next] = (now_s, position_mm);
            self.next = (self.next + 1) % HISTORY;
            self.len = (self.len + 1).min(HISTORY);
        }
        verdict
    }

    fn judge(&self, p: DVec3, finite: bool, now_s: f64) -> Result<(), PoseFault> {
        if !finite || !p.is_finite() {
            return Err(PoseFault::NonFinite);
        }
        if !(p.cmpge(self.min_mm).all() && p.cmple(self.max_mm).all()) {
            return Err(PoseFault::OutsideWorkspace);
        }
        for k in 0..self.len {
            let (t, q) = self.history[(self.next + HISTORY - 1 - k) % HISTORY];
            let age = now_s - t;
            if age > self.window_s {
                break;
            }
            // Judged over at least one period, so a tick that comes early (scheduling jitter)
            // cannot turn a normal step into a false "too fast".
            if (p - q).length() > self.max_speed_mm_s * age.max(self.period_s) {
                return Err(PoseFault::TooFast);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn guard() -> PoseGuard {
        PoseGuard::new(
            &SafetyConfig::default(),
            &Capabilities::geomagic_touch(),
            1e-3,
        )
    }

    #[test]
    fn a_hand_moving_at_two_metres_per_second_passes() {
        let mut g = guard();
        for k in 0..100 {
            let x = -80.0 + 2.0 * k as f64; // 2 mm per ms = 2 m/s
            assert_eq!(
                g.check(DVec3::new(x, 0.0, 0.0), true, k as f64 * 1e-3),
                Ok(())
            );
        }
    }

    #[test]
    fn a_jump_split_into_five_steps_is_refused() {
        let mut g = guard();
        for k in 0..10 {
            assert!(g.check(DVec3::ZERO, true, k as f64 * 1e-3).is_ok());
        }
        // 100 mm as five 20 mm steps 1 ms apart: every step is refused (judged against the
        // last good pose), and so is the tool resting at 100 mm until that pose is 20 ms old.
        for i in 1..=5 {
            let r = g.check(
                DVec3::new(20.0 * f64::from(i), 0.0, 0.0),
                true,
                (9 + i) as f64 * 1e-3,
            );
            assert_eq!(r, Err(PoseFault::TooFast), "step {i}");
        }
        let at_100 =
            |g: &mut PoseGuard, ms: f64| g.check(DVec3::new(100.0, 0.0, 0.0), true, ms * 1e-3);
        assert_eq!(at_100(&mut g, 28.0), Err(PoseFault::TooFast));
        assert_eq!(
            at_100(&mut g, 29.5),
            Ok(()),
            "20 ms after the last good pose"
        );
        assert_eq!(at_100(&mut g, 30.5), Ok(()));
    }

    #[test]
    fn steps_that_pass_one_by_one_but_add_up_within_the_window_are_refused() {
        let mut g = guard();
        assert!(g.check(DVec3::ZERO, true, 0.0).is_ok());
        // Ticks that come early (0.2 ms apart): each 3 mm step is judged over a whole period
        // (3 m/s) and passes ...
        assert!(g.check(DVec3::new(3.0, 0.0, 0.0), true, 0.2e-3).is_ok());
        // ... but the next is 6 mm from the first pose within one period: 6 m/s.
        assert_eq!(
            g.check(DVec3::new(6.0, 0.0, 0.0), true, 0.4e-3),
            Err(PoseFault::TooFast)
        );
        // 4.9 mm per 1 ms tick (4.9 m/s) passes for as long as it lasts.
        let mut g = guard();
        for k in 0..30 {
            let p = DVec3::new(-80.0 + 4.9 * k as f64, 0.0, 0.0);
            assert!(g.check(p, true, k as f64 * 1e-3).is_ok(), "{k}");
        }
    }

    #[test]
    fn absurd_and_non_finite_poses_are_refused() {
        let mut g = guard();
        assert!(g.check(DVec3::ZERO, true, 0.0).is_ok());
        assert_eq!(
            g.check(DVec3::new(1e308, 0.0, 0.0), true, 1e-3),
            Err(PoseFault::OutsideWorkspace)
        );
        assert_eq!(
            g.check(DVec3::new(1e155, 0.0, 0.0), true, 2e-3),
            Err(PoseFault::OutsideWorkspace)
        );
        assert_eq!(
            g.check(DVec3::new(f64::NAN, 0.0, 0.0), true, 3e-3),
            Err(PoseFault::NonFinite)
        );
        assert_eq!(g.check(DVec3::ZERO, false, 4e-3), Err(PoseFault::NonFinite));
        // 179 mm along x is inside the 80 mm box plus its 100 mm margin; 181 mm is not.
        assert_eq!(
            g.check(DVec3::new(181.0, 0.0, 0.0), true, 5e-3),
            Err(PoseFault::OutsideWorkspace)
        );
        assert!(g.check(DVec3::new(179.0, 0.0, 0.0), true, 30e-3).is_ok());
        // The refused poses left no trace: the speed is judged between good poses only.
        assert!(g.check(DVec3::new(178.0, 0.0, 0.0), true, 31e-3).is_ok());
    }
}
