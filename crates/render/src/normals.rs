//! Vertex normals for a changed sub-range of a mesh, for [`crate::Renderer::update_vertices`].

use clem_geom::TriMesh;
use glam::DVec3;
use std::ops::Range;
use std::sync::Arc;

/// Vertex-to-triangle incidence of one mesh, to recompute area-weighted normals (the same as
/// [`TriMesh::vertex_normals`]) for only the vertices a deformation touched.
///
/// When positions in a range `changed` move, the normals of those vertices and of their
/// one-ring neighbours change: [`VertexNormals::affected_range`] widens the range to cover
/// them, [`VertexNormals::normals_in_range`] computes them from the current positions.
#[derive(Debug, Clone)]
pub struct VertexNormals {
    /// The mesh's own triangles, shared.
    triangles: Arc<[[u32; 3]]>,
    offsets: Vec<usize>,
    incident: Vec<u32>,
}

impl VertexNormals {
    /// Builds the incidence of `mesh`.
    pub fn new(mesh: &TriMesh) -> Self {
        let n = mesh.vertex_count();
        let triangles = Arc::clone(mesh.shared_triangles());
        let mut offsets = vec![0usize; n + 1];
        for t in triangles.iter() {
            for &v in t {
                offsets[v as usize + 1] += 1;
            }
        }
        for v in 0..n {
            offsets[v + 1] += offsets[v];
        }
        let mut fill = offsets.clone();
        let mut incident = vec![0u32; offsets[n]];
        for (i, t) in triangles.iter().enumerate() {
            for &v in t {
                incident[fill[v as usize]] = i as u32;
                fill[v as usize] += 1;
            }
        }
        Self {
            triangles,
            offsets,
            incident,
        }
    }

    /// Number of vertices covered.
    pub fn vertex_count(&self) -> usize {
        self.offsets.len() - 1
    }

    /// The smallest contiguous vertex range holding `changed` and every vertex that shares a
    /// triangle with one of them (clamped to the mesh).
    pub fn affected_range(&self, changed: Range<usize>) -> Range<usize> {
        let n = self.vertex_count();
        let changed = changed.start.min(n)..changed.end.min(n);
        if changed.is_empty() {
            return changed;
        }
        let (mut lo, mut hi) = (changed.start, changed.end);
        for v in changed {
            for &t in &self.incident[self.offsets[v]..self.offsets[v + 1]] {
                for &w in &self.triangles[t as usize] {
                    lo = lo.min(w as usize);
                    hi = hi.max(w as usize + 1);
                }
            }
        }
        lo..hi
    }

    /// Area-weighted unit normals of the vertices in `range` (clamped to the mesh), from the
    /// full position array `positions` (all vertices), written to `out` (cleared first).
    pub fn normals_in_range(&self, positions: &[DVec3], range: Range<usize>, out: &mut Vec<DVec3>) {
        out.clear();
        let n = self.vertex_count().min(positions.len());
        for v in range.start.min(n)..range.end.min(n) {
            let mut sum = DVec3::ZERO;
            for &t in &self.incident[self.offsets[v]..self.offsets[v + 1]] {
                let [a, b, c] = self.triangles[t as usize].map(|i| positions[i as usize]);
                sum += (b - a).cross(c - a);
            }
            out.push(sum.normalize_or_zero());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn range_normals_match_the_whole_mesh_normals() {
        let mesh = TriMesh::planar_grid(6, 5, 1.0).unwrap();
        let mut p = mesh.positions().to_vec();
        p[14].z = 0.7;
        let moved = mesh.with_positions(p.clone()).unwrap();
        let vn = VertexNormals::new(&mesh);
        let r = vn.affected_range(14..15);
        assert!(r.start <= 14 - 6 && r.end >= 14 + 6);
        let mut out = Vec::new();
        vn.normals_in_range(&p, r.clone(), &mut out);
        let all = moved.vertex_normals();
        for (k, v) in r.enumerate() {
            assert!((out[k] - all[v]).length() < 1e-12);
        }
        assert!(vn.affected_range(40..50).is_empty());
    }
}
