use glam::DVec3;

/// Safety limits. Units: N, N/ms, s, mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SafetyConfig {
    /// Largest force magnitude sent to the device, N. The servo uses the smaller of this and
    /// the device's `max_force_n` (the default, infinity, means "the device's maximum").
    pub max_force_n: f64,
    /// Largest change of force per millisecond, N/ms.
    pub max_force_rate_n_per_ms: f64,
    /// Duration of the watchdog's linear ramp to zero, s.
    pub ramp_down_s: f64,
    /// Duration of the linear fade-in after the watchdog or an emergency stop clears, s.
    pub fade_in_s: f64,
    /// A device pose implying a speed above this over any window up to
    /// [`speed_window_s`](Self::speed_window_s) is refused and trips the watchdog, mm/s.
    /// Default 5 m/s: fast reaching movements of the hand peak at about 1–2 m/s (Flash &
    /// Hogan 1985, J Neurosci 5:1688, minimum-jerk reaching; ballistic arm movements stay
    /// under ~3 m/s), so 5 m/s is well above anything a hand on a stylus does and well below
    /// what a corrupt or spoofed pose implies.
    pub max_speed_mm_s: f64,
    /// The longest window over which the speed is judged, s (20 ms: a jump split into small
    /// steps over up to 20 ticks at 1 kHz is still seen).
    pub speed_window_s: f64,
    /// A pose farther than this outside the device's usable workspace box is refused, mm. The
    /// usable box of a Touch (160 × 120 × 70 mm) is smaller than the reach of its arm, so the
    /// margin leaves room for the stylus at the edges of its travel and refuses only poses no
    /// desk device can report.
    pub workspace_margin_mm: f64,
    /// Fade the force in when the servo starts (the stylus may already be inside an object).
    pub fade_in_at_start: bool,
}

impl Default for SafetyConfig {
    /// Device maximum, 1 N/ms, 50 ms ramp down, 200 ms fade in, 5 m/s over up to 20 ms,
    /// 100 mm outside the workspace, fade in at start.
    fn default() -> Self {
        Self {
            max_force_n: f64::INFINITY,
            max_force_rate_n_per_ms: 1.0,
            ramp_down_s: 0.05,
            fade_in_s: 0.2,
            max_speed_mm_s: 5000.0,
            speed_window_s: 0.02,
            workspace_margin_mm: 100.0,
            fade_in_at_start: true,
        }
    }
}

/// What the safety filter is doing.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum SafetyMode {
    /// The field's force passes (clamped and rate limited).
    #[default]
    Normal,
    /// The watchdog is ramping the force linearly to zero.
    RampingDown,
    /// The force is held at zero until the watchdog's conditions clear.
    Stopped,
    /// The force fades back in linearly.
    FadingIn,
    /// Emergency stop: force zero, latched until reset.
    EmergencyStop,
}

/// The conditions the watchdog watches, as seen on one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SafetyInputs {
    /// The device reported no fresh state (or failed).
    pub device_stale: bool,
    /// The force field reported its own inputs stale.
    pub inputs_stale: bool,
    /// The device pose moved faster than a hand can (over some window up to the speed
    /// window); the pose was refused.
    pub pose_jump: bool,
    /// The device pose was refused as impossible: not finite, or outside the workspace (with
    /// its margin).
    pub pose_fault: bool,
    /// The emergency stop is engaged.
    pub emergency_stop: bool,
}

impl SafetyInputs {
    /// Whether any condition that trips the watchdog holds (the emergency stop aside).
    pub fn is_fault(&self) -> bool {
        self.device_stale || self.inputs_stale || self.pose_jump || self.pose_fault
    }
}

/// What safety did on one tick (published in the servo state).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SafetyStatus {
    /// The mode after this tick.
    pub mode: SafetyMode,
    /// The conditions seen this tick.
    pub inputs: SafetyInputs,
    /// The field's force was not finite this tick.
    pub non_finite_force: bool,
    /// The force was clamped to the maximum this tick.
    pub clamped: bool,
    /// The rate limit acted this tick.
    pub rate_limited: bool,
}

impl SafetyStatus {
    /// True when the force reaching the device is the field's (not ramped, stopped or faded).
    pub fn is_normal(&self) -> bool {
        self.mode == SafetyMode::Normal
    }
}

