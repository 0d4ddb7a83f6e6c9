//! Profiles measured from scan pairs against the weight that made them: a curved synthetic
//! patch and the real Torso skin, each pressed by eq. 17 (the project's Deformer) with a known
//! C-LEM profile, the pressed scan sampled differently from the rest scan and noisy; then the
//! refusals.
//!
//! Tolerances are in units of the indentation U = 5 mm. The pressed scans are piecewise linear
//! (or point samples) of a dent whose C-LEM profile has a cone point at the contact
//! (`w'(0) = C1 = 0.25/mm`, a slope of 1.25 at U = 5 mm), so at 0.2 mm spacing the pressed scan
//! itself lies about 2 % of U short of the true contact displacement: that error is the
//! largest of the absolute ones and, through the normalisation by d(0), is carried into every
//! normalised value.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clem_testdata::shared;

use clem_geom::{DVec3, SpatialGrid, TriMesh};
use clem_model::fit::{FitModel, fit, normalise};
use clem_model::scan::{DropReason, MeasureAlong, Sampling, ScanRole};
use clem_model::scan::{ScanError, ScanOptions, ScanProfile, ScanSurface, profile_from_scans};
use clem_model::{AnyProfile, ClemProfile, ContinuumProfile, Deformer, Profile};
use std::collections::HashMap;

const CYLINDER_MM: f64 = 80.0;
const DEPTH_MM: f64 = 5.0;
const NOISE_MM: f64 = 0.02;

fn truth() -> ClemProfile {
    ClemProfile::new(0.0008, 0.25, 0.0, 15.0).unwrap()
}

/// A point of the cylinder of radius 80 mm around the line y = 0, z = −80 (axis along x, like
/// a chest curved from side to side): `x` along the axis, `s` the arc length from the top
/// line; (0, 0) is the origin, where the normal is +z.
fn cylinder(x: f64, s: f64) -> DVec3 {
    let phi = s / CYLINDER_MM;
    DVec3::new(x, CYLINDER_MM * phi.sin(), CYLINDER_MM * (phi.cos() - 1.0))
}

/// A grid of the cylinder over the square of half-side `half_mm` in (x, s), spacing
/// `spacing_mm`, the grid turned by `turn_deg` and shifted by `shift` in (x, s).
fn cylinder_mesh(half_mm: f64, spacing_mm: f64, turn_deg: f64, shift: (f64, f64)) -> TriMesh {
    let n = (2.0 * half_mm / spacing_mm).round() as usize + 1;
    let flat = TriMesh::planar_grid(n, n, spacing_mm).unwrap();
    let (sin, cos) = turn_deg.to_radians().sin_cos();
    let positions = flat
        .positions()
        .iter()
        .map(|p| {
            let (a, b) = (p.x - half_mm, p.y - half_mm);
            cylinder(cos * a - sin * b + shift.0, sin * a + cos * b + shift.1)
        })
        .collect();
    flat.with_positions(positions).unwrap()
}

/// Deterministic normal deviates (Box–Muller on a 64-bit LCG).
struct Noise(u64);

impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    fn gaussian(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }

    fn jitter(&mut self, sigma_mm: f64) -> DVec3 {
        sigma_mm * DVec3::new(self.gaussian(), self.gaussian(), self.gaussian())
    }
}

/// The mesh pressed by eq. 17 at `contact` by U along `-normal`, plus gaussian noise.
fn press(mesh: &TriMesh, contact: DVec3, normal: DVec3) -> TriMesh {
    press_with(mesh, contact, normal, truth())
}

/// [`press`] with another profile.
fn press_with<P: Profile>(mesh: &TriMesh, contact: DVec3, normal: DVec3, profile: P) -> TriMesh {
    let mut d = Deformer::new(mesh.positions(), profile).unwrap();
    d.apply(contact, contact - DEPTH_MM * normal);
    let mut noise = Noise(0x5eed);
    let positions = d
        .positions()
        .iter()
        .map(|&p| p + noise.jitter(NOISE_MM))
        .collect();
    mesh.with_positions(positions).unwrap()
}

