//! Taubin λ/μ smoothing: removes the staircase of a marching-cubes surface without shrinking
//! it (Taubin, "A signal processing approach to fair surface design", SIGGRAPH 1995).

use crate::AnatomyError;
use clem_geom::{DVec3, TriMesh};

/// Taubin's default pass band: λ = 0.5 and μ = −0.53 (k_PB = 1/λ + 1/μ ≈ 0.113).
pub const TAUBIN_LAMBDA: f64 = 0.5;
/// See [`TAUBIN_LAMBDA`].
pub const TAUBIN_MU: f64 = -0.53;

/// Smooths `mesh` with `iterations` Taubin steps: each moves every vertex by λ, then by μ,
/// times the umbrella Laplacian (mean of the edge neighbours minus the vertex). Vertex order
/// and triangles are kept; vertices on no edge stay put.
pub fn taubin_smooth(
    mesh: &TriMesh,
    iterations: usize,
    lambda: f64,
    mu: f64,
) -> Result<TriMesh, AnatomyError> {
    if !(lambda > 0.0 && lambda < 1.0 && mu < -lambda && mu > -1.0) {
        return Err(AnatomyError::BadOption(format!(
            "Taubin smoothing needs 0 < λ < 1 and −1 < μ < −λ, got λ = {lambda}, μ = {mu}"
        )));
    }
    let adjacency = mesh.adjacency();
    let mut positions = mesh.positions().to_vec();
    let mut next = positions.clone();
    for _ in 0..iterations {
        for factor in [lambda, mu] {
            for (v, out) in next.iter_mut().enumerate() {
                let nbrs = adjacency.neighbours(v);
                if nbrs.is_empty() {
                    *out = positions[v];
                    continue;
                }
                let mean =
                    nbrs.iter().map(|&n| positions[n as usize]).sum::<DVec3>() / nbrs.len() as f64;
                *out = positions[v] + factor * (mean - positions[v]);
            }
            std::mem::swap(&mut positions, &mut next);
        }
    }
    Ok(mesh.with_positions(positions)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::marching_cubes;
    use clem_geom::Volume;

    /// Signed volume of a closed mesh (divergence theorem), mm³.
    fn volume(mesh: &TriMesh) -> f64 {
        let p = mesh.positions();
        mesh.triangles()
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|v| p[v as usize]);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    /// RMS distance of the vertices from the sphere of radius `r` at `c`, mm.
    fn roughness(mesh: &TriMesh, c: DVec3, r: f64) -> f64 {
        let p = mesh.positions();
        (p.iter().map(|x| (x.distance(c) - r).powi(2)).sum::<f64>() / p.len() as f64).sqrt()
    }

    #[test]
    fn smooths_without_shrinking() {
        // A sphere of radius 20 mm sampled at 1 mm, thresholded (binary): a staircase surface.
        let n = 50;
        let c = DVec3::splat(24.5);
        let data: Vec<f32> = (0..n * n * n)
            .map(|i| {
                let p = DVec3::new((i % n) as f64, ((i / n) % n) as f64, (i / (n * n)) as f64);
                if p.distance(c) <= 20.0 { 1.0 } else { 0.0 }
            })
            .collect();
        let vol = Volume::new([n, n, n], [1.0; 3], DVec3::ZERO, data).unwrap();
        let rough = marching_cubes(&vol, 0.5).unwrap();
        let smooth = taubin_smooth(&rough, 20, TAUBIN_LAMBDA, TAUBIN_MU).unwrap();
        let exact = 4.0 / 3.0 * std::f64::consts::PI * 20f64.powi(3);
        let (v0, v1) = (volume(&rough), volume(&smooth));
        println!(
            "volume {v0:.0} → {v1:.0} mm³ (sphere {exact:.0}); roughness {:.3} → {:.3} mm",
            roughness(&rough, c, 20.0),
            roughness(&smooth, c, 20.0)
        );
        // Taubin keeps the volume (plain Laplacian smoothing would shrink it by several %).
        assert!((v1 - v0).abs() < 0.01 * v0, "volume {v0} → {v1}");
        // The staircase is gone: the vertices lie closer to the true sphere.
        assert!(roughness(&smooth, c, 20.0) < 0.6 * roughness(&rough, c, 20.0));
        assert_eq!(smooth.triangles(), rough.triangles());
        // Plain Laplacian smoothing (μ = λ) for comparison shrinks it.
        let mut shrunk = rough.clone();
        let adjacency = rough.adjacency();
        for _ in 0..40 {
            let p = shrunk.positions().to_vec();
            let moved = (0..p.len())
                .map(|v| {
                    let nb = adjacency.neighbours(v);
                    let mean = nb.iter().map(|&n| p[n as usize]).sum::<DVec3>() / nb.len() as f64;
                    p[v] + 0.5 * (mean - p[v])
                })
                .collect();
            shrunk = shrunk.with_positions(moved).unwrap();
        }
        assert!(volume(&shrunk) < v0 - 3.0 * (v1 - v0).abs());
    }

    #[test]
    fn refuses_unstable_factors() {
        let m = TriMesh::planar_grid(3, 3, 1.0).unwrap();
        assert!(taubin_smooth(&m, 1, 0.5, 0.2).is_err());
        assert!(taubin_smooth(&m, 1, 1.5, -1.6).is_err());
        assert!(taubin_smooth(&m, 1, f64::NAN, -0.53).is_err());
        assert!(taubin_smooth(&m, 0, 0.5, -0.53).is_ok());
    }
}
