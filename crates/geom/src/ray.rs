//! Ray casts and closest-point queries against a triangle mesh, through a bounding-volume
//! hierarchy (parry3d's `TriMesh`).
//!
//! parry3d-f64 0.31 works in glam 0.33's `DVec3`, the same type as [`DVec3`] here, so points
//! cross the boundary unconverted; only its result types are translated into this module's.

use crate::{GeomError, TriMesh};
use glam::DVec3;
use parry3d_f64::query::{PointQueryWithLocation, Ray, RayCast};
use parry3d_f64::shape::TriMesh as ParryMesh;

/// Where a ray (or a line) meets a mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// Signed distance from the origin along the unit direction, mm (negative behind the
    /// origin, for [`RayCaster::cast_line`]).
    pub t_mm: f64,
    /// The hit point, mm.
    pub point: DVec3,
    /// Index of the triangle hit, into [`TriMesh::triangles`].
    pub triangle: u32,
    /// Barycentric coordinates of the hit in that triangle, in the order of its corners (sum 1).
    pub barycentric: [f64; 3],
    /// That triangle's unit normal by its winding (as [`TriMesh::triangle_normal`]; zero for a
    /// degenerate triangle), whichever side the ray came from.
    pub normal: DVec3,
}

/// Crossings closer than this along a ray (mm) are one crossing of a shared edge or vertex.
pub const CROSSING_EPS_MM: f64 = 1e-6;

/// The point of a mesh nearest to a query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfacePoint {
    /// The nearest point on the mesh, mm.
    pub point: DVec3,
    /// Its distance from the query point, mm.
    pub distance_mm: f64,
    /// Index of the triangle it lies on.
    pub triangle: u32,
    /// Barycentric coordinates in that triangle, in the order of its corners (sum 1).
    pub barycentric: [f64; 3],
    /// That triangle's unit normal by its winding (as [`TriMesh::triangle_normal`]; zero for a
    /// degenerate triangle).
    pub normal: DVec3,
}

/// Ray casts and nearest-point queries against one mesh, built once (a BVH over its
/// triangles); each query costs about the logarithm of the triangle count.
///
/// ```
/// use clem_geom::{DVec3, RayCaster, TriMesh};
/// let plane = TriMesh::planar_grid(11, 11, 1.0).unwrap();
/// let caster = RayCaster::new(&plane).unwrap();
/// let hit = caster.cast_line(DVec3::new(3.2, 4.7, -2.0), DVec3::Z, 10.0).unwrap();
/// assert!((hit.t_mm - 2.0).abs() < 1e-12);
/// ```
#[derive(Clone)]
pub struct RayCaster {
    shape: ParryMesh,
}

impl std::fmt::Debug for RayCaster {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RayCaster")
            .field("triangles", &self.shape.indices().len())
            .finish()
    }
}

impl RayCaster {
    /// Indexes the triangles of `mesh` (copied). Refuses a mesh without faces.
    pub fn new(mesh: &TriMesh) -> Result<Self, GeomError> {
        mesh.require_faces()?;
        let shape = ParryMesh::new(mesh.positions().to_vec(), mesh.triangles().to_vec())
            .map_err(|e| GeomError::RayIndex(e.to_string()))?;
        Ok(Self { shape })
    }

    /// The first hit of the ray from `origin` along `dir` (any length; normalised here) within
    /// `max_mm`, on either side of a triangle; `t_mm ≥ 0`. `None` when nothing is hit, or when
    /// `dir` is zero or an input is not finite.
    pub fn cast(&self, origin: DVec3, dir: DVec3, max_mm: f64) -> Option<RayHit> {
        let dir = unit(dir)?;
        if !(origin.is_finite() && max_mm >= 0.0) {
            return None;
        }
        let ray = Ray::new(origin, dir);
        let hit = self
            .shape
            .cast_local_ray_and_get_normal(&ray, max_mm, false)?;
        let t_mm = hit.time_of_impact;
        let point = origin + t_mm * dir;
        let triangle = hit.subshape;
        Some(RayHit {
            t_mm,
            point,
            triangle,
            barycentric: self.barycentric(triangle, point),
            normal: self.normal(triangle),
        })
    }

