//! Indexed triangle meshes.

use crate::GeomError;
use glam::DVec3;
use std::sync::Arc;

/// An indexed triangle mesh in millimetres.
///
/// Invariants (checked by [`TriMesh::new`]): every coordinate is finite, every triangle index
/// names an existing vertex, and the vertex count fits in a `u32`. A mesh may have no faces
/// (a point set); callers that need faces check [`TriMesh::require_faces`].
///
/// A mesh never changes once built, and its two arrays are shared: a clone, or a copy of a
/// scene, costs two reference counts, not the mesh. So the trainer holds one skin mesh, read
/// by the scene, the needle's ray casts, the deformer's rest shape
/// ([`TriMesh::shared_positions`]) and the renderer's normals ([`TriMesh::shared_triangles`]),
/// on every thread; [`TriMesh::with_positions`] (a deformed shape) shares the triangles.
#[derive(Debug, Clone, PartialEq)]
pub struct TriMesh {
    positions: Arc<[DVec3]>,
    triangles: Arc<[[u32; 3]]>,
}

/// Vertex-to-vertex adjacency through mesh edges, in compressed rows: the neighbours of
/// vertex `v` are `neighbours[offsets[v]..offsets[v + 1]]`, sorted and without repeats.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Adjacency {
    offsets: Vec<usize>,
    neighbours: Vec<u32>,
}

impl Adjacency {
    /// The neighbours of vertex `v` (sorted ascending).
    pub fn neighbours(&self, v: usize) -> &[u32] {
        &self.neighbours[self.offsets[v]..self.offsets[v + 1]]
    }

    /// Number of vertices this adjacency covers.
    pub fn len(&self) -> usize {
        self.offsets.len() - 1
    }

    /// True when it covers no vertices.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Every undirected edge once, as `(a, b)` with `a < b`, in ascending order.
    pub fn edges(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        (0..self.len()).flat_map(move |a| {
            self.neighbours(a)
                .iter()
                .filter(move |&&b| (b as usize) > a)
                .map(move |&b| (a as u32, b))
        })
    }
}

impl TriMesh {
    /// Builds a mesh, checking that coordinates are finite and indices in range.
    pub fn new(positions: Vec<DVec3>, triangles: Vec<[u32; 3]>) -> Result<Self, GeomError> {
        crate::error::check_points(&positions)?;
        for (triangle, t) in triangles.iter().enumerate() {
            if let Some(&vertex) = t.iter().find(|&&v| v as usize >= positions.len()) {
                return Err(GeomError::IndexOutOfRange {
                    triangle,
                    vertex,
                    vertices: positions.len(),
                });
            }
        }
        Ok(Self {
            positions: positions.into(),
            triangles: triangles.into(),
        })
    }