/// The rest patch (0.5 mm grid) and the pressed one (0.2 mm grid turned by 30° and shifted,
/// pressed at the origin, noisy).
fn cylinder_pair() -> (ScanSurface, TriMesh) {
    let rest = cylinder_mesh(25.0, 0.5, 0.0, (0.0, 0.0));
    let pressed = press(
        &cylinder_mesh(25.0, 0.2, 30.0, (0.11, 0.07)),
        DVec3::ZERO,
        DVec3::Z,
    );
    (ScanSurface::Mesh(rest), pressed)
}

/// Errors of a measured profile in units of U: the largest and RMS of `d(r)/(−U) − w(r)`
/// (absolute), and the largest of `d(r)/d(r_min) − w(r)/w(r_min)` (normalised, as the fitter
/// will see it).
#[derive(Debug)]
struct Errors {
    absolute_max: f64,
    absolute_rms: f64,
    normalised_max: f64,
}

fn errors(profile: &ScanProfile, reference: impl Fn(f64) -> f64) -> Errors {
    let s0 = profile.samples[0];
    let (mut absolute_max, mut sum2, mut normalised_max) = (0.0f64, 0.0, 0.0f64);
    for s in &profile.samples {
        let e = (s.displacement_mm / -DEPTH_MM - reference(s.r_mm)).abs();
        absolute_max = absolute_max.max(e);
        sum2 += e * e;
        let n = s.displacement_mm / s0.displacement_mm - reference(s.r_mm) / reference(s0.r_mm);
        normalised_max = normalised_max.max(n.abs());
    }
    Errors {
        absolute_max,
        absolute_rms: (sum2 / profile.samples.len() as f64).sqrt(),
        normalised_max,
    }
}

fn options(sampling: Sampling, measure_along: MeasureAlong) -> ScanOptions {
    ScanOptions {
        sampling,
        measure_along,
        ..ScanOptions::default()
    }
}

/// Checks the errors against the weight, printing them.
fn assert_matches(
    label: &str,
    profile: &ScanProfile,
    reference: impl Fn(f64) -> f64,
    tol: (f64, f64, f64),
) {
    let e = errors(profile, reference);
    println!("{label}: {e:?}; {}", profile.summary());
    assert!(
        e.absolute_max < tol.0 && e.absolute_rms < tol.1 && e.normalised_max < tol.2,
        "{label}: {e:?} over {tol:?}"
    );
}

/// The tolerances for a measurement of the weight itself: the largest absolute error 3 % of U
/// (the pressed scan's own error at the cone point), RMS 0.8 %, normalised 4 %.
const WEIGHT_TOL: (f64, f64, f64) = (0.03, 0.008, 0.04);

/// The same for a pressed point cloud: a local quadratic fit of radius ρ rounds the cone point
/// off by about 0.2 × slope × ρ (ρ ≈ 3.1 × the spacing, 0.62 mm at 0.2 mm: 3.1 % of U).
const CLOUD_TOL: (f64, f64, f64) = (0.035, 0.008, 0.04);

#[test]
fn line_profiles_on_a_curved_patch_match_the_weight() {
    let (rest, pressed) = cylinder_pair();
    let pressed = ScanSurface::Mesh(pressed);
    let w = |r: f64| truth().weight(r);
    // Along the cylinder's axis the normals do not turn: both measuring directions agree.
    for along in [MeasureAlong::SampleNormal, MeasureAlong::ContactNormal] {
        let line = Sampling::Line {
            direction: DVec3::new(1.0, 0.0, 0.3),
        };
        let p = profile_from_scans(&rest, &pressed, DVec3::ZERO, &options(line, along)).unwrap();
        assert_eq!((p.samples.len(), p.used, p.dropped_total()), (61, 61, 0));
        assert!(p.samples.iter().all(|s| s.count == 1));
        assert!((p.normal - DVec3::Z).length() < 1e-9, "{}", p.normal);
        assert!(p.contact_on_surface_mm.length() < 1e-12);
        // Both sides of the line: two samples at each r but the contact.
        assert!((p.samples[1].r_mm - 0.5).abs() < 1e-9 && (p.samples[2].r_mm - 0.5).abs() < 1e-9);
        assert_matches(
            &format!("line along the axis, {along:?}"),
            &p,
            w,
            WEIGHT_TOL,
        );
    }
    // Across it, along the contact normal: the weight again.
    let across = Sampling::Line {
        direction: DVec3::Y,
    };
    let p = profile_from_scans(
        &rest,
        &pressed,
        DVec3::ZERO,
        &options(across, MeasureAlong::ContactNormal),
    )
    .unwrap();
    assert_eq!(p.used, 61);
    // r is the chord, not the arc: the last sample at 15 mm along the tangent plane lies
    // 15 mm · (1 + (15/80)²/8) farther.
    let r_last = p.samples.last().unwrap().r_mm;
    assert!(
        (r_last - 15.0 * (1.0 + (15.0f64 / 80.0).powi(2) / 8.0)).abs() < 2e-3,
        "{r_last}"
    );
    assert_matches("line across the axis, contact normal", &p, w, WEIGHT_TOL);
}

