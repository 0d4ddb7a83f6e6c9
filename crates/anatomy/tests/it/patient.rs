//! The patient generator over many seeds: every landmark placed, the measured anatomy
//! distributed as published (Roger et al. 2017), BMI deepening the vein, a palpable sternal
//! notch, a curved chest wall, the overshoot past the vein reaching the lung, and the textbook
//! line within the score's angle rules.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clem_anatomy::patient::{Patient, PatientOptions, Side, generate_patient};
use clem_anatomy::phantom::{LABEL_AIR, LABEL_ARTERY, LABEL_LUNG, LABEL_SKIN, LABEL_VEIN};
use clem_geom::DVec3;
use clem_scene::landmark;
use rayon::prelude::*;
use std::sync::OnceLock;

fn patients() -> &'static Vec<Patient> {
    static P: OnceLock<Vec<Patient>> = OnceLock::new();
    P.get_or_init(|| {
        (1..=200u64)
            .into_par_iter()
            .map(|seed| {
                let side = if seed % 2 == 0 {
                    Side::Left
                } else {
                    Side::Right
                };
                generate_patient(&PatientOptions {
                    seed,
                    bmi: None,
                    side,
                })
                .unwrap_or_else(|e| panic!("seed {seed}: {e}"))
            })
            .collect()
    })
}

fn mean_sd(v: &[f64]) -> (f64, f64) {
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64;
    (mean, var.sqrt())
}

/// The skin's y at (x, z): the first non-air point on a line from the front, 0.05 mm steps.
fn skin_y(p: &Patient, x: f64, z: f64) -> f64 {
    (0..4000)
        .map(|n| DVec3::new(x, -45.0 + 0.05 * f64::from(n), z))
        .find(|q| p.label_at(*q) != LABEL_AIR)
        .unwrap()
        .y
}

#[test]
fn every_seed_places_every_landmark_where_its_name_says() {
    for p in patients() {
        let seed = p.options.seed;
        let at = |n: &str| {
            p.landmark(n)
                .unwrap_or_else(|| panic!("seed {seed}: no {n}"))
        };
        for name in landmark::ALL {
            at(name);
        }
        for name in [
            landmark::INSERTION_SITE,
            landmark::STERNAL_NOTCH,
            landmark::CLAVICLE_POINT,
        ] {
            let d = p.depth_mm(at(name));
            assert!(d.abs() < 0.3, "seed {seed}: {name} is {d} mm from the skin");
        }
        assert_eq!(
            p.label_at(at(landmark::VEIN_TARGET)),
            LABEL_VEIN,
            "seed {seed}"
        );
        assert_eq!(
            p.label_at(at(landmark::ARTERY_TARGET)),
            LABEL_ARTERY,
            "seed {seed}"
        );
        // The pleura target lies just before the lung on the line from the insertion site.
        let ins = at(landmark::INSERTION_SITE);
        let pl = at(landmark::PLEURA_TARGET);
        let along = (pl - ins).normalize();
        assert_eq!(p.label_at(pl + along * 0.75), LABEL_LUNG, "seed {seed}");
        assert_ne!(p.label_at(pl - along * 1.0), LABEL_LUNG, "seed {seed}");
        // The procedure side.
        let lateral = match p.options.side {
            Side::Right => -ins.x,
            Side::Left => ins.x,
        };
        assert!((50.0..110.0).contains(&lateral), "seed {seed}: {ins}");
        // The artery lies posterior and superior to the vein.
        let (v, a) = (at(landmark::VEIN_TARGET), at(landmark::ARTERY_TARGET));
        assert!(a.y > v.y && a.z > v.z, "seed {seed}: artery {a}, vein {v}");
        // Overshooting the vein on the textbook line reaches the lung within 30 mm of its back
        // wall.
        let dir = (v - ins).normalize();
        let back = (0..400)
            .map(|n| v + dir * (0.1 * f64::from(n)))
            .find(|q| p.label_at(*q) != LABEL_VEIN)
            .unwrap();
        let lung = (0..=300)
            .map(|n| 0.1 * f64::from(n))
            .find(|s| p.label_at(back + dir * *s) == LABEL_LUNG);
        assert!(
            lung.is_some(),
            "seed {seed}: no lung within 30 mm past the vein"
        );
    }
    let redraws: u32 = patients().iter().map(|p| p.redraws).sum();
    assert!(redraws < 200, "{redraws} redraws for 200 patients");
}