/// Counters kept by the filter.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SafetyCounters {
    /// Ramps to zero started.
    pub watchdog_trips: u64,
    /// Ticks clamped.
    pub clamped_ticks: u64,
    /// Ticks rate limited.
    pub rate_limited_ticks: u64,
    /// Ticks with a non-finite field force.
    pub non_finite_forces: u64,
}

/// The per-tick safety filter.
///
/// Force safety applied on every servo tick, after the force field and before the device:
///
/// 1. **Emergency stop**: force zero at once, latched (until the flag is reset), bypassing the
///    rate limit.
/// 2. **Watchdog**: when the device is stale, the force field reports stale inputs, the field's
///    force is not finite, or the servo refused the device's pose (non-finite, outside the
///    workspace, or moving faster than a hand: see [`crate::PoseGuard`]), the force ramps
///    *linearly* from its last output to zero over `ramp_down_s` (50 ms by default). The ramp
///    always runs to zero once started; afterwards the force stays zero until every condition
///    has cleared, then fades back in over `fade_in_s`.
/// 3. **Clamp**: the magnitude is limited to the maximum force (direction kept).
/// 4. **Rate limit**: the change of force per tick is limited to `max_force_rate_n_per_ms`
///    times the tick's duration (direction of the change kept).
/// 5. **Fade-in** (after a trip, an emergency stop, or at start): the clamped, rate-limited force
///    is scaled by `(t − t_fade) / fade_in_s`, so what reaches the device rises linearly from
///    zero to its clamped value over `fade_in_s` however much the field asks for.
///
/// Everything is allocation-free and clock-agnostic: the caller passes its time.
#[derive(Clone, Debug)]
pub struct SafetyFilter {
    max_force_n: f64,
    rate_n_per_s: f64,
    max_rate_dt_s: f64,
    ramp_down_s: f64,
    fade_in_s: f64,
    mode: SafetyMode,
    ramp_from_n: DVec3,
    ramp_start_s: f64,
    fade_start_s: Option<f64>,
    /// The clamped, rate-limited force before the fade, N (the rate limit's memory).
    last_limited_n: DVec3,
    last_output_n: DVec3,
    counters: SafetyCounters,
}

impl SafetyFilter {
    /// A filter with the limits of `config`, the force clamp taken as the smaller of
    /// `config.max_force_n` and `device_max_force_n`, for a servo of nominal period
    /// `period_s` (the rate limit never allows more than two periods' worth of change per
    /// tick, however late the tick).
    pub fn new(config: &SafetyConfig, device_max_force_n: f64, period_s: f64) -> Self {
        let pick = |v: f64| {
            if v.is_nan() {
                f64::INFINITY
            } else {
                v.max(0.0)
            }
        };
        let max_force_n = pick(config.max_force_n).min(pick(device_max_force_n));
        let positive = |v: f64, default: f64| if v.is_finite() && v > 0.0 { v } else { default };
        Self {
            max_force_n,
            rate_n_per_s: pick(config.max_force_rate_n_per_ms) * 1e3,
            max_rate_dt_s: 2.0 * positive(period_s, 1e-3),
            ramp_down_s: positive(config.ramp_down_s, 0.05),
            fade_in_s: positive(config.fade_in_s, 0.2),
            mode: if config.fade_in_at_start {
                SafetyMode::FadingIn
            } else {
                SafetyMode::Normal
            },
            ramp_from_n: DVec3::ZERO,
            ramp_start_s: 0.0,
            fade_start_s: None,
            last_limited_n: DVec3::ZERO,
            last_output_n: DVec3::ZERO,
            counters: SafetyCounters::default(),
        }
    }

    /// The force clamp in effect, N.
    pub fn max_force_n(&self) -> f64 {
        self.max_force_n
    }

    /// The current mode.
    pub fn mode(&self) -> SafetyMode {
        self.mode
    }

    /// The force last output, N.
    pub fn last_output_n(&self) -> DVec3 {
        self.last_output_n
    }

    /// The counters so far.
    pub fn counters(&self) -> SafetyCounters {
        self.counters
    }