/// The displacement measured along the rest normal at the cylinder point at chord distance
/// `r_mm` from the contact across the axis: where the line from there along the normal meets
/// the exact pressed surface of eq. 17 (Newton's method on the arc position and t).
fn sample_normal_reference(r_mm: f64) -> f64 {
    let phi = 2.0 * (r_mm / (2.0 * CYLINDER_MM)).asin();
    let s = CYLINDER_MM * phi;
    let (x0, n) = (cylinder(0.0, s), DVec3::new(0.0, phi.sin(), phi.cos()));
    let pressed = |s: f64| {
        let p = cylinder(0.0, s);
        p - DEPTH_MM * truth().weight(p.length()) * DVec3::Z
    };
    // Unknowns (σ, t): pressed(σ) − (x0 + t n) = 0 in y and z.
    let (mut sigma, mut t) = (s, -DEPTH_MM * truth().weight(r_mm));
    for _ in 0..50 {
        let f = pressed(sigma) - x0 - t * n;
        let h = 1e-6;
        let dp = (pressed(sigma + h) - pressed(sigma - h)) / (2.0 * h);
        // Jacobian columns: ∂/∂σ = dp, ∂/∂t = −n (y and z rows).
        let det = dp.y * -n.z - (-n.y) * dp.z;
        let d_sigma = (f.y * -n.z - (-n.y) * f.z) / det;
        let d_t = (dp.y * f.z - dp.z * f.y) / det;
        sigma -= d_sigma;
        t -= d_t;
        if d_sigma.abs() + d_t.abs() < 1e-13 {
            break;
        }
    }
    t
}

#[test]
fn sample_normal_line_measures_along_the_turning_normal() {
    let (rest, pressed) = cylinder_pair();
    let pressed = ScanSurface::Mesh(pressed);
    let across = Sampling::Line {
        direction: DVec3::Y,
    };
    let p = profile_from_scans(
        &rest,
        &pressed,
        DVec3::ZERO,
        &options(across, MeasureAlong::SampleNormal),
    )
    .unwrap();
    // Against the exact intersection along each sample's own normal: as close as the weight
    // is measured along the contact normal.
    assert_matches(
        "line across the axis, sample normals, vs exact",
        &p,
        |r| sample_normal_reference(r) / -DEPTH_MM,
        WEIGHT_TOL,
    );
    // And that definition differs from the weight where the dent is steep: by w w' U θ,
    // about 5 % of U at r ≈ 3 mm on this 80 mm radius.
    let bias = (0..=60)
        .map(|k| k as f64 * 0.25)
        .map(|r| (sample_normal_reference(r) / -DEPTH_MM - truth().weight(r)).abs())
        .fold(0.0, f64::max);
    println!("sample-normal bias on the 80 mm cylinder: {bias:.4} U");
    assert!((0.03..0.08).contains(&bias), "{bias}");
}