#[test]
fn measured_anatomy_lies_within_the_published_distributions() {
    let m: Vec<_> = patients().iter().map(|p| p.measurements).collect();
    // Roger et al. 2017 (ultrasound in volunteers): depth 20 ± 6, diameter 9 ± 2,
    // vein-to-pleura 6 ± 2 mm. The means within a third of the published standard deviation,
    // the standard deviations within 35 % of the published ones.
    for (name, values, mean, sd) in [
        (
            "vein depth",
            m.iter().map(|m| m.vein_depth_mm).collect::<Vec<_>>(),
            20.0,
            6.0,
        ),
        (
            "vein diameter",
            m.iter().map(|m| m.vein_diameter_mm).collect(),
            9.0,
            2.0,
        ),
        (
            "vein to pleura",
            m.iter().map(|m| m.vein_pleura_mm).collect(),
            6.0,
            2.0,
        ),
    ] {
        let (got_mean, got_sd) = mean_sd(&values);
        eprintln!("{name}: {got_mean:.2} ± {got_sd:.2} mm (published {mean} ± {sd})");
        assert!(
            (got_mean - mean).abs() <= sd / 3.0,
            "{name}: mean {got_mean} vs {mean}"
        );
        assert!(
            (got_sd / sd - 1.0).abs() <= 0.35,
            "{name}: sd {got_sd} vs {sd}"
        );
    }
    for m in &m {
        assert!(m.artery_vein_gap_mm > 1.0, "{m:?}");
        assert!(m.fat_thickness_mm > 1.0, "{m:?}");
    }
}

#[test]
fn the_textbook_line_keeps_the_scores_angle_rules_on_every_seed() {
    // docs/scoring.md (Braner et al. 2007): a needle more than 45° to the skin, or heading more
    // than 30° off the sternal notch along it, loses points. Measured as the session does, at
    // the entry, against the skin's normal (here from the label map's skin, ±2 mm).
    let (mut steepest, mut widest) = (0.0f64, 0.0f64);
    for p in patients() {
        let seed = p.options.seed;
        let at = |n: &str| p.landmark(n).unwrap();
        let (ins, vein, notch) = (
            at(landmark::INSERTION_SITE),
            at(landmark::VEIN_TARGET),
            at(landmark::STERNAL_NOTCH),
        );
        let h = 2.0;
        let sx = (skin_y(p, ins.x + h, ins.z) - skin_y(p, ins.x - h, ins.z)) / (2.0 * h);
        let sz = (skin_y(p, ins.x, ins.z + h) - skin_y(p, ins.x, ins.z - h)) / (2.0 * h);
        // The body lies at y > S(x, z): the gradient of y − S points inward.
        let inward = DVec3::new(-sx, 1.0, -sz).normalize();
        let axis = (vein - ins).normalize();
        let to_skin = 90.0 - axis.angle_between(inward).to_degrees();
        let along_skin = |d: DVec3| (d - inward * d.dot(inward)).normalize();
        let heading = along_skin(axis)
            .angle_between(along_skin(notch - ins))
            .to_degrees();
        assert!(
            to_skin <= 45.0 && heading <= 30.0,
            "seed {seed}: {to_skin:.1}° to the skin, {heading:.1}° off the notch"
        );
        steepest = steepest.max(to_skin);
        widest = widest.max(heading);
    }
    println!(
        "textbook line over 200 seeds: at most {steepest:.1}° to the skin (rule 45°), \
         {widest:.1}° off the notch (rule 30°)"
    );
}

