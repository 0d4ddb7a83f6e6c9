//! Marching cubes against analytic surfaces: closedness, topology (Euler characteristic), area,
//! enclosed volume, orientation, and world placement through spacing, origin and direction.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clem_anatomy::{AnatomyError, marching_cubes};
use clem_geom::{DMat3, DVec3, TriMesh, Volume};
use std::collections::HashMap;
use std::f64::consts::PI;

/// A volume whose sample at world point p is `field(p)`.
fn sampled(
    dims: [usize; 3],
    spacing: [f64; 3],
    origin: DVec3,
    direction: DMat3,
    field: impl Fn(DVec3) -> f64,
) -> Volume<f32> {
    let empty = Volume::with_direction(
        dims,
        spacing,
        origin,
        direction,
        vec![0f32; dims.iter().product()],
    )
    .unwrap();
    let mut data = Vec::with_capacity(empty.len());
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                data.push(field(empty.index_to_world(i as f64, j as f64, k as f64)) as f32);
            }
        }
    }
    Volume::with_direction(dims, spacing, origin, direction, data).unwrap()
}

/// Number of triangles on each undirected edge, and whether every directed edge is matched
/// by exactly one reverse.
fn edge_use(mesh: &TriMesh) -> (HashMap<(u32, u32), usize>, bool) {
    let mut undirected = HashMap::new();
    let mut directed: HashMap<(u32, u32), i64> = HashMap::new();
    for t in mesh.triangles() {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            *undirected.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            *directed.entry((a.min(b), a.max(b))).or_insert(0) += if a < b { 1 } else { -1 };
        }
    }
    let balanced = directed.values().all(|&d| d == 0);
    (undirected, balanced)
}

fn signed_volume(mesh: &TriMesh) -> f64 {
    let p = mesh.positions();
    mesh.triangles()
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| p[v as usize]);
            a.dot(b.cross(c)) / 6.0
        })
        .sum()
}

/// Asserts a closed, consistently oriented 2-manifold (every edge on exactly two triangles,
/// traversed once in each direction) and returns its Euler characteristic.
fn closed_euler(mesh: &TriMesh) -> i64 {
    let (edges, balanced) = edge_use(mesh);
    let bad = edges.values().filter(|&&n| n != 2).count();
    assert_eq!(bad, 0, "{bad} edges not shared by exactly two triangles");
    assert!(balanced, "inconsistent orientation");
    let used: std::collections::HashSet<u32> = mesh.triangles().iter().flatten().copied().collect();
    assert_eq!(used.len(), mesh.vertex_count(), "unused vertices");
    mesh.vertex_count() as i64 - edges.len() as i64 + mesh.triangle_count() as i64
}

#[test]
fn sphere_is_closed_with_the_right_area_volume_and_orientation() {
    let r = 20.0;
    let c = DVec3::new(31.7, 32.3, 31.1);
    let vol = sampled([64, 64, 64], [1.0; 3], DVec3::ZERO, DMat3::IDENTITY, |p| {
        r - (p - c).length()
    });
    let mesh = marching_cubes(&vol, 0.0).unwrap();
    assert_eq!(closed_euler(&mesh), 2);
    let area = mesh.area_mm2();
    let exact_area = 4.0 * PI * r * r;
    assert!(
        (area / exact_area - 1.0).abs() < 0.01,
        "area {area} vs {exact_area}"
    );
    let v = signed_volume(&mesh);
    let exact_v = 4.0 / 3.0 * PI * r.powi(3);
    assert!((v / exact_v - 1.0).abs() < 0.015, "volume {v} vs {exact_v}");
    // Normals point outwards: away from the centre.
    let normals = mesh.vertex_normals();
    for (p, n) in mesh.positions().iter().zip(&normals) {
        assert!(n.dot(*p - c) > 0.0);
        assert!(
            ((*p - c).length() - r).abs() < 0.05,
            "vertex off the sphere"
        );
    }
}

#[test]
fn inverted_field_gives_inward_normals() {
    // Inside = above the level: with the field negated, the inside is the outer region and the
    // surface around the hollow faces the centre (negative signed volume).
    let c = DVec3::splat(15.5);
    let vol = sampled([32, 32, 32], [1.0; 3], DVec3::ZERO, DMat3::IDENTITY, |p| {
        (p - c).length() - 10.0
    });
    let mesh = marching_cubes(&vol, 0.0).unwrap();
    assert_eq!(closed_euler(&mesh), 2);
    assert!(signed_volume(&mesh) < 0.0);
}

#[test]
fn torus_has_euler_characteristic_zero() {
    let (big, small) = (18.0, 6.0);
    let c = DVec3::new(30.2, 29.6, 15.3);
    let vol = sampled([61, 61, 31], [1.0; 3], DVec3::ZERO, DMat3::IDENTITY, |p| {
        let q = p - c;
        let ring = (q.x * q.x + q.y * q.y).sqrt() - big;
        small - (ring * ring + q.z * q.z).sqrt()
    });
    let mesh = marching_cubes(&vol, 0.0).unwrap();
    assert_eq!(closed_euler(&mesh), 0);
    let exact_area = 4.0 * PI * PI * big * small;
    assert!((mesh.area_mm2() / exact_area - 1.0).abs() < 0.01);
    let exact_v = 2.0 * PI * PI * big * small * small;
    assert!((signed_volume(&mesh) / exact_v - 1.0).abs() < 0.015);
}

#[test]
fn two_spheres_give_two_components() {
    let (c1, c2) = (DVec3::new(10.3, 12.1, 11.7), DVec3::new(28.6, 20.4, 19.9));
    let vol = sampled([40, 34, 32], [1.0; 3], DVec3::ZERO, DMat3::IDENTITY, |p| {
        (7.0 - (p - c1).length()).max(6.0 - (p - c2).length())
    });
    let mesh = marching_cubes(&vol, 0.0).unwrap();
    assert_eq!(closed_euler(&mesh), 4);
}