#[test]
fn radial_profiles_on_a_curved_patch_match_the_weight() {
    let (rest, pressed) = cylinder_pair();
    let pressed = ScanSurface::Mesh(pressed);
    let w = |r: f64| truth().weight(r);
    let p = profile_from_scans(
        &rest,
        &pressed,
        DVec3::ZERO,
        &options(Sampling::Radial, MeasureAlong::ContactNormal),
    )
    .unwrap();
    // 31 bins 0, 0.5, ... 15 mm; the contact alone, 8 on the first ring, then ~2πk per ring.
    assert_eq!(p.samples.len(), 31);
    assert_eq!((p.samples[0].count, p.samples[1].count), (1, 8));
    assert_eq!(p.samples[10].count, 63);
    assert_eq!(p.dropped_total(), 0);
    assert_eq!(p.used, p.samples.iter().map(|s| s.count).sum::<usize>());
    for (k, s) in p.samples.iter().enumerate() {
        // The rings lie in the tangent plane: projected onto the cylinder they reach a
        // little farther (at most 15.07 mm for the last).
        assert!(
            (s.r_mm - 0.5 * k as f64).abs() < 0.05,
            "bin {k} at {}",
            s.r_mm
        );
    }
    // Around each ring the measurements agree to about the noise.
    assert!(
        p.samples.iter().all(|s| s.spread_mm < 0.06),
        "{:?}",
        p.samples
    );
    assert_matches("radial, contact normal", &p, w, WEIGHT_TOL);
    // The default (sample normals) averages the turning normals' bias over the ring.
    let p = profile_from_scans(&rest, &pressed, DVec3::ZERO, &ScanOptions::default()).unwrap();
    assert_matches("radial, sample normals", &p, w, (0.035, 0.015, 0.04));
}

#[test]
fn a_pressed_point_cloud_gives_the_same_profile() {
    let (rest, pressed) = cylinder_pair();
    let cloud = ScanSurface::Points(pressed.positions().to_vec());
    let w = |r: f64| truth().weight(r);
    let p = profile_from_scans(
        &rest,
        &cloud,
        DVec3::ZERO,
        &options(Sampling::Radial, MeasureAlong::ContactNormal),
    )
    .unwrap();
    // The typical radius of a ball holding 30 other points: √10 × the 0.2 mm spacing, less a
    // little for the noise.
    let fit = p.pressed_fit_radius_mm.unwrap();
    assert!((0.55..0.65).contains(&fit), "{fit}");
    assert_eq!(p.rest_fit_radius_mm, None);
    assert_eq!(p.dropped_total(), 0);
    assert_matches("cloud, radial, contact normal", &p, w, CLOUD_TOL);
    let line = Sampling::Line {
        direction: DVec3::new(1.0, 1.0, 0.0),
    };
    let p = profile_from_scans(
        &rest,
        &cloud,
        DVec3::ZERO,
        &options(line, MeasureAlong::ContactNormal),
    )
    .unwrap();
    assert_eq!(p.used, 61);
    assert_matches("cloud, diagonal line, contact normal", &p, w, CLOUD_TOL);
    // Both scans as clouds, the contact given 0.3 mm off the rest surface.
    let rest_cloud = match &rest {
        ScanSurface::Mesh(m) => ScanSurface::Points(m.positions().to_vec()),
        ScanSurface::Points(_) => unreachable!(),
    };
    let p = profile_from_scans(
        &rest_cloud,
        &cloud,
        DVec3::new(0.0, 0.0, 0.3),
        &options(Sampling::Radial, MeasureAlong::ContactNormal),
    )
    .unwrap();
    assert!(
        (p.contact_offset_mm - 0.3).abs() < 1e-6,
        "{}",
        p.contact_offset_mm
    );
    assert!(p.contact_on_surface_mm.length() < 1e-6);
    assert!((p.normal - DVec3::Z).length() < 1e-6, "{}", p.normal);
    assert_matches("both clouds, radial, contact normal", &p, w, CLOUD_TOL);
}

#[test]
fn spikes_on_the_pressed_scan_are_dropped() {
    let (rest, pressed) = cylinder_pair();
    let (mut positions, triangles) = pressed.into_parts();
    // A pressed vertex moved under the line sample at x = 4 mm and raised 3 mm; another
    // under x = −6 mm raised 19 mm (over 3 × the contact's 5.5 mm reference).
    for (x, rise) in [(4.0, 3.0), (-6.0, 19.0)] {
        let beside = |p: &DVec3| (p.x - x).powi(2) + p.y * p.y;
        let v = (0..positions.len())
            .min_by(|&a, &b| beside(&positions[a]).total_cmp(&beside(&positions[b])))
            .unwrap();
        positions[v] = DVec3::new(x, 0.0, positions[v].z + rise);
    }
    let pressed = ScanSurface::Mesh(TriMesh::new(positions, triangles).unwrap());
    let line = Sampling::Line {
        direction: DVec3::X,
    };
    let p = profile_from_scans(
        &rest,
        &pressed,
        DVec3::ZERO,
        &options(line, MeasureAlong::ContactNormal),
    )
    .unwrap();
    assert_eq!(
        p.dropped,
        vec![(DropReason::TooLarge, 1), (DropReason::Outlier, 1)]
    );
    assert_eq!(p.used, 59);
    assert_eq!(
        p.summary(),
        "59 samples used, 2 dropped (1 larger than 3x the contact displacement, 1 outlier)"
    );
    assert_matches("line with spikes", &p, |r| truth().weight(r), WEIGHT_TOL);
}