#[test]
fn a_higher_bmi_deepens_the_vein_and_thickens_the_fat() {
    let (mut sum, mut same) = (0.0, 0);
    for seed in 1..=12u64 {
        let at = |bmi| {
            generate_patient(&PatientOptions {
                seed,
                bmi: Some(bmi),
                side: Side::Right,
            })
            .unwrap()
        };
        let (thin, heavy) = (at(18.0), at(35.0));
        let deeper = heavy.measurements.vein_depth_mm - thin.measurements.vein_depth_mm;
        sum += deeper;
        // The same draws but the BMI (no redraw at either): this patient's vein is deeper.
        if thin.redraws == heavy.redraws {
            same += 1;
            assert!(
                deeper >= 4.0,
                "seed {seed}: {:?} → {:?}",
                thin.measurements,
                heavy.measurements
            );
        }
        assert!(
            heavy.measurements.fat_thickness_mm > thin.measurements.fat_thickness_mm + 4.0,
            "seed {seed}"
        );
    }
    assert!(same >= 3, "only {same} of 12 seeds kept the same draws");
    assert!(sum / 12.0 >= 4.0, "mean deepening {} mm", sum / 12.0);
}

#[test]
fn the_notch_is_a_dip_and_the_chest_wall_is_curved() {
    for p in patients().iter().step_by(10) {
        let seed = p.options.seed;
        // The notch lies at least 3 mm behind the skin 25 mm beside it, on both sides.
        let notch = p.landmark(landmark::STERNAL_NOTCH).unwrap();
        for dx in [-25.0, 25.0] {
            let beside = skin_y(p, notch.x + dx, notch.z);
            assert!(
                notch.y - beside >= 3.0,
                "seed {seed}: notch {notch}, skin {beside} at dx {dx}"
            );
        }
        // Within 50 mm of the insertion site the skin departs from its best plane by at least
        // 2 mm RMS (least squares y = a + b x + c z over a 5 mm grid).
        let ins = p.landmark(landmark::INSERTION_SITE).unwrap();
        let pts: Vec<DVec3> = (-10..=10)
            .flat_map(|i| (-10..=10).map(move |k| (i, k)))
            .map(|(i, k)| (ins.x + 5.0 * f64::from(i), ins.z + 5.0 * f64::from(k)))
            .map(|(x, z)| DVec3::new(x, skin_y(p, x, z), z))
            .filter(|q| q.distance(ins) <= 50.0)
            .collect();
        let rms = plane_rms(&pts);
        assert!(
            rms >= 2.0,
            "seed {seed}: chest wall {rms} mm RMS from a plane"
        );
        assert_eq!(p.label_at(ins + DVec3::Y * 0.5), LABEL_SKIN);
    }
}

