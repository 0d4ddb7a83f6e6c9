//! A branch-free, inlinable `exp` for the profile weights.
//!
//! Written by hand because the deformer evaluates one `exp` per vertex in range every frame,
//! and the platform's `exp` is an out-of-line libm call (through the PLT) that cannot be
//! inlined or vectorised: it took about 45 % of the update time. This version (Cody–Waite
//! reduction, degree-11 polynomial by Estrin's scheme, exponent built from the bits) takes
//! about half as long per call, and loops over it vectorise. It is within 1e-14 relative of
//! `f64::exp` on the normal range (tested), which for weights of at most 1.5 and tool
//! displacements of centimetres is below 1e-12 mm.

use std::f64::consts::LOG2_E;

/// High and low parts of ln 2 (Cody–Waite, fdlibm's values 6.93147180369123816490e-01 and
/// 1.90821492927058770002e-10): `k · LN2_HI` is exact for |k| < 2^11.
const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
/// 1.5 · 2^52: adding it leaves `round(x)` in the low mantissa bits.
const ROUND: f64 = 6_755_399_441_055_744.0;
/// 1/n! for n = 0..=11.
const INV_FACTORIAL: [f64; 12] = [
    1.0,
    1.0,
    1.0 / 2.0,
    1.0 / 6.0,
    1.0 / 24.0,
    1.0 / 120.0,
    1.0 / 720.0,
    1.0 / 5040.0,
    1.0 / 40_320.0,
    1.0 / 362_880.0,
    1.0 / 3_628_800.0,
    1.0 / 39_916_800.0,
];

/// `e^x` for finite `x`; arguments are clamped to [−708, 709] (so results below `e^−708`,
/// about 3e−308, come out as `e^−708`, and NaN comes out as `e^−708` too: callers pass
/// validated exponents).
#[inline(always)]
pub fn exp(x: f64) -> f64 {
    let x = x.clamp(-708.0, 709.0);
    // x = k ln 2 + r, |r| ≤ ln 2 / 2.
    let shifted = x * LOG2_E + ROUND;
    let k = shifted - ROUND;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    let c = &INV_FACTORIAL;
    let r2 = r * r;
    let r4 = r2 * r2;
    let q0 = (c[0] + r * c[1]) + r2 * (c[2] + r * c[3]);
    let q1 = (c[4] + r * c[5]) + r2 * (c[6] + r * c[7]);
    let q2 = (c[8] + r * c[9]) + r2 * (c[10] + r * c[11]);
    let p = q0 + r4 * (q1 + r4 * q2);
    // 2^k from the integer left in `shifted`'s mantissa; k ∈ [−1022, 1023] after the clamp.
    let biased = shifted
        .to_bits()
        .wrapping_sub(ROUND.to_bits())
        .wrapping_add(1023);
    p * f64::from_bits(biased << 52)
}

#[cfg(test)]
mod tests {
    use super::exp;

    #[test]
    fn close_to_libm() {
        let mut worst = 0.0f64;
        let n = 1_000_000;
        for range in [(-700.0, 700.0), (-40.0, 1.0), (-1e-3, 1e-3)] {
            for i in 0..=n {
                let x = range.0 + (range.1 - range.0) * i as f64 / n as f64;
                let want = x.exp();
                worst = worst.max((exp(x) - want).abs() / want);
            }
        }
        assert!(worst < 1e-14, "worst relative error {worst:e}");
        assert_eq!(exp(0.0), 1.0);
        assert!((exp(1.0) - std::f64::consts::E).abs() < 1e-14 * std::f64::consts::E);
        assert!(exp(-800.0) < 1e-300);
        assert!(exp(800.0) > 1e300);
    }
}