/// The shared data folder, or `None` (after saying why) when it is absent.
/// The part of `mesh` within `radius_mm` of `centre`, its triangles split `levels` times into
/// four at their edge midpoints (shared between neighbours, so without cracks); after each
/// split only the triangles that may reach within `radius_mm` are kept.
fn refined_patch(mesh: &TriMesh, centre: DVec3, radius_mm: f64, levels: usize) -> TriMesh {
    let mut positions = mesh.positions().to_vec();
    let mut triangles = mesh.triangles().to_vec();
    let keep_near = |positions: &[DVec3], triangles: &mut Vec<[u32; 3]>| {
        let corner = |t: &[u32; 3], k: usize| positions[t[k] as usize];
        let longest = triangles
            .iter()
            .flat_map(|t| (0..3).map(move |k| (t, k)))
            .map(|(t, k)| corner(t, k).distance(corner(t, (k + 1) % 3)))
            .fold(0.0, f64::max);
        triangles.retain(|t| (0..3).any(|k| corner(t, k).distance(centre) <= radius_mm + longest));
    };
    keep_near(&positions, &mut triangles);
    for _ in 0..levels {
        let mut midpoints: HashMap<(u32, u32), u32> = HashMap::new();
        let mut mid = |a: u32, b: u32, positions: &mut Vec<DVec3>| {
            *midpoints.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let m = 0.5 * (positions[a as usize] + positions[b as usize]);
                positions.push(m);
                positions.len() as u32 - 1
            })
        };
        triangles = triangles
            .iter()
            .flat_map(|&[a, b, c]| {
                let (ab, bc, ca) = (
                    mid(a, b, &mut positions),
                    mid(b, c, &mut positions),
                    mid(c, a, &mut positions),
                );
                [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]
            })
            .collect();
        keep_near(&positions, &mut triangles);
    }
    // Only the vertices the kept triangles use, renumbered.
    let mut index = vec![u32::MAX; positions.len()];
    let mut used = Vec::new();
    for t in &mut triangles {
        for v in t.iter_mut() {
            if index[*v as usize] == u32::MAX {
                index[*v as usize] = used.len() as u32;
                used.push(positions[*v as usize]);
            }
            *v = index[*v as usize];
        }
    }
    TriMesh::new(used, triangles).unwrap()
}

/// A contact on the upper chest of the Torso mesh, below the clavicle, with its normal: inside
/// a triangle, not at a vertex.
fn torso_contact(torso: &TriMesh) -> (DVec3, DVec3) {
    let (p, normals) = (torso.positions(), torso.vertex_normals());
    // A vertex of the upper chest below the clavicle (the face looks along −y, z is up): in
    // that box, the one whose surroundings within 20 mm turn least.
    let grid = SpatialGrid::new(p, 5.0).unwrap();
    let mut near = Vec::new();
    let vertex = (0..p.len())
        .filter(|&i| {
            let (x, n) = (p[i], normals[i]);
            (-240.0..-190.0).contains(&x.z) && (30.0..90.0).contains(&x.x.abs()) && n.y < -0.8
        })
        .max_by(|&a, &b| {
            let mut flatness = |i: usize| {
                near.clear();
                grid.within(p[i], 20.0, &mut near);
                near.iter()
                    .map(|&j| normals[j as usize].dot(normals[i]))
                    .fold(1.0, f64::min)
            };
            flatness(a).total_cmp(&flatness(b))
        })
        .unwrap();
    // The contact: inside a (15 mm) triangle at that vertex, at barycentric (0.5, 0.3, 0.2),
    // so that neither scan has a vertex there; its normal the blended vertex normals (what
    // the rest mesh says there).
    let t = *torso
        .triangles()
        .iter()
        .find(|t| t.contains(&(vertex as u32)))
        .unwrap();
    let b = [0.5, 0.3, 0.2];
    let contact: DVec3 = (0..3).map(|k| b[k] * p[t[k] as usize]).sum();
    let normal = (0..3)
        .map(|k| b[k] * normals[t[k] as usize])
        .sum::<DVec3>()
        .normalize();
    (contact, normal)
}