/// RMS distance (in y) of points from their least-squares plane y = a + b x + c z.
fn plane_rms(pts: &[DVec3]) -> f64 {
    let n = pts.len() as f64;
    let c = pts.iter().copied().sum::<DVec3>() / n;
    let (mut sxx, mut sxz, mut szz, mut sxy, mut szy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for p in pts {
        let d = *p - c;
        sxx += d.x * d.x;
        sxz += d.x * d.z;
        szz += d.z * d.z;
        sxy += d.x * d.y;
        szy += d.z * d.y;
    }
    let det = sxx * szz - sxz * sxz;
    let b = (sxy * szz - szy * sxz) / det;
    let cz = (szy * sxx - sxy * sxz) / det;
    (pts.iter()
        .map(|p| {
            let d = *p - c;
            (d.y - b * d.x - cz * d.z).powi(2)
        })
        .sum::<f64>()
        / n)
        .sqrt()
}

#[test]
fn the_cut_faces_stay_out_of_the_front_view_and_apart() {
    for (bmi, side) in [(17.0, Side::Right), (17.0, Side::Left), (40.0, Side::Right)] {
        let p = generate_patient(&PatientOptions {
            seed: 18,
            bmi: Some(bmi),
            side,
        })
        .unwrap();
        // Beside the chest, the body's side turns away from the front view all the way to the
        // modelled box's lateral face: no shelf of body facing the front (the skin's y rises
        // at least 0.3 mm per mm outwards over the last 10 mm inside the face; a shelf is flat).
        let (lo, hi) = p.bounds_mm();
        let (edge, out) = match side {
            Side::Right => (lo.x, -1.0),
            Side::Left => (hi.x, 1.0),
        };
        for z in [-100.0, -60.0, -20.0] {
            let near = edge - out * 2.0;
            let far = edge - out * 12.0;
            let slope = (skin_y(&p, near, z) - skin_y(&p, far, z)) / 10.0;
            assert!(slope >= 0.3, "BMI {bmi} {side:?} z {z}: slope {slope}");
        }
    }
    // The tissues under the skin end inside the skin's cut faces, not in their plane (coplanar
    // faces z-fight in the view).
    let p = generate_patient(&PatientOptions {
        seed: 18,
        bmi: None,
        side: Side::Right,
    })
    .unwrap();
    let scene =
        clem_anatomy::patient_scene(&p, 1.0, &clem_anatomy::SurfaceOptions::default()).unwrap();
    let skin = scene.skin().unwrap().mesh.bounds().unwrap();
    for t in &scene.tissues {
        if t.role == clem_scene::TissueRole::Skin {
            continue;
        }
        let (a, b) = t.mesh.bounds().unwrap();
        let inset = (a - skin.0).min(skin.1 - b).min_element();
        assert!(
            inset >= 0.5,
            "{}: {inset} mm inside the skin's bounds",
            t.name
        );
    }
}

#[test]
fn the_tissue_surfaces_have_no_voxel_terraces() {
    // The fat's surfaces within 15 mm of the insertion site lie on the analytic layer boundaries (2 mm
    // and 2 mm + fat below the skin); a surface from the voxel label map strays by its
    // terraces.
    let p = generate_patient(&PatientOptions {
        seed: 23,
        bmi: None,
        side: Side::Right,
    })
    .unwrap();
    let surface = clem_anatomy::SurfaceOptions::default();
    let scene = clem_anatomy::patient_scene(&p, 1.0, &surface).unwrap();
    let ins = p.landmark(landmark::INSERTION_SITE).unwrap();
    let boundaries = [
        clem_anatomy::patient::SKIN_MM,
        clem_anatomy::patient::SKIN_MM + p.params.fat_mm,
    ];
    let p95 = |mesh: &clem_geom::TriMesh| {
        let mut off: Vec<f64> = mesh
            .positions()
            .iter()
            .filter(|v| v.distance(ins) < 15.0)
            .map(|v| {
                let d = p.depth_mm(*v);
                boundaries
                    .iter()
                    .map(|b| (d - b).abs())
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        assert!(
            off.len() > 100,
            "{} vertices near the insertion site",
            off.len()
        );
        off.sort_by(f64::total_cmp);
        off[off.len() * 95 / 100]
    };
    let fat = &scene
        .tissues
        .iter()
        .find(|t| t.name == "subcutaneous_fat")
        .unwrap()
        .mesh;
    let smooth = p95(fat);
    let (labels, _) = p.volumes(1.0).unwrap();
    let mut mask = labels.filled_like(false);
    for (o, &l) in mask.data_mut().iter_mut().zip(labels.data()) {
        *o = l == clem_anatomy::phantom::LABEL_FAT;
    }
    let voxels = p95(&clem_anatomy::mask_surface(&mask, &surface).unwrap());
    eprintln!(
        "fat surfaces off the layer boundaries, 95th percentile: {smooth:.3} mm analytic, {voxels:.3} mm from the label map"
    );
    // Measured: 0.001 mm analytic, 0.117 mm from the label map.
    assert!(smooth < 0.02, "{smooth} mm");
    assert!(voxels > 0.06, "{voxels} mm");
}