    /// The hit nearest to `origin` on the whole line through it along `dir`, forwards or
    /// backwards, within `|t| ≤ max_mm`; `t_mm` is signed (negative behind). On a tie the
    /// forward hit wins.
    pub fn cast_line(&self, origin: DVec3, dir: DVec3, max_mm: f64) -> Option<RayHit> {
        let dir = unit(dir)?;
        let ahead = self.cast(origin, dir, max_mm);
        // Behind: no farther than what is already found ahead.
        let reach = ahead.map_or(max_mm, |h| h.t_mm);
        let behind = self
            .cast(origin, -dir, reach)
            .map(|h| RayHit { t_mm: -h.t_mm, ..h });
        match (ahead, behind) {
            (Some(a), Some(b)) if -b.t_mm < a.t_mm => Some(b),
            (Some(a), _) => Some(a),
            (None, b) => b,
        }
    }

    /// Every crossing of the ray from `origin` along `dir` with the mesh within `max_mm`, in
    /// order of distance, written into `out` (cleared first; reuse it to avoid allocating).
    /// Hits closer than [`CROSSING_EPS_MM`] to the previous one (a shared edge or vertex)
    /// count once.
    pub fn crossings(&self, origin: DVec3, dir: DVec3, max_mm: f64, out: &mut Vec<RayHit>) {
        out.clear();
        let Some(dir) = unit(dir) else {
            return;
        };
        let mut start = 0.0;
        while let Some(hit) = self.cast(origin + start * dir, dir, max_mm - start) {
            let t_mm = start + hit.t_mm;
            out.push(RayHit { t_mm, ..hit });
            start = t_mm + CROSSING_EPS_MM;
            if start >= max_mm {
                break;
            }
        }
    }

    /// Whether `p` is inside the (closed) mesh: an odd number of crossings on a ray to
    /// infinity, along a direction unlikely to graze edges of axis-aligned grids.
    pub fn contains(&self, p: DVec3) -> bool {
        let mut hits = Vec::new();
        self.crossings(p, DVec3::new(0.5773, 0.5775, 0.5771), 1e9, &mut hits);
        hits.len() % 2 == 1
    }

    /// The point of the mesh nearest to `p` if it is within `max_mm`.
    pub fn nearest_point(&self, p: DVec3, max_mm: f64) -> Option<SurfacePoint> {
        if !(p.is_finite() && max_mm >= 0.0) {
            return None;
        }
        let (proj, (triangle, _)) = self
            .shape
            .project_local_point_and_get_location_with_max_dist(p, false, max_mm)?;
        let distance_mm = proj.point.distance(p);
        (distance_mm <= max_mm).then(|| SurfacePoint {
            point: proj.point,
            distance_mm,
            triangle,
            barycentric: self.barycentric(triangle, proj.point),
            normal: self.normal(triangle),
        })
    }

    /// The unit normal of triangle `t` by its winding (zero when degenerate).
    fn normal(&self, t: u32) -> DVec3 {
        let [i, j, k] = self.shape.indices()[t as usize];
        let v = self.shape.vertices();
        let (a, b, c) = (v[i as usize], v[j as usize], v[k as usize]);
        (b - a).cross(c - a).normalize_or_zero()
    }

    /// Barycentric coordinates of `p` (a point on or near triangle `t`) with respect to its
    /// corners; for a degenerate triangle, those of its nearest corner.
    fn barycentric(&self, t: u32, p: DVec3) -> [f64; 3] {
        let [i, j, k] = self.shape.indices()[t as usize];
        let v = self.shape.vertices();
        let (a, b, c) = (v[i as usize], v[j as usize], v[k as usize]);
        let (e0, e1, ep) = (b - a, c - a, p - a);
        let (d00, d01, d11) = (e0.dot(e0), e0.dot(e1), e1.dot(e1));
        let (d20, d21) = (ep.dot(e0), ep.dot(e1));
        let det = d00 * d11 - d01 * d01;
        if det > 1e-12 * d00 * d11 && det > 0.0 {
            let l1 = (d11 * d20 - d01 * d21) / det;
            let l2 = (d00 * d21 - d01 * d20) / det;
            [1.0 - l1 - l2, l1, l2]
        } else {
            let d = [a, b, c].map(|q| q.distance_squared(p));
            let nearest = (0..3).fold(0, |m, q| if d[q] < d[m] { q } else { m });
            let mut out = [0.0; 3];
            out[nearest] = 1.0;
            out
        }
    }
}