#[test]
fn torso_chest_profile_matches_the_weight() {
    let Some(path) = shared("meshes/Torso.obj") else {
        return;
    };
    let torso = clem_io::read_mesh(&path).unwrap();
    let (contact, normal) = torso_contact(&torso);
    println!("torso contact: {contact}, normal {normal}");
    // The pressed scan: the torso within 18 mm of the contact split 7 times (edges of
    // 0.03–0.14 mm), pressed there by eq. 17 along the inward normal, noisy.
    let pressed = press(&refined_patch(&torso, contact, 18.0, 7), contact, normal);
    println!("pressed patch: {} vertices", pressed.vertex_count());
    let rest = ScanSurface::Mesh(torso);
    let w = |r: f64| truth().weight(r);
    let radial = options(Sampling::Radial, MeasureAlong::ContactNormal);
    let pressed_mesh = ScanSurface::Mesh(pressed.clone());
    let got = profile_from_scans(&rest, &pressed_mesh, contact, &radial).unwrap();
    // Pressed along −normal: the contact displacement is negative along it as given.
    assert!((got.normal - normal).length() < 1e-9, "{}", got.normal);
    assert!(got.contact_offset_mm < 1e-9 && got.contact_on_surface_mm.distance(contact) < 1e-9);
    assert_eq!(got.dropped_total(), 0);
    assert_matches("torso, pressed mesh, radial", &got, w, WEIGHT_TOL);
    // The pressed scan as a point cloud of every other vertex.
    let cloud = ScanSurface::Points(pressed.positions().iter().step_by(2).copied().collect());
    let got = profile_from_scans(&rest, &cloud, contact, &radial).unwrap();
    assert_matches("torso, pressed cloud, radial", &got, w, CLOUD_TOL);
    let line = options(
        Sampling::Line {
            direction: DVec3::X,
        },
        MeasureAlong::ContactNormal,
    );
    let got = profile_from_scans(&rest, &cloud, contact, &line).unwrap();
    assert_matches("torso, pressed cloud, line", &got, w, CLOUD_TOL);
    // The default, along the blended normals of the coarse rest mesh (which turn slowly across
    // its large triangles here).
    let got = profile_from_scans(&rest, &pressed_mesh, contact, &ScanOptions::default()).unwrap();
    assert_matches(
        "torso, pressed mesh, radial, sample normals",
        &got,
        w,
        WEIGHT_TOL,
    );
}

