//! A small deterministic random number generator (SplitMix64, Steele, Lea & Flood 2014) with
//! the draws the phantom's noise and the patient generator need: the same seed gives the same
//! numbers on every platform.

/// SplitMix64's output function: a bijective 64-bit mix.
pub(crate) fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A standard normal from two 64-bit words (Box–Muller).
pub(crate) fn normal_from(h1: u64, h2: u64) -> f64 {
    let u1 = ((h1 >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let u2 = (h2 >> 11) as f64 / (1u64 << 53) as f64;
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A seeded stream of draws.
#[derive(Debug, Clone)]
pub(crate) struct Rng {
    state: u64,
}

impl Rng {
    /// The stream of `seed`.
    pub(crate) fn new(seed: u64) -> Self {
        Self {
            state: splitmix(seed),
        }
    }

    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        splitmix(self.state)
    }

    /// Uniform in `[lo, hi)`.
    pub(crate) fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let u = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    }

    /// Normal with `mean` and standard deviation `sd`, redrawn until it lies in `[lo, hi]`
    /// (a truncated normal; after 64 misses the nearest bound).
    pub(crate) fn normal(&mut self, mean: f64, sd: f64, lo: f64, hi: f64) -> f64 {
        for _ in 0..64 {
            let (a, b) = (self.next_u64(), self.next_u64());
            let x = mean + sd * normal_from(a, b);
            if (lo..=hi).contains(&x) {
                return x;
            }
        }
        mean.clamp(lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_deterministic_and_distributed_as_asked() {
        let mut a = Rng::new(7);
        let mut b = Rng::new(7);
        let xs: Vec<f64> = (0..20_000)
            .map(|_| a.normal(20.0, 6.0, -1e9, 1e9))
            .collect();
        let ys: Vec<f64> = (0..20_000)
            .map(|_| b.normal(20.0, 6.0, -1e9, 1e9))
            .collect();
        assert_eq!(xs, ys);
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64).sqrt();
        assert!(
            (mean - 20.0).abs() < 0.15 && (sd - 6.0).abs() < 0.15,
            "{mean} {sd}"
        );
        let mut c = Rng::new(8);
        let u: Vec<f64> = (0..10_000).map(|_| c.uniform(2.0, 4.0)).collect();
        assert!(u.iter().all(|v| (2.0..4.0).contains(v)));
        let m = u.iter().sum::<f64>() / u.len() as f64;
        assert!((m - 3.0).abs() < 0.03, "{m}");
        assert!((0..1000).all(|_| (0.0..=1.0).contains(&c.normal(0.5, 5.0, 0.0, 1.0))));
    }
}