    /// Filters the force field's `desired_n` for a tick at servo time `now_s` lasting `dt_s`,
    /// given the watchdog's `inputs`. Returns the force to command and what was done.
    pub fn apply(
        &mut self,
        desired_n: DVec3,
        inputs: SafetyInputs,
        now_s: f64,
        dt_s: f64,
    ) -> (DVec3, SafetyStatus) {
        let mut status = SafetyStatus {
            inputs,
            ..SafetyStatus::default()
        };
        let finite = desired_n.is_finite();
        if !finite {
            status.non_finite_force = true;
            self.counters.non_finite_forces += 1;
        }
        let desired_n = if finite { desired_n } else { DVec3::ZERO };

        if inputs.emergency_stop {
            self.mode = SafetyMode::EmergencyStop;
            self.last_output_n = DVec3::ZERO;
            self.last_limited_n = DVec3::ZERO;
            status.mode = self.mode;
            return (DVec3::ZERO, status);
        }
        if self.mode == SafetyMode::EmergencyStop {
            // Released: behave as after a completed ramp (fade back in once all is clear).
            self.mode = SafetyMode::Stopped;
        }

        let fault = inputs.is_fault() || !finite;
        match self.mode {
            SafetyMode::Normal | SafetyMode::FadingIn if fault => {
                self.mode = SafetyMode::RampingDown;
                self.ramp_from_n = self.last_output_n;
                self.ramp_start_s = now_s;
                self.fade_start_s = None;
                self.counters.watchdog_trips += 1;
            }
            SafetyMode::Stopped if !fault => {
                self.mode = SafetyMode::FadingIn;
                self.fade_start_s = Some(now_s);
                // The rate limit starts again from zero with the fade.
                self.last_limited_n = DVec3::ZERO;
            }
            _ => {}
        }

        let out = match self.mode {
            SafetyMode::Normal | SafetyMode::FadingIn => {
                let limited = self.clamp_and_limit(desired_n, dt_s, &mut status);
                self.last_limited_n = limited;
                if self.mode == SafetyMode::FadingIn {
                    let start = *self.fade_start_s.get_or_insert(now_s);
                    let s = (now_s - start) / self.fade_in_s;
                    if s >= 1.0 {
                        self.mode = SafetyMode::Normal;
                        self.fade_start_s = None;
                        limited
                    } else {
                        limited * s.max(0.0)
                    }
                } else {
                    limited
                }
            }
            SafetyMode::RampingDown => {
                // The ramp starts from what the device was last given (already within the
                // clamp); its slope is the watchdog's own, not the rate limit's.
                let s = 1.0 - (now_s - self.ramp_start_s) / self.ramp_down_s;
                if s <= 0.0 {
                    if fault {
                        self.mode = SafetyMode::Stopped;
                    } else {
                        // All clear as the ramp ends: the fade starts on this very tick.
                        self.mode = SafetyMode::FadingIn;
                        self.fade_start_s = Some(now_s);
                    }
                    DVec3::ZERO
                } else {
                    self.ramp_from_n * s.min(1.0)
                }
            }
            SafetyMode::Stopped | SafetyMode::EmergencyStop => DVec3::ZERO,
        };
        if self.mode != SafetyMode::Normal && self.mode != SafetyMode::FadingIn {
            self.last_limited_n = DVec3::ZERO;
        }

        self.last_output_n = out;
        status.mode = self.mode;
        (out, status)
    }

    /// The clamp (direction kept), then the rate limit against the last limited force.
    fn clamp_and_limit(&mut self, desired_n: DVec3, dt_s: f64, status: &mut SafetyStatus) -> DVec3 {
        let mut out = desired_n;
        let magnitude = out.length();
        if magnitude > self.max_force_n {
            out *= self.max_force_n / magnitude;
            status.clamped = true;
            self.counters.clamped_ticks += 1;
        }
        let dt = if dt_s.is_finite() {
            dt_s.clamp(0.0, self.max_rate_dt_s)
        } else {
            0.0
        };
        let max_step = self.rate_n_per_s * dt;
        let delta = out - self.last_limited_n;
        let step = delta.length();
        if step > max_step {
            out = self.last_limited_n + delta * (max_step / step);
            status.rate_limited = true;
            self.counters.rate_limited_ticks += 1;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1e-3;

    fn cfg() -> SafetyConfig {
        SafetyConfig {
            fade_in_at_start: false,
            ..SafetyConfig::default()
        }
    }

    /// A tiny deterministic generator (xorshift) for random inputs.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn vec(&mut self, scale: f64) -> DVec3 {
            DVec3::new(self.next() - 0.5, self.next() - 0.5, self.next() - 0.5) * 2.0 * scale
        }
    }

