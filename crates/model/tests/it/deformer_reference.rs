//! The indexed Deformer against a brute-force pass of eq. 17 over every vertex, on the real
//! Torso skin mesh and on a large generated mesh, through sequences of moving contacts.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clem_testdata::shared;

use clem_geom::{DVec3, TriMesh};
use clem_model::clem_exponent;
use clem_model::{
    AnyProfile, ClemProfile, Contact, ContinuumProfile, Deformer, Profile, deform_brute_force,
};

/// Runs a sequence of contacts through the deformer, checking after every step that it equals
/// brute force, that every vertex that moved was reported, and at the end that a release puts
/// everything back at rest.
fn check_sequence<P: Profile + Copy>(rest: &[DVec3], profile: P, steps: &[Vec<Contact>]) -> usize {
    let mut d = Deformer::new(rest, profile).unwrap();
    let mut previous = rest.to_vec();
    let mut moved_total = 0;
    for contacts in steps {
        let changed: std::collections::HashSet<u32> =
            d.apply_many(contacts).iter().copied().collect();
        let want = deform_brute_force(rest, &profile, contacts);
        for (v, (got, want)) in d.positions().iter().zip(&want).enumerate() {
            assert!(
                got == want,
                "vertex {v}: deformer {got} vs brute force {want}"
            );
        }
        for (v, (p, q)) in previous.iter().zip(&want).enumerate() {
            if p != q {
                assert!(
                    changed.contains(&(v as u32)),
                    "vertex {v} moved but was not reported"
                );
            }
        }
        moved_total += changed.len();
        previous = want;
    }
    d.release();
    assert!(
        d.positions() == rest,
        "vertices left displaced after release"
    );
    moved_total
}

#[test]
fn torso_skin_sequence() {
    let Some(path) = shared("meshes/Torso.obj") else {
        return;
    };
    let mesh = clem_io::read_mesh(&path).unwrap();
    let rest = mesh.positions();
    let normals = mesh.vertex_normals();
    let clem: AnyProfile = ClemProfile::new(0.0008, 0.25, 0.0, 15.0).unwrap().into();
    let continuum: AnyProfile = ContinuumProfile::new(4.0, 0.5, 20.0).unwrap().into();
    // A stroke across the chest: every 97th vertex pressed 4 mm along its inward normal, then
    // a needle and a finger together.
    let mut steps: Vec<Vec<Contact>> = (0..60)
        .map(|k| {
            let v = (k * 97 + 1000) % rest.len();
            vec![Contact {
                rest_point_mm: rest[v],
                tool_tip_mm: rest[v] - 4.0 * normals[v],
            }]
        })
        .collect();
    steps.push(vec![
        Contact {
            rest_point_mm: rest[5000],
            tool_tip_mm: rest[5000] - 3.0 * normals[5000],
        },
        Contact {
            rest_point_mm: rest[5001],
            tool_tip_mm: rest[5001] - 1.0 * normals[5001] + DVec3::X,
        },
    ]);
    steps.push(vec![]);
    for profile in [clem, continuum] {
        let moved = check_sequence(rest, profile, &steps);
        assert!(
            moved > 1000,
            "the stroke should move many vertices, moved {moved}"
        );
    }
}

#[test]
fn large_generated_mesh_sequence() {
    // 1000 × 1000 vertices at 0.5 mm: a 0.5 m patch, a million vertices.
    let mesh = TriMesh::planar_grid(1000, 1000, 0.5).unwrap();
    let rest = mesh.positions();
    let profile = ClemProfile::new(0.0008, 0.25, 0.0, 15.0).unwrap();
    // Sweeps that overlap the previous contact, jump far away, and come back.
    let steps: Vec<Vec<Contact>> = (0..25)
        .map(|k| {
            let x0 = if k % 8 == 7 {
                DVec3::new(450.0, 30.0, 0.0)
            } else {
                DVec3::new(100.0 + 3.7 * k as f64, 200.0 + 1.3 * k as f64, 0.0)
            };
            vec![Contact {
                rest_point_mm: x0,
                tool_tip_mm: x0 + DVec3::new(0.5, -0.25, -5.0),
            }]
        })
        .collect();
    check_sequence(rest, profile, &steps);
}

/// The deformed shape against eq. 17 written out independently, with the platform's `exp`.
#[test]
fn equals_eq17_with_libm_exp() {
    let mesh = TriMesh::planar_grid(120, 120, 0.5).unwrap();
    let rest = mesh.positions();
    let (alpha, c1, c2) = (0.0008, 0.25, 0.0);
    let profile = ClemProfile::new(alpha, c1, c2, 15.0).unwrap();
    let mut d = Deformer::new(rest, profile).unwrap();
    let x0 = DVec3::new(30.0, 29.0, 0.0);
    let tool = x0 + DVec3::new(1.0, 0.5, -6.0);
    d.apply(x0, tool);
    let mut worst = 0.0f64;
    for (x, got) in rest.iter().zip(d.positions()) {
        let r = x.distance(x0);
        let want = if r <= 15.0 {
            *x + clem_exponent(alpha, c1, c2, r).exp() * (tool - x0)
        } else {
            *x
        };
        worst = worst.max(got.distance(want));
    }
    assert!(worst < 1e-12, "deviation from eq. 17 {worst:e} mm");
}
