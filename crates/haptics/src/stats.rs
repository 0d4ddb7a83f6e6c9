/// A histogram of non-negative values with fixed linear bins and an overflow bin; the exact
/// maximum is kept beside it. Recording never allocates.
#[derive(Clone, Debug)]
pub struct Histogram {
    bin_width: f64,
    bins: Vec<u64>,
    overflow: u64,
    count: u64,
    max: f64,
    sum: f64,
}

impl Histogram {
    /// `bins` bins of `bin_width` each, from 0 (values at or past `bins * bin_width` go to the
    /// overflow bin). Allocates once, here.
    pub fn new(bin_width: f64, bins: usize) -> Self {
        Self {
            bin_width: if bin_width > 0.0 { bin_width } else { 1.0 },
            bins: vec![0; bins.max(1)],
            overflow: 0,
            count: 0,
            max: 0.0,
            sum: 0.0,
        }
    }

    /// Adds one value (negative or NaN values are counted as 0).
    pub fn record(&mut self, value: f64) {
        let v = if value.is_finite() && value > 0.0 {
            value
        } else if value == f64::INFINITY {
            f64::MAX
        } else {
            0.0
        };
        let index = (v / self.bin_width) as usize; // saturating cast
        match self.bins.get_mut(index) {
            Some(b) => *b += 1,
            None => self.overflow += 1,
        }
        self.count += 1;
        self.sum += v;
        if v > self.max {
            self.max = v;
        }
    }

    /// Values recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The largest value recorded (0 when empty).
    pub fn max(&self) -> f64 {
        self.max
    }

    /// The mean value (0 when empty).
    pub fn mean(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.sum / self.count as f64
        }
    }

    /// The `q`-quantile (0 ≤ q ≤ 1), resolved to the upper edge of its bin and never above the
    /// maximum; the maximum when it falls in the overflow bin; 0 when empty.
    pub fn quantile(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let q = if q.is_finite() {
            q.clamp(0.0, 1.0)
        } else {
            1.0
        };
        let rank = ((q * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &c) in self.bins.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return ((i + 1) as f64 * self.bin_width).min(self.max);
            }
        }
        self.max
    }

    /// Forgets every value (keeps the bins).
    pub fn clear(&mut self) {
        self.bins.iter_mut().for_each(|b| *b = 0);
        self.overflow = 0;
        self.count = 0;
        self.max = 0.0;
        self.sum = 0.0;
    }
}

/// A summary of a servo run. All times in µs; copyable, so it crosses threads through a slot.
///
/// Servo tick statistics gathered without allocation: fixed-bin histograms allocated once when
/// the servo starts, and a copyable summary ([`ServoStats`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct ServoStats {
    /// Ticks run.
    pub ticks: u64,
    /// Wall time from the first tick to the last, s.
    pub elapsed_s: f64,
    /// Achieved tick rate, Hz (ticks − 1 over the elapsed time).
    pub rate_hz: f64,
    /// The nominal rate asked for, Hz.
    pub target_rate_hz: f64,
    /// Median of |actual period − nominal period|, µs.
    pub period_error_p50_us: f64,
    /// 99th percentile of the period error, µs.
    pub period_error_p99_us: f64,
    /// Largest period error, µs.
    pub period_error_max_us: f64,
    /// Ticks that started one period or more after their deadline (a tick was missed; the
    /// schedule then skips ahead instead of bursting to catch up).
    pub overruns: u64,
    /// Median compute time of a tick (device read, force field, safety, command, publish), µs.
    pub compute_p50_us: f64,
    /// 99th percentile of the tick compute time, µs.
    pub compute_p99_us: f64,
    /// Longest tick compute time, µs.
    pub compute_max_us: f64,
    /// Ticks on which the device read or command failed (stale included).
    pub device_errors: u64,
    /// Times the watchdog started a ramp to zero.
    pub watchdog_trips: u64,
    /// Ticks on which the force was clamped to the maximum.
    pub clamped_ticks: u64,
    /// Ticks on which the force rate limit acted.
    pub rate_limited_ticks: u64,
    /// Per-tick records dropped because the recorder channel was full.
    pub records_dropped: u64,
    /// Ticks on which the force field returned a non-finite force (replaced by a ramp to zero).
    pub non_finite_forces: u64,
}

