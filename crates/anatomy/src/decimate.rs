//! Decimation to a target size with meshoptimizer's quadric-error simplifier (the `meshopt`
//! crate), keeping open borders (where a scan cuts the body) in place.

use crate::AnatomyError;
use clem_geom::{DVec3, TriMesh};

/// The largest error meshoptimizer may introduce, relative to the mesh's extent (0.2 %: about
/// 0.5 mm on a 25 cm chest), so a target below what that allows stops early rather than
/// destroying the shape.
pub const DECIMATE_MAX_RELATIVE_ERROR: f32 = 0.002;

/// Reduces `mesh` to at most about `target_triangles` triangles (fewer vertices too; unused
/// vertices are dropped, the others keep their relative order). Meshes already at or below
/// the target are returned unchanged. Open borders are locked.
pub fn decimate(mesh: &TriMesh, target_triangles: usize) -> Result<TriMesh, AnatomyError> {
    decimate_within(mesh, target_triangles, DECIMATE_MAX_RELATIVE_ERROR)
}

/// [`decimate`] allowing a shape error of up to `max_relative_error` of the mesh's extent
/// (a display mesh may lose more than a mesh that physics uses).
pub fn decimate_within(
    mesh: &TriMesh,
    target_triangles: usize,
    max_relative_error: f32,
) -> Result<TriMesh, AnatomyError> {
    if target_triangles < 4 {
        return Err(AnatomyError::BadOption(format!(
            "decimation target must be at least 4 triangles, got {target_triangles}"
        )));
    }
    if mesh.triangle_count() <= target_triangles {
        return Ok(mesh.clone());
    }
    // meshoptimizer works in f32; positions relative to the first vertex keep precision.
    let base = mesh.positions().first().copied().unwrap_or(DVec3::ZERO);
    let positions: Vec<[f32; 3]> = mesh
        .positions()
        .iter()
        .map(|p| (*p - base).as_vec3().to_array())
        .collect();
    let indices: Vec<u32> = mesh.triangles().iter().flatten().copied().collect();
    let simplified = meshopt::simplify_decoder(
        &indices,
        &positions,
        target_triangles * 3,
        max_relative_error,
        meshopt::SimplifyOptions::LockBorder,
        None,
    );
    compact(mesh.positions(), &simplified)
}

/// The mesh of `indices` (a flat triangle list) with only the vertices it uses, in their
/// original order.
fn compact(positions: &[DVec3], indices: &[u32]) -> Result<TriMesh, AnatomyError> {
    let mut new_index = vec![u32::MAX; positions.len()];
    for &i in indices {
        new_index[i as usize] = 0;
    }
    let mut kept = Vec::new();
    for (old, slot) in new_index.iter_mut().enumerate() {
        if *slot == 0 {
            // Fits: no more vertices than the input's u32 indices reach.
            *slot = kept.len() as u32;
            kept.push(positions[old]);
        }
    }
    let triangles = indices
        .chunks_exact(3)
        .map(|t| [t[0], t[1], t[2]].map(|i| new_index[i as usize]))
        .collect();
    Ok(TriMesh::new(kept, triangles)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimates_a_fine_grid_and_keeps_its_shape() {
        let grid = TriMesh::planar_grid(101, 101, 1.0).unwrap();
        let (n0, n1) = grid.bounds().unwrap();
        let small = decimate(&grid, 2000).unwrap();
        assert!(small.triangle_count() <= 2000, "{}", small.triangle_count());
        assert!(small.vertex_count() < grid.vertex_count());
        let (m0, m1) = small.bounds().unwrap();
        assert!((m0 - n0).abs().max_element() < 1e-9 && (m1 - n1).abs().max_element() < 1e-9);
        assert!((small.area_mm2() - grid.area_mm2()).abs() < 1e-6 * grid.area_mm2());
        assert!(decimate(&grid, 3).is_err());
    }
}