    #[test]
    fn force_never_exceeds_clamp_for_random_inputs() {
        let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
        let config = SafetyConfig {
            max_force_rate_n_per_ms: f64::INFINITY,
            ..cfg()
        };
        let mut f = SafetyFilter::new(&config, 3.3, DT);
        for k in 0..100_000 {
            let scale = 10f64.powf(rng.next() * 8.0 - 3.0);
            let mut desired = rng.vec(scale);
            if k % 997 == 0 {
                desired.x = f64::NAN;
            }
            let inputs = SafetyInputs {
                device_stale: rng.next() < 0.01,
                inputs_stale: rng.next() < 0.01,
                pose_jump: rng.next() < 0.01,
                pose_fault: rng.next() < 0.01,
                emergency_stop: rng.next() < 0.001,
            };
            let (out, _) = f.apply(desired, inputs, k as f64 * DT, DT * rng.next() * 3.0);
            assert!(out.is_finite());
            assert!(out.length() <= 3.3 * (1.0 + 1e-12), "{k}: {out}");
        }
        assert!(f.counters().clamped_ticks > 0);
    }

    #[test]
    fn clamp_keeps_direction() {
        let mut f = SafetyFilter::new(
            &SafetyConfig {
                max_force_rate_n_per_ms: f64::INFINITY,
                ..cfg()
            },
            3.3,
            DT,
        );
        let (out, st) = f.apply(
            DVec3::new(30.0, 40.0, 0.0),
            SafetyInputs::default(),
            0.0,
            DT,
        );
        assert!(st.clamped);
        assert!((out.length() - 3.3).abs() < 1e-12);
        assert!((out.normalize() - DVec3::new(0.6, 0.8, 0.0)).length() < 1e-12);
        // The configured clamp wins when it is lower than the device's.
        let g = SafetyFilter::new(
            &SafetyConfig {
                max_force_n: 2.0,
                ..cfg()
            },
            3.3,
            DT,
        );
        assert_eq!(g.max_force_n(), 2.0);
    }

    #[test]
    fn rate_limit_holds() {
        let mut f = SafetyFilter::new(
            &SafetyConfig {
                max_force_rate_n_per_ms: 0.25,
                ..cfg()
            },
            3.3,
            DT,
        );
        let mut rng = Rng(12345);
        let mut last = DVec3::ZERO;
        for k in 0..10_000 {
            let desired = if k % 50 < 25 {
                rng.vec(5.0)
            } else {
                DVec3::ZERO
            };
            let (out, _) = f.apply(desired, SafetyInputs::default(), k as f64 * DT, DT);
            assert!((out - last).length() <= 0.25 + 1e-12, "{k}");
            last = out;
        }
        // A step of 3 N takes 12 ticks at 0.25 N/ms.
        let mut f = SafetyFilter::new(
            &SafetyConfig {
                max_force_rate_n_per_ms: 0.25,
                ..cfg()
            },
            3.3,
            DT,
        );
        let mut n = 0;
        loop {
            let (out, _) = f.apply(DVec3::Z * 3.0, SafetyInputs::default(), n as f64 * DT, DT);
            n += 1;
            if (out.z - 3.0).abs() < 1e-12 {
                break;
            }
        }
        assert_eq!(n, 12);
        // A very late tick does not allow a bigger jump than two periods' worth.
        let mut f = SafetyFilter::new(
            &SafetyConfig {
                max_force_rate_n_per_ms: 0.25,
                ..cfg()
            },
            3.3,
            DT,
        );
        let (out, _) = f.apply(DVec3::Z * 3.0, SafetyInputs::default(), 0.0, 1.0);
        assert!((out.z - 0.5).abs() < 1e-12);
    }