    /// The closed axis-aligned box `lo`–`hi`, mm: its 8 corners (corner `c` takes `hi` on the
    /// axes whose bit is set in `c`: x bit 0, y bit 1, z bit 2) and 12 triangles wound
    /// outwards.
    ///
    /// # Errors
    /// When a corner is not finite or the box is empty on an axis (`hi` not above `lo`).
    pub fn closed_box(lo: DVec3, hi: DVec3) -> Result<Self, GeomError> {
        let size = hi - lo;
        for (name, value) in [
            ("box size x", size.x),
            ("box size y", size.y),
            ("box size z", size.z),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(GeomError::BadLength { name, value });
            }
        }
        let corners = (0..8)
            .map(|c| {
                DVec3::new(
                    if c & 1 == 0 { lo.x } else { hi.x },
                    if c & 2 == 0 { lo.y } else { hi.y },
                    if c & 4 == 0 { lo.z } else { hi.z },
                )
            })
            .collect();
        let triangles = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        Self::new(corners, triangles)
    }

    /// A flat rectangular patch in the z = 0 plane: `nx × ny` vertices at `spacing_mm`, vertex
    /// `(i, j)` at `(i·h, j·h, 0)` with index `j·nx + i`, two triangles per cell, normals +z.
    pub fn planar_grid(nx: usize, ny: usize, spacing_mm: f64) -> Result<Self, GeomError> {
        if !(spacing_mm.is_finite() && spacing_mm > 0.0) {
            return Err(GeomError::BadLength {
                name: "grid spacing",
                value: spacing_mm,
            });
        }
        let n = nx.saturating_mul(ny);
        if u32::try_from(n).is_err() {
            return Err(GeomError::TooManyVertices(n));
        }
        let mut positions = Vec::with_capacity(n);
        for j in 0..ny {
            for i in 0..nx {
                positions.push(DVec3::new(
                    i as f64 * spacing_mm,
                    j as f64 * spacing_mm,
                    0.0,
                ));
            }
        }
        let mut triangles = Vec::with_capacity(2 * nx.saturating_sub(1) * ny.saturating_sub(1));
        for j in 0..ny.saturating_sub(1) {
            for i in 0..nx.saturating_sub(1) {
                // Fits in u32: n was checked above.
                let v = (j * nx + i) as u32;
                let nxu = nx as u32;
                triangles.push([v, v + 1, v + nxu + 1]);
                triangles.push([v, v + nxu + 1, v + nxu]);
            }
        }
        Self::new(positions, triangles)
    }

    /// Vertex positions, mm.
    pub fn positions(&self) -> &[DVec3] {
        &self.positions
    }

    /// Triangles as vertex index triples, counter-clockwise seen from outside.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The positions themselves, shared: a holder of this clone reads the mesh's own array.
    pub fn shared_positions(&self) -> &Arc<[DVec3]> {
        &self.positions
    }

    /// The triangles themselves, shared (see [`TriMesh::shared_positions`]).
    pub fn shared_triangles(&self) -> &Arc<[[u32; 3]]> {
        &self.triangles
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// The mesh's positions and triangles as arrays of one's own (a copy: the mesh's are
    /// shared).
    pub fn into_parts(self) -> (Vec<DVec3>, Vec<[u32; 3]>) {
        (self.positions.to_vec(), self.triangles.to_vec())
    }

    /// The same faces with new vertex positions (same count), e.g. a deformed shape; the
    /// triangles are shared with this mesh.
    pub fn with_positions(&self, positions: Vec<DVec3>) -> Result<Self, GeomError> {
        if positions.len() != self.positions.len() {
            return Err(GeomError::VertexCountMismatch {
                expected: self.positions.len(),
                got: positions.len(),
            });
        }
        crate::error::check_points(&positions)?;
        Ok(Self {
            positions: positions.into(),
            triangles: Arc::clone(&self.triangles),
        })
    }

    /// Errors with [`GeomError::NoFaces`] when the mesh has no triangles.
    pub fn require_faces(&self) -> Result<(), GeomError> {
        if self.triangles.is_empty() {
            Err(GeomError::NoFaces)
        } else {
            Ok(())
        }
    }

    fn corners(&self, t: &[u32; 3]) -> [DVec3; 3] {
        t.map(|v| self.positions[v as usize])
    }

    /// The unit normal of triangle `t` (right-handed in its corner order: outward for an
    /// outward-oriented closed mesh); zero for a degenerate triangle. `t` must be a triangle
    /// index of this mesh.
    pub fn triangle_normal(&self, t: u32) -> DVec3 {
        self.triangle_cross(&self.triangles[t as usize])
            .normalize_or_zero()
    }

    /// Twice-area normal of each triangle (cross product of two edges), mm².
    fn triangle_cross(&self, t: &[u32; 3]) -> DVec3 {
        let [a, b, c] = self.corners(t);
        (b - a).cross(c - a)
    }

    /// Total surface area, mm².
    pub fn area_mm2(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| 0.5 * self.triangle_cross(t).length())
            .sum()
    }

    /// Area-weighted unit vertex normals (zero for a vertex on no triangle or on degenerate
    /// triangles only). Their side follows the winding: counter-clockwise faces point out.
    pub fn vertex_normals(&self) -> Vec<DVec3> {
        let mut normals = vec![DVec3::ZERO; self.positions.len()];
        for t in self.triangles.iter() {
            let n = self.triangle_cross(t);
            for &v in t {
                normals[v as usize] += n;
            }
        }
        for n in &mut normals {
            *n = n.normalize_or_zero();
        }
        normals
    }

    /// Barycentric vertex areas: one third of the area of every adjacent triangle, mm².
    /// They sum to the mesh area.
    pub fn vertex_areas_mm2(&self) -> Vec<f64> {
        let mut areas = vec![0.0; self.positions.len()];
        for t in self.triangles.iter() {
            let third = self.triangle_cross(t).length() / 6.0;
            for &v in t {
                areas[v as usize] += third;
            }
        }
        areas
    }

    /// Vertex adjacency through triangle edges.
    pub fn adjacency(&self) -> Adjacency {
        let n = self.positions.len();
        let mut pairs: Vec<(u32, u32)> = Vec::with_capacity(self.triangles.len() * 6);
        for t in self.triangles.iter() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if a != b {
                    pairs.push((a, b));
                    pairs.push((b, a));
                }
            }
        }
        pairs.sort_unstable();
        pairs.dedup();
        let mut offsets = vec![0usize; n + 1];
        for &(a, _) in &pairs {
            offsets[a as usize + 1] += 1;
        }
        for v in 0..n {
            offsets[v + 1] += offsets[v];
        }
        Adjacency {
            offsets,
            neighbours: pairs.into_iter().map(|(_, b)| b).collect(),
        }
    }

    /// The number of connected pieces: sets of triangles linked through shared vertices
    /// (vertices used by no triangle are not counted).
    pub fn component_count(&self) -> usize {
        fn root(parent: &mut [u32], mut v: u32) -> u32 {
            while parent[v as usize] != v {
                let up = parent[parent[v as usize] as usize];
                parent[v as usize] = up;
                v = up;
            }
            v
        }
        // Fits: TriMesh indices are u32.
        let mut parent: Vec<u32> = (0..self.positions.len() as u32).collect();
        let mut used = vec![false; self.positions.len()];
        for t in self.triangles.iter() {
            let a = root(&mut parent, t[0]);
            for &v in &t[1..] {
                let b = root(&mut parent, v);
                parent[b as usize] = a;
            }
            for &v in t {
                used[v as usize] = true;
            }
        }
        (0..parent.len() as u32)
            .filter(|&v| used[v as usize] && root(&mut parent, v) == v)
            .count()
    }

    /// Axis-aligned bounding box `(min, max)`, or `None` for a mesh without vertices.
    pub fn bounds(&self) -> Option<(DVec3, DVec3)> {
        let first = *self.positions.first()?;
        Some(
            self.positions
                .iter()
                .fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p))),
        )
    }
}

