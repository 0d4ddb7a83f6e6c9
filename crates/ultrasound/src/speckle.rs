//! Speckle fixed to the tissue: a complex Gaussian field on a lattice in the tissue's
//! material (undeformed) coordinates, interpolated trilinearly, whose magnitude is
//! Rayleigh-distributed (the fully developed speckle of many random scatterers per
//! resolution cell: Burckhardt, "Speckle in ultrasound B-mode scans", IEEE Trans. Sonics
//! Ultrason. 25(1), 1978).
//!
//! The field is a pure function of the material point, so a fixed probe sees the same speckle
//! in every frame, and a deformed tissue carries its speckle with it.

use glam::DVec3;

/// Lattice spacing of the scatterer field, mm (chosen: 0.25 mm, about the axial resolution
/// of a 6–8 MHz pulse of two cycles, Szabo 2014 ch. 7).
pub const SPECKLE_LATTICE_MM: f64 = 0.25;

/// A 64-bit mix of the lattice node (SplitMix64's finaliser over the packed coordinates).
fn hash(ix: i64, iy: i64, iz: i64, seed: u64) -> u64 {
    let mut h = seed
        ^ (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (iz as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^ (h >> 31)
}

/// An approximately standard normal value from four 16-bit uniforms (Irwin–Hall: the sum of
/// four uniforms on [0, 1) has mean 2 and variance 1/3).
fn normal(h: u64) -> f64 {
    let u = |k: u32| ((h >> (16 * k)) & 0xFFFF) as f64 / 65536.0;
    (u(0) + u(1) + u(2) + u(3) - 2.0) * 3f64.sqrt()
}

/// The complex scatterer amplitude of a lattice node: (real, imaginary), each standard normal.
fn node(ix: i64, iy: i64, iz: i64) -> (f64, f64) {
    let h = hash(ix, iy, iz, 0x5EED_0001);
    // A second round of SplitMix64's finaliser gives the imaginary part's 64 bits.
    let mut g = h.wrapping_add(0x9E37_79B9_7F4A_7C15);
    g = (g ^ (g >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    g = (g ^ (g >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (normal(h), normal(g ^ (g >> 31)))
}

/// The speckle amplitude at the material point `p` (mm): Rayleigh-distributed with a mean
/// square of 2 (a mean of √(π/2) ≈ 1.25), smooth between lattice nodes, the same for the same
/// point in every call.
pub fn speckle(p: DVec3) -> f64 {
    let q = p / SPECKLE_LATTICE_MM;
    let f = q.floor();
    let (fx, fy, fz) = (q.x - f.x, q.y - f.y, q.z - f.z);
    let (ix, iy, iz) = (f.x as i64, f.y as i64, f.z as i64);
    let (mut re, mut im, mut norm) = (0.0, 0.0, 0.0);
    for c in 0..8 {
        let (dx, dy, dz) = (c & 1, (c >> 1) & 1, (c >> 2) & 1);
        let w = (if dx == 1 { fx } else { 1.0 - fx })
            * (if dy == 1 { fy } else { 1.0 - fy })
            * (if dz == 1 { fz } else { 1.0 - fz });
        let (a, b) = node(ix + dx, iy + dy, iz + dz);
        re += w * a;
        im += w * b;
        norm += w * w;
    }
    // A weighted sum of independent normals has variance Σw²: dividing by its root keeps the
    // field's variance the same between nodes as at them (so the magnitude stays Rayleigh).
    (re * re + im * im).sqrt() / norm.sqrt().max(1e-12)
}

/// Lattice of the fat's connective-tissue septa, mm (chosen: subcutaneous fat lobules are a
/// few millimetres across).
pub const SEPTA_LATTICE_MM: f64 = 4.0;

/// The septa of subcutaneous fat at the material point `p`: 1 on a thin sheet (a level set
/// of a smooth random field, so the sheets are curved and connected, as the echogenic
/// fibrous septa between fat lobules look on ultrasound), falling to 0 within a fraction of a
/// millimetre.
pub fn septa(p: DVec3) -> f64 {
    let q = p / SEPTA_LATTICE_MM;
    let f = q.floor();
    // Smoothstep weights: the field and its level set are smooth across cells.
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (fx, fy, fz) = (s(q.x - f.x), s(q.y - f.y), s(q.z - f.z));
    let (ix, iy, iz) = (f.x as i64, f.y as i64, f.z as i64);
    let mut v = 0.0;
    for c in 0..8 {
        let (dx, dy, dz) = (c & 1, (c >> 1) & 1, (c >> 2) & 1);
        let w = (if dx == 1 { fx } else { 1.0 - fx })
            * (if dy == 1 { fy } else { 1.0 - fy })
            * (if dz == 1 { fz } else { 1.0 - fz });
        v += w * normal(hash(ix + dx, iy + dy, iz + dz, 0x5EED_0003));
    }
    (-(v / 0.06).powi(2)).exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn magnitude_is_rayleigh() {
        // Samples at random-ish points: mean √(π/2), mean square 2, and the Rayleigh
        // ratio of the standard deviation to the mean, √(4/π − 1) ≈ 0.523 (Burckhardt 1978).
        let n = 20_000;
        let mut sum = 0.0;
        let mut sum2 = 0.0;
        for k in 0..n {
            let t = k as f64;
            let p = DVec3::new(t * 0.731, (t * 0.377).sin() * 40.0, t * 0.113 % 17.0);
            let a = speckle(p);
            sum += a;
            sum2 += a * a;
        }
        let mean = sum / n as f64;
        let var = sum2 / n as f64 - mean * mean;
        assert!(
            (mean - (std::f64::consts::PI / 2.0).sqrt()).abs() < 0.05,
            "{mean}"
        );
        assert!((sum2 / n as f64 - 2.0).abs() < 0.1);
        let snr = var.sqrt() / mean;
        assert!((snr - 0.523).abs() < 0.04, "{snr}");
    }

    #[test]
    fn fixed_and_smooth() {
        let p = DVec3::new(-60.2, 12.7, -30.1);
        assert_eq!(speckle(p), speckle(p));
        // Continuous: a hundredth of the lattice away changes it by little.
        let d = speckle(p + DVec3::X * 0.0025) - speckle(p);
        assert!(d.abs() < 0.1, "{d}");
    }
}