    #[test]
    fn watchdog_ramps_linearly_to_zero_then_fades_back() {
        let mut f = SafetyFilter::new(&cfg(), 3.3, DT);
        let field = DVec3::new(0.0, 0.0, 2.0);
        let mut t = 0.0;
        for _ in 0..100 {
            f.apply(field, SafetyInputs::default(), t, DT);
            t += DT;
        }
        assert_eq!(f.last_output_n(), field);
        let stale = SafetyInputs {
            device_stale: true,
            ..SafetyInputs::default()
        };
        let t0 = t;
        let mut outs = Vec::new();
        for _ in 0..60 {
            let (out, st) = f.apply(field, stale, t, DT);
            outs.push((t - t0, out.z, st.mode));
            t += DT;
        }
        // Linear: 2 N * (1 - t / 50 ms), zero at and after 50 ms.
        for &(dt, z, _) in &outs {
            let want = (2.0 * (1.0 - dt / 0.05)).max(0.0);
            assert!((z - want).abs() < 1e-9, "t={dt}: {z} vs {want}");
        }
        assert_eq!(outs[59].2, SafetyMode::Stopped);
        assert_eq!(f.counters().watchdog_trips, 1);
        // Still zero while stale.
        let (out, _) = f.apply(field, stale, t, DT);
        assert_eq!(out, DVec3::ZERO);
        t += DT;
        // Clears: fades back in over 200 ms.
        let (out, st) = f.apply(field, SafetyInputs::default(), t, DT);
        assert_eq!(st.mode, SafetyMode::FadingIn);
        assert_eq!(out, DVec3::ZERO);
        for _ in 0..250 {
            t += DT;
            f.apply(field, SafetyInputs::default(), t, DT);
        }
        assert_eq!(f.mode(), SafetyMode::Normal);
        assert_eq!(f.last_output_n(), field);
    }

    #[test]
    fn one_tick_pose_jump_still_ramps_all_the_way_down() {
        let mut f = SafetyFilter::new(&cfg(), 3.3, DT);
        let field = DVec3::X;
        f.apply(field, SafetyInputs::default(), 0.0, DT);
        let jump = SafetyInputs {
            pose_jump: true,
            ..SafetyInputs::default()
        };
        let (out, st) = f.apply(DVec3::X * 100.0, jump, DT, DT);
        assert_eq!(st.mode, SafetyMode::RampingDown);
        assert!((out.x - 1.0).abs() < 1e-12);
        let mut t = 2.0 * DT;
        let mut last = out.x;
        while t < 0.0515 {
            let (out, _) = f.apply(DVec3::X * 100.0, SafetyInputs::default(), t, DT);
            assert!(out.x <= last + 1e-12);
            last = out.x;
            t += DT;
        }
        assert!(last.abs() < 1e-9);
    }

    #[test]
    fn non_finite_force_trips_the_watchdog() {
        let mut f = SafetyFilter::new(&cfg(), 3.3, DT);
        f.apply(DVec3::Y, SafetyInputs::default(), 0.0, DT);
        let (out, st) = f.apply(DVec3::splat(f64::NAN), SafetyInputs::default(), DT, DT);
        assert!(st.non_finite_force);
        assert_eq!(st.mode, SafetyMode::RampingDown);
        assert!(out.is_finite());
    }

    #[test]
    fn emergency_stop_is_immediate_and_latched_by_the_caller() {
        let mut f = SafetyFilter::new(&cfg(), 3.3, DT);
        f.apply(DVec3::Z * 3.0, SafetyInputs::default(), 0.0, DT);
        let estop = SafetyInputs {
            emergency_stop: true,
            ..SafetyInputs::default()
        };
        let (out, st) = f.apply(DVec3::Z * 3.0, estop, DT, DT);
        assert_eq!(out, DVec3::ZERO);
        assert_eq!(st.mode, SafetyMode::EmergencyStop);
        // Released: fades in from zero, never jumps.
        let (out, st) = f.apply(DVec3::Z * 3.0, SafetyInputs::default(), 2.0 * DT, DT);
        assert_eq!(out, DVec3::ZERO);
        assert_eq!(st.mode, SafetyMode::FadingIn);
    }

    #[test]
    fn fade_in_at_start() {
        let mut f = SafetyFilter::new(&SafetyConfig::default(), 3.3, DT);
        let (out, st) = f.apply(DVec3::Z, SafetyInputs::default(), 5.0, DT);
        assert_eq!(st.mode, SafetyMode::FadingIn);
        assert_eq!(out, DVec3::ZERO);
        let (out, _) = f.apply(DVec3::Z, SafetyInputs::default(), 5.1, DT);
        assert!((out.z - 0.5).abs() < 1e-12);
    }
}