fn unit(dir: DVec3) -> Option<DVec3> {
    let n = dir.try_normalize()?;
    n.is_finite().then_some(n)
}

#[cfg(test)]
mod tests {

    #[test]
    fn hits_and_nearest_points_carry_the_outward_normal() {
        let mesh = cube();
        let c = RayCaster::new(&mesh).unwrap();
        // Into the x = 10 face from outside, and out of it from inside: the same outward +x.
        for (origin, dir) in [
            (DVec3::new(20.0, 4.0, 6.0), DVec3::NEG_X),
            (DVec3::new(5.0, 4.0, 6.0), DVec3::X),
        ] {
            let hit = c.cast(origin, dir, 100.0).unwrap();
            assert!((hit.normal - DVec3::X).length() < 1e-12, "{hit:?}");
            assert_eq!(hit.normal, mesh.triangle_normal(hit.triangle));
        }
        let near = c.nearest_point(DVec3::new(3.0, -2.0, 7.0), 10.0).unwrap();
        assert!((near.normal - DVec3::NEG_Y).length() < 1e-12, "{near:?}");
    }

    /// A closed axis-aligned box [0, 10]³ with outward triangles.
    fn cube() -> TriMesh {
        TriMesh::closed_box(DVec3::ZERO, DVec3::splat(10.0)).unwrap()
    }

    #[test]
    fn crossings_and_containment_of_a_closed_box() {
        let caster = RayCaster::new(&cube()).unwrap();
        let mut hits = Vec::new();
        caster.crossings(DVec3::new(-5.0, 3.3, 4.1), DVec3::X, 100.0, &mut hits);
        let t: Vec<f64> = hits.iter().map(|h| h.t_mm).collect();
        assert_eq!(t.len(), 2, "{t:?}");
        assert!(
            (t[0] - 5.0).abs() < 1e-9 && (t[1] - 15.0).abs() < 1e-9,
            "{t:?}"
        );
        // Through a diagonal edge shared by two triangles: still one crossing per face.
        caster.crossings(DVec3::new(-5.0, 5.0, 5.0), DVec3::X, 100.0, &mut hits);
        assert_eq!(hits.len(), 2);
        caster.crossings(DVec3::new(-5.0, 3.3, 4.1), DVec3::X, 9.0, &mut hits);
        assert_eq!(hits.len(), 1);
        assert!(caster.contains(DVec3::new(2.0, 7.0, 9.0)));
        assert!(!caster.contains(DVec3::new(12.0, 7.0, 9.0)));
        assert!(!caster.contains(DVec3::new(-0.1, 5.0, 5.0)));
    }

    use super::*;