#[test]
fn refusals_say_what_is_wrong() {
    let (rest, pressed) = cylinder_pair();
    let far = ScanSurface::Mesh(
        pressed
            .with_positions(
                pressed
                    .positions()
                    .iter()
                    .map(|&p| p + DVec3::new(1000.0, 0.0, 0.0))
                    .collect(),
            )
            .unwrap(),
    );
    let far_cloud = match &far {
        ScanSurface::Mesh(m) => ScanSurface::Points(m.positions().to_vec()),
        ScanSurface::Points(_) => unreachable!(),
    };
    let pressed = ScanSurface::Mesh(pressed);
    let o = ScanOptions::default();
    let mut messages = Vec::new();
    let mut check = |e: ScanError| {
        let m = e.to_string();
        assert!(!m.contains('\n'), "{m}");
        messages.push(m);
        e
    };
    // The pressed scan a metre away, as a mesh and as a cloud.
    for p in [&far, &far_cloud] {
        let e = check(profile_from_scans(&rest, p, DVec3::ZERO, &o).unwrap_err());
        assert!(
            matches!(e, ScanError::NoOverlap { samples: 2938, max_mm } if max_mm == 20.0),
            "{e}"
        );
    }
    // A contact 5 mm above the skin, and one beside the patch.
    let e = check(profile_from_scans(&rest, &pressed, DVec3::new(0.0, 0.0, 5.0), &o).unwrap_err());
    match e {
        ScanError::ContactOffSurface {
            distance_mm,
            limit_mm,
        } => {
            assert!((distance_mm - 5.0).abs() < 1e-9 && limit_mm == 2.0);
        }
        other => panic!("{other}"),
    }
    let e = check(profile_from_scans(&far_cloud, &pressed, DVec3::ZERO, &o).unwrap_err());
    assert!(
        matches!(e, ScanError::ContactOffSurface { distance_mm, .. } if distance_mm > 900.0),
        "{e}"
    );
    // The same scan twice, as meshes and as clouds.
    let e = check(profile_from_scans(&rest, &rest, DVec3::ZERO, &o).unwrap_err());
    assert!(
        matches!(e, ScanError::NoDisplacement { contact_mm, largest_mm, .. } if contact_mm < 1e-9 && largest_mm < 1e-9),
        "{e}"
    );
    assert!(e.to_string().starts_with("all-zero displacement"));
    let rest_cloud = match &rest {
        ScanSurface::Mesh(m) => ScanSurface::Points(m.positions().to_vec()),
        ScanSurface::Points(_) => unreachable!(),
    };
    let e = check(profile_from_scans(&rest_cloud, &rest_cloud, DVec3::ZERO, &o).unwrap_err());
    assert!(matches!(e, ScanError::NoDisplacement { .. }), "{e}");
    // Empty and tiny clouds, on either side.
    let empty = ScanSurface::Points(Vec::new());
    let e = check(profile_from_scans(&rest, &empty, DVec3::ZERO, &o).unwrap_err());
    assert_eq!(
        e,
        ScanError::EmptyScan {
            scan: ScanRole::Pressed
        }
    );
    let e = check(profile_from_scans(&empty, &pressed, DVec3::ZERO, &o).unwrap_err());
    assert_eq!(
        e,
        ScanError::EmptyScan {
            scan: ScanRole::Rest
        }
    );
    let tiny = ScanSurface::Points(vec![DVec3::ZERO, DVec3::X, DVec3::Y]);
    let e = check(profile_from_scans(&rest, &tiny, DVec3::ZERO, &o).unwrap_err());
    assert!(
        matches!(e, ScanError::TooFewPoints { points: 3, .. }),
        "{e}"
    );
    // A cloud with a non-finite point, and a rest cloud that is a line: no surface to fit.
    let mut broken: Vec<DVec3> = (0..50).map(|k| DVec3::new(k as f64, 0.0, 0.0)).collect();
    let line_cloud = ScanSurface::Points(broken.clone());
    broken[7].y = f64::NAN;
    let e = check(
        profile_from_scans(&rest, &ScanSurface::Points(broken), DVec3::ZERO, &o).unwrap_err(),
    );
    assert!(
        matches!(
            e,
            ScanError::InvalidScan {
                scan: ScanRole::Pressed,
                ..
            }
        ),
        "{e}"
    );
    let e = check(profile_from_scans(&line_cloud, &pressed, DVec3::ZERO, &o).unwrap_err());
    assert_eq!(
        e,
        ScanError::ContactNotFitted {
            reason: DropReason::IllConditioned
        }
    );
    // Bad options and a line along the normal.
    let bad = ScanOptions { step_mm: 0.0, ..o };
    let e = check(profile_from_scans(&rest, &pressed, DVec3::ZERO, &bad).unwrap_err());
    assert!(
        matches!(e, ScanError::BadOption { name: "step", .. }),
        "{e}"
    );
    let bad = ScanOptions {
        radius_mm: f64::NAN,
        ..o
    };
    let e = check(profile_from_scans(&rest, &pressed, DVec3::ZERO, &bad).unwrap_err());
    assert!(
        matches!(e, ScanError::BadOption { name: "radius", .. }),
        "{e}"
    );
    let along_normal = options(
        Sampling::Line {
            direction: DVec3::new(0.0, 0.0, -2.0),
        },
        MeasureAlong::SampleNormal,
    );
    let e = check(profile_from_scans(&rest, &pressed, DVec3::ZERO, &along_normal).unwrap_err());
    assert!(matches!(e, ScanError::BadDirection { .. }), "{e}");
    for m in messages {
        println!("{m}");
    }
}