/// Accumulates timing for a running servo (owned by the servo thread).
#[derive(Clone, Debug)]
pub struct TickStats {
    target_rate_hz: f64,
    period_error_us: Histogram,
    compute_us: Histogram,
    ticks: u64,
    first_s: Option<f64>,
    last_s: f64,
    overruns: u64,
}

impl TickStats {
    /// Preallocates the histograms: period error in 1 µs bins to 5 ms, compute time in
    /// 0.05 µs bins to 200 µs (beyond those, the exact maximum is still kept).
    pub fn new(target_rate_hz: f64) -> Self {
        Self {
            target_rate_hz,
            period_error_us: Histogram::new(1.0, 5_000),
            compute_us: Histogram::new(0.05, 4_000),
            ticks: 0,
            first_s: None,
            last_s: 0.0,
            overruns: 0,
        }
    }

    /// Records a tick that started at `start_s` (servo clock), `lateness_s` after its deadline,
    /// with a period error (vs. the previous tick) of `period_error_s` (ignored on the first
    /// tick) and a compute time of `compute_s`.
    pub fn record(&mut self, start_s: f64, period_error_s: Option<f64>, compute_s: f64) {
        if self.first_s.is_none() {
            self.first_s = Some(start_s);
        }
        self.last_s = start_s;
        self.ticks += 1;
        if let Some(e) = period_error_s {
            self.period_error_us.record(e.abs() * 1e6);
        }
        self.compute_us.record(compute_s * 1e6);
    }

    /// Counts a tick that started a period or more late.
    pub fn record_overrun(&mut self) {
        self.overruns += 1;
    }

    /// The timing part of the summary (counters for safety and devices are filled by the
    /// servo).
    pub fn summary(&self) -> ServoStats {
        let elapsed_s = self.first_s.map_or(0.0, |f| self.last_s - f);
        let rate_hz = if elapsed_s > 0.0 && self.ticks > 1 {
            (self.ticks - 1) as f64 / elapsed_s
        } else {
            0.0
        };
        ServoStats {
            ticks: self.ticks,
            elapsed_s,
            rate_hz,
            target_rate_hz: self.target_rate_hz,
            period_error_p50_us: self.period_error_us.quantile(0.5),
            period_error_p99_us: self.period_error_us.quantile(0.99),
            period_error_max_us: self.period_error_us.max(),
            overruns: self.overruns,
            compute_p50_us: self.compute_us.quantile(0.5),
            compute_p99_us: self.compute_us.quantile(0.99),
            compute_max_us: self.compute_us.max(),
            ..ServoStats::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_uniform_values() {
        let mut h = Histogram::new(1.0, 100);
        for v in 0..100 {
            h.record(v as f64 + 0.5);
        }
        assert_eq!(h.count(), 100);
        assert_eq!(h.quantile(0.5), 50.0);
        assert_eq!(h.quantile(0.99), 99.0);
        assert_eq!(h.quantile(1.0), 99.5);
        assert_eq!(h.max(), 99.5);
        assert!((h.mean() - 50.0).abs() < 1e-12);
    }

    #[test]
    fn overflow_reports_max_and_bad_values_do_not_panic() {
        let mut h = Histogram::new(1.0, 10);
        h.record(5.0);
        h.record(1e9);
        h.record(f64::NAN);
        h.record(-3.0);
        h.record(f64::INFINITY);
        assert_eq!(h.count(), 5);
        assert_eq!(h.quantile(1.0), f64::MAX);
        h.clear();
        assert_eq!(h.quantile(0.5), 0.0);
    }

    #[test]
    fn tick_stats_rate() {
        let mut s = TickStats::new(1000.0);
        for k in 0..1001 {
            let t = k as f64 * 1e-3;
            s.record(t, (k > 0).then_some(2e-6), 1e-6);
        }
        s.record_overrun();
        let sum = s.summary();
        assert_eq!(sum.ticks, 1001);
        assert!((sum.rate_hz - 1000.0).abs() < 1e-6);
        assert_eq!(sum.period_error_p50_us, 2.0);
        assert_eq!(sum.overruns, 1);
        assert!(sum.compute_p99_us <= 1.05);
    }
}