    fn tetrahedron() -> TriMesh {
        let p = vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z];
        TriMesh::new(p, vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]).unwrap()
    }

    #[test]
    fn planar_grid_hits_are_analytic() {
        // 41 × 41 vertices at 0.5 mm: the plane z = 0 over [0, 20]².
        let mesh = TriMesh::planar_grid(41, 41, 0.5).unwrap();
        let caster = RayCaster::new(&mesh).unwrap();
        for (x, y) in [(0.3, 0.7), (10.0, 10.0), (19.9, 0.01), (7.25, 13.125)] {
            let down = caster
                .cast(DVec3::new(x, y, 3.0), DVec3::new(0.0, 0.0, -2.0), 10.0)
                .unwrap();
            assert!((down.t_mm - 3.0).abs() < 1e-12);
            assert!((down.point - DVec3::new(x, y, 0.0)).length() < 1e-12);
            // The barycentric coordinates rebuild the point.
            let t = mesh.triangles()[down.triangle as usize];
            let p: DVec3 = (0..3)
                .map(|k| down.barycentric[k] * mesh.positions()[t[k] as usize])
                .sum();
            assert!((p - down.point).length() < 1e-12);
            assert!(down.barycentric.iter().all(|&b| b > -1e-12));
            // A slanted ray: from (x, y, 3) along (1, 0, -1)/√2 reaches z = 0 at (x + 3, y).
            if x + 3.0 < 20.0 {
                let s = caster
                    .cast(DVec3::new(x, y, 3.0), DVec3::new(1.0, 0.0, -1.0), 10.0)
                    .unwrap();
                assert!((s.t_mm - 3.0 * 2f64.sqrt()).abs() < 1e-12);
                assert!((s.point - DVec3::new(x + 3.0, y, 0.0)).length() < 1e-12);
            }
            // Pointing away: no forward hit, but the line finds it behind.
            assert!(caster.cast(DVec3::new(x, y, 3.0), DVec3::Z, 10.0).is_none());
            let line = caster
                .cast_line(DVec3::new(x, y, 3.0), DVec3::Z, 10.0)
                .unwrap();
            assert!((line.t_mm + 3.0).abs() < 1e-12);
        }
        // Too short, off the patch, bad directions.
        let o = DVec3::new(5.0, 5.0, 3.0);
        assert!(caster.cast(o, -DVec3::Z, 2.9).is_none());
        assert!(caster.cast_line(o, DVec3::Z, 2.9).is_none());
        assert!(
            caster
                .cast(DVec3::new(25.0, 5.0, 3.0), -DVec3::Z, 10.0)
                .is_none()
        );
        assert!(caster.cast(o, DVec3::ZERO, 10.0).is_none());
        assert!(caster.cast(o, DVec3::splat(f64::NAN), 10.0).is_none());
        assert!(
            caster
                .cast(DVec3::splat(f64::NAN), DVec3::Z, 10.0)
                .is_none()
        );
    }

    #[test]
    fn tetrahedron_hits_and_nearest_points() {
        let caster = RayCaster::new(&tetrahedron()).unwrap();
        // From an inside point along +x: the slanted face x + y + z = 1 (triangle 3).
        let o = DVec3::new(0.1, 0.2, 0.3);
        let hit = caster.cast(o, DVec3::X, 5.0).unwrap();
        assert!((hit.t_mm - 0.4).abs() < 1e-12);
        assert_eq!(hit.triangle, 3);
        assert!((hit.point - DVec3::new(0.5, 0.2, 0.3)).length() < 1e-12);
        // Its corners are (1,0,0), (0,1,0), (0,0,1): barycentric = the coordinates.
        let b = hit.barycentric;
        assert!((b[0] - 0.5).abs() < 1e-12 && (b[1] - 0.2).abs() < 1e-12);
        assert!((b[2] - 0.3).abs() < 1e-12);
        // Along the line both ways: x = 0 is 0.1 behind, nearer than the slanted face.
        let line = caster.cast_line(o, DVec3::X, 5.0).unwrap();
        assert!((line.t_mm + 0.1).abs() < 1e-12);
        assert_eq!(line.triangle, 2);
        // Along (1,1,1): the slanted face at t = (1 - 0.6)/√3.
        let d = caster.cast(o, DVec3::ONE, 5.0).unwrap();
        assert!((d.t_mm - 0.4 / 3f64.sqrt()).abs() < 1e-12);
        // Nearest points: outside the slanted face, and beyond a corner.
        let q = DVec3::new(0.5, 0.5, 0.5);
        let near = caster.nearest_point(q, 1.0).unwrap();
        let foot = DVec3::splat(1.0 / 3.0);
        assert!((near.point - foot).length() < 1e-12);
        assert!((near.distance_mm - (q - foot).length()).abs() < 1e-12);
        assert_eq!(near.triangle, 3);
        let corner = caster
            .nearest_point(DVec3::new(2.0, -1.0, -1.0), 5.0)
            .unwrap();
        assert!((corner.point - DVec3::X).length() < 1e-12);
        assert!((corner.distance_mm - 3f64.sqrt()).abs() < 1e-12);
        assert!(
            caster
                .nearest_point(DVec3::new(2.0, -1.0, -1.0), 1.0)
                .is_none()
        );
    }

    #[test]
    fn refuses_a_mesh_without_faces() {
        let points = TriMesh::new(vec![DVec3::ZERO, DVec3::X], vec![]).unwrap();
        assert_eq!(RayCaster::new(&points).unwrap_err(), GeomError::NoFaces);
    }
}