/// Parameter names with their true values.
type Truth = Vec<(&'static str, f64)>;

/// The C-LEM and continuum truths of the recovery tests: profiles whose every parameter
/// shapes the dent enough to be measured (α = 0.004 changes w by 15 % at 6 mm).
fn recovery_truths() -> [(FitModel, AnyProfile, Truth); 2] {
    [
        (
            FitModel::Clem,
            ClemProfile::new(0.004, 0.1, 0.0, 15.0).unwrap().into(),
            vec![("alpha", 0.004), ("c1", 0.1), ("c2", 0.0)],
        ),
        (
            FitModel::Continuum,
            ContinuumProfile::new(4.0, 1.5, 15.0).unwrap().into(),
            vec![("lambda_mm", 4.0), ("contact_radius_mm", 1.5)],
        ),
    ]
}

/// Measures the profile of a scan pair (radial bins) and fits `model`; every parameter must
/// come back within `tolerance` relative (c2, whose truth is 0, within `tolerance` absolute:
/// that share of the amplitude e^{c2}).
fn assert_recovers(
    tolerance: f64,
    label: &str,
    rest: &ScanSurface,
    pressed: &ScanSurface,
    contact: DVec3,
    model: FitModel,
    want: &[(&str, f64)],
) {
    let radial = options(Sampling::Radial, MeasureAlong::ContactNormal);
    let measured = profile_from_scans(rest, pressed, contact, &radial).unwrap();
    let raw: Vec<(f64, f64)> = measured
        .samples
        .iter()
        .map(|s| (s.r_mm, s.displacement_mm))
        .collect();
    let fitted = fit(&normalise(&raw).unwrap(), model, 15.0).unwrap();
    for &(name, truth) in want {
        let got = fitted.value(name).unwrap();
        let ok = if truth == 0.0 {
            got.abs() <= tolerance
        } else {
            (got - truth).abs() <= tolerance * truth.abs()
        };
        println!(
            "{label}: {name} = {got:.6} (truth {truth}), rmse {:.4}",
            fitted.rmse
        );
        assert!(ok, "{label}: {name} = {got} vs truth {truth}");
    }
}

/// Pressed meshes give the parameters back within 5 %. Pressed point clouds within 12 %: the
/// local surface fits round off the dent's cone point at the contact over about one fit
/// radius (0.6 mm), which the fit reads as a smaller C1 and α.
#[test]
fn a_curved_scan_pair_gives_back_its_parameters() {
    for (model, truth, want) in recovery_truths() {
        let rest = ScanSurface::Mesh(cylinder_mesh(25.0, 0.5, 0.0, (0.0, 0.0)));
        let pressed = press_with(
            &cylinder_mesh(25.0, 0.2, 30.0, (0.11, 0.07)),
            DVec3::ZERO,
            DVec3::Z,
            truth,
        );
        let label = format!("cylinder, {}", model.name());
        let mesh = ScanSurface::Mesh(pressed.clone());
        assert_recovers(0.05, &label, &rest, &mesh, DVec3::ZERO, model, &want);
        let cloud = ScanSurface::Points(pressed.positions().iter().step_by(3).copied().collect());
        let label = format!("{label}, cloud");
        assert_recovers(0.12, &label, &rest, &cloud, DVec3::ZERO, model, &want);
    }
}

/// On the real skin mesh every parameter comes back within 2 % but C-LEM's α, within 7 %
/// (measured 6.2 %): α only shapes the tail, 6–12 mm out, where the dent is under 0.2 mm
/// deep and the 0.02 mm scan noise and the coarse (15 mm) rest triangles weigh most.
#[test]
fn the_torso_pressed_by_the_deformer_gives_back_its_parameters() {
    let Some(path) = shared("meshes/Torso.obj") else {
        return;
    };
    let torso = clem_io::read_mesh(&path).unwrap();
    let (contact, normal) = torso_contact(&torso);
    let rest = ScanSurface::Mesh(torso.clone());
    for (model, truth, want) in recovery_truths() {
        // Resampled (the patch near the contact split 7 times), pressed, noisy.
        let pressed = press_with(
            &refined_patch(&torso, contact, 18.0, 6),
            contact,
            normal,
            truth,
        );
        let label = format!("torso, {}", model.name());
        let mesh = ScanSurface::Mesh(pressed.clone());
        assert_recovers(0.07, &label, &rest, &mesh, contact, model, &want);
        let cloud = ScanSurface::Points(pressed.positions().iter().step_by(2).copied().collect());
        let label = format!("{label}, cloud");
        assert_recovers(0.12, &label, &rest, &cloud, contact, model, &want);
    }
}
