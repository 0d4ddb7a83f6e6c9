//! Wall-clock medians for the measurement functions each crate keeps beside its code (its
//! `bench` module); `clem bench` runs them and prints what they return.

use std::time::{Duration, Instant};

/// What a measurement function returns: its figures, or what stopped it (any error of the
/// crates it drives, or a sentence).
pub type BenchResult<T> = Result<T, Box<dyn std::error::Error + Send + Sync>>;

/// How much a measurement function repeats, and on what sizes: `clem bench --smoke` (every
/// path once, on small inputs, in seconds: the test suite's run), `--quick` (tens of seconds
/// to minutes) or the full run (the figures a note reports).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BenchSize {
    /// Every measurement once, on the smallest inputs: shows the paths work, times nothing
    /// worth reporting.
    Smoke,
    /// Fewer repetitions and smaller sizes than [`BenchSize::Full`].
    Quick,
    /// The repetitions and sizes the reported figures come from.
    Full,
}

impl BenchSize {
    /// The value for this size: `smoke`, `quick` or `full`.
    pub fn pick<T>(self, smoke: T, quick: T, full: T) -> T {
        match self {
            Self::Smoke => smoke,
            Self::Quick => quick,
            Self::Full => full,
        }
    }

    /// The size's name, as `clem bench --json` reports it: `smoke`, `quick` or `full`.
    pub fn name(self) -> &'static str {
        self.pick("smoke", "quick", "full")
    }
}

/// Median wall time of `reps` runs of `f` (at least one), after one warm-up run.
///
/// `f` is given the run's index, `0..reps`, and `usize::MAX` for the warm-up, so that a
/// benchmark can vary its input from run to run (a wandering contact, a new element).
pub fn median_time(reps: usize, mut f: impl FnMut(usize)) -> Duration {
    f(usize::MAX);
    let mut times: Vec<Duration> = (0..reps.max(1))
        .map(|k| {
            let t = Instant::now();
            f(k);
            t.elapsed()
        })
        .collect();
    times.sort_unstable();
    times[times.len() / 2]
}

/// The median of `values` (the upper one of an even count; `None` when empty).
pub fn median(mut values: Vec<f64>) -> Option<f64> {
    values.sort_by(f64::total_cmp);
    values.get(values.len() / 2).copied()
}

/// A duration in milliseconds.
pub fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_is_the_middle_run_and_the_warm_up_is_left_out() {
        // Runs sleep 60, 10, 30 ms; the warm-up 200 ms. The median is the 30 ms run (unless a
        // sleep overruns by 30 ms); the warm-up, counted, would have made it 60.
        let sleeps = [60, 10, 30];
        let t = median_time(3, |k| {
            let ms = sleeps.get(k).copied().unwrap_or(200);
            std::thread::sleep(Duration::from_millis(ms));
        });
        assert!(t >= Duration::from_millis(30), "{t:?}");
        assert!(t < Duration::from_millis(60), "{t:?}");
    }

    #[test]
    fn the_median_of_values_is_the_middle_one() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![4.0, 1.0, 3.0, 2.0]), Some(3.0));
        assert_eq!(median(Vec::new()), None);
    }
}