#[test]
fn anisotropic_rotated_and_mirrored_grids_place_the_surface_in_world_coordinates() {
    let r = 15.0;
    let c = DVec3::new(-40.0, 25.0, 110.0);
    let rotation = DMat3::from_axis_angle(DVec3::new(1.0, 2.0, 0.5).normalize(), 0.7);
    let mirror = DMat3::from_diagonal(DVec3::new(-1.0, -1.0, 1.0)) * rotation;
    for direction in [rotation, mirror] {
        let spacing = [0.8, 1.1, 1.7];
        // Put the sphere centre at grid point (20.3, 15.2, 10.4).
        let local = DVec3::new(20.3 * spacing[0], 15.2 * spacing[1], 10.4 * spacing[2]);
        let origin = c - direction * local;
        let vol = sampled([41, 31, 22], spacing, origin, direction, |p| {
            r - (p - c).length()
        });
        let mesh = marching_cubes(&vol, 0.0).unwrap();
        assert_eq!(closed_euler(&mesh), 2);
        for p in mesh.positions() {
            let err = ((*p - c).length() - r).abs();
            assert!(err < 0.1, "vertex {p} is {err} mm off the sphere");
        }
        let exact_v = 4.0 / 3.0 * PI * r.powi(3);
        let v = signed_volume(&mesh);
        assert!((v / exact_v - 1.0).abs() < 0.02, "volume {v} vs {exact_v}");
        let exact_area = 4.0 * PI * r * r;
        assert!((mesh.area_mm2() / exact_area - 1.0).abs() < 0.01);
    }
}

#[test]
fn samples_exactly_at_the_level_leave_no_degenerate_triangles_and_no_holes() {
    // Integer data with an integer level, like HU: many samples equal the level.
    let c = DVec3::new(12.0, 12.0, 12.0);
    let vol = sampled([25, 25, 25], [1.0; 3], DVec3::ZERO, DMat3::IDENTITY, |p| {
        (3.0 * (9.0 - (p - c).length())).round()
    });
    assert!(vol.data().iter().filter(|&&v| v == 0.0).count() > 100);
    let mesh = marching_cubes(&vol, 0.0).unwrap();
    let p = mesh.positions();
    for t in mesh.triangles() {
        let [a, b, c] = t.map(|v| p[v as usize]);
        assert!(a != b && b != c && c != a, "degenerate triangle {t:?}");
    }
    let (_, balanced) = edge_use(&mesh);
    assert!(balanced, "holes or flipped triangles");
    assert!(signed_volume(&mesh) > 0.0);
}

#[test]
fn integer_sample_types_work() {
    let vol = Volume::new(
        [4, 4, 4],
        [1.0; 3],
        DVec3::ZERO,
        (0..64)
            .map(|n| if n == 21 { 100i16 } else { -100 })
            .collect(),
    )
    .unwrap();
    let mesh = marching_cubes(&vol, 0.0).unwrap();
    // One inside sample: an octahedron around voxel (1, 1, 1).
    assert_eq!(mesh.vertex_count(), 6);
    assert_eq!(mesh.triangle_count(), 8);
    assert_eq!(closed_euler(&mesh), 2);
    assert!(signed_volume(&mesh) > 0.0);
}

#[test]
fn bad_input_is_refused() {
    let flat = Volume::new([1, 4, 4], [1.0; 3], DVec3::ZERO, vec![0f32; 16]).unwrap();
    assert_eq!(
        marching_cubes(&flat, 0.0),
        Err(AnatomyError::TooSmall([1, 4, 4]))
    );
    let vol = Volume::new(
        [2, 2, 2],
        [1.0; 3],
        DVec3::ZERO,
        (0..8).map(|v| v as f32).collect(),
    )
    .unwrap();
    assert!(matches!(
        marching_cubes(&vol, f64::NAN),
        Err(AnatomyError::BadLevel(_))
    ));
    assert_eq!(
        marching_cubes(&vol, 9.0),
        Err(AnatomyError::LevelOutsideData {
            level: 9.0,
            min: 0.0,
            max: 7.0
        })
    );
    let nan = Volume::new([2, 2, 2], [1.0; 3], DVec3::ZERO, vec![f32::NAN; 8]).unwrap();
    assert_eq!(marching_cubes(&nan, 0.0), Err(AnatomyError::AllNaN));
    // The maximum is in range but nothing lies above it: an empty mesh.
    let mesh = marching_cubes(&vol, 7.0).unwrap();
    assert_eq!(mesh.triangle_count(), 0);
}

#[test]
fn noise_with_many_ambiguous_faces_still_gives_a_closed_oriented_surface() {
    // Random samples (a fixed LCG) inside an outside border: every kind of ambiguous face and
    // cell occurs, and the surface must still be closed and consistently oriented.
    let n = 24;
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut data = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                state = state
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1_442_695_040_888_963_407);
                let u = (state >> 11) as f64 / (1u64 << 53) as f64;
                let border = [i, j, k].iter().any(|&x| x == 0 || x == n - 1);
                data.push(if border { -1.0 } else { (u - 0.5) as f32 });
            }
        }
    }
    let vol = Volume::new([n, n, n], [1.0, 1.5, 2.0], DVec3::ZERO, data).unwrap();
    let mesh = marching_cubes(&vol, 0.0).unwrap();
    assert!(mesh.triangle_count() > 10_000);
    closed_euler(&mesh);
    assert!(signed_volume(&mesh) > 0.0);
}