#[cfg(test)]
mod tests {

    #[test]
    fn counts_connected_pieces() {
        let grid = TriMesh::planar_grid(3, 3, 1.0).unwrap();
        assert_eq!(grid.component_count(), 1);
        let (mut p, mut t) = grid.clone().into_parts();
        let n = p.len() as u32;
        p.extend(grid.positions().iter().map(|q| *q + DVec3::Z * 5.0));
        t.extend(grid.triangles().iter().map(|tri| tri.map(|v| v + n)));
        p.push(DVec3::splat(9.0));
        assert_eq!(TriMesh::new(p, t).unwrap().component_count(), 2);
    }

    use super::*;

    fn tetrahedron() -> TriMesh {
        let p = vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
            DVec3::new(0.0, 0.0, 1.0),
        ];
        // Counter-clockwise seen from outside.
        let t = vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
        TriMesh::new(p, t).unwrap()
    }

    #[test]
    fn refuses_bad_indices_and_non_finite() {
        let p = vec![DVec3::ZERO, DVec3::X, DVec3::Y];
        assert!(matches!(
            TriMesh::new(p.clone(), vec![[0, 1, 3]]),
            Err(GeomError::IndexOutOfRange { vertex: 3, .. })
        ));
        let mut q = p;
        q[1].y = f64::NAN;
        assert!(matches!(
            TriMesh::new(q, vec![[0, 1, 2]]),
            Err(GeomError::NonFinite { vertex: 1, .. })
        ));
    }

    #[test]
    fn tetrahedron_area_normals_and_adjacency() {
        let m = tetrahedron();
        // Three right triangles of area 1/2 and one equilateral of side sqrt(2).
        let expected = 1.5 + 3f64.sqrt() / 2.0;
        assert!((m.area_mm2() - expected).abs() < 1e-14);
        let areas: f64 = m.vertex_areas_mm2().iter().sum();
        assert!((areas - expected).abs() < 1e-14);
        let n = m.vertex_normals();
        // The origin's normal points into the negative octant, away from the solid.
        let o = -DVec3::ONE.normalize();
        assert!((n[0] - o).length() < 1e-14);
        let adj = m.adjacency();
        for v in 0..4 {
            assert_eq!(adj.neighbours(v).len(), 3);
        }
        assert_eq!(adj.edges().count(), 6);
    }

    #[test]
    fn planar_grid_layout() {
        let m = TriMesh::planar_grid(4, 3, 0.5).unwrap();
        assert_eq!(m.vertex_count(), 12);
        assert_eq!(m.triangle_count(), 12);
        assert_eq!(m.positions()[4 + 2], DVec3::new(1.0, 0.5, 0.0));
        assert!((m.area_mm2() - 1.5 * 1.0).abs() < 1e-14);
        assert!(
            m.vertex_normals()
                .iter()
                .all(|n| (*n - DVec3::Z).length() < 1e-14)
        );
        // Interior vertex: 6 neighbours in this triangulation.
        assert_eq!(m.adjacency().neighbours(5).len(), 6);
        assert!(TriMesh::planar_grid(2, 2, f64::NAN).is_err());
    }
}
