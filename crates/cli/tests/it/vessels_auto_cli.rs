//! `clem mesh --vessels auto` on the POPI thorax CT (non-contrast, no vessel masks), on both
//! sides: the scene is made with every landmark, its vessel meshes keep at least 0.5 mm from
//! its bone and lung meshes, and a straight headless insertion from `insertion_site` to
//! `vein_target` succeeds.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use clem_geom::RayCaster;
use common::{clem, json, shared};

/// The least distance from any vertex of `mesh` to the surface `other`, mm; a vertex inside
/// `other` counts as 0 (up to `cap` mm; `cap` when nothing is nearer).
fn least_distance(mesh: &clem_geom::TriMesh, other: &RayCaster, cap: f64) -> f64 {
    mesh.positions()
        .iter()
        .map(|&p| {
            if other.contains(p) {
                0.0
            } else {
                other.nearest_point(p, cap).map_or(cap, |s| s.distance_mm)
            }
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn popi_vessels_auto_scene_clear_and_the_vein_path_succeeds() {
    let Some(ct) = shared("ct/popi-thorax-00") else {
        return;
    };
    // POPI has both clavicles, first ribs and lung apices (arms raised, both clavicles cut by
    // the scan's top about 70 mm from the midline): both sides are placed.
    for side in ["right", "left"] {
        check_side(&ct, side);
    }
}

fn check_side(ct: &std::path::Path, side: &str) {
    let dir = tempfile::tempdir().unwrap();
    let scene_dir = dir.path().join("popi");
    let started = std::time::Instant::now();
    let made = json(&clem(&[
        "mesh",
        "--ct",
        ct.to_str().unwrap(),
        "--scene",
        scene_dir.to_str().unwrap(),
        "--vessels",
        "auto",
        "--side",
        side,
        "--json",
    ]));
    println!(
        "clem mesh --vessels auto --side {side}: {:.1} s; {}",
        started.elapsed().as_secs_f64(),
        made["vessels"]
    );
    for name in clem_scene::landmark::ALL {
        assert!(made["landmarks"][name].is_array(), "{name} missing: {made}");
    }
    // The right side is at negative x, the left at positive x.
    let vein_target = made["landmarks"]["vein_target"][0].as_f64().unwrap();
    let midline = made["vessels"]["midline_x_mm"].as_f64().unwrap();
    let sign = if side == "right" { -1.0 } else { 1.0 };
    assert!(sign * (vein_target - midline) > 20.0, "{made}");

    // Measured on the meshes the scene holds.
    let scene = clem_io::read_scene(&scene_dir).unwrap();
    let caster =
        |role| RayCaster::new(&scene.tissue(role).expect("tissue in the scene").mesh).unwrap();
    let bone = caster(clem_scene::TissueRole::Bone);
    let lung = caster(clem_scene::TissueRole::Lung);
    for role in [clem_scene::TissueRole::Vein, clem_scene::TissueRole::Artery] {
        let vessel = &scene.tissue(role).unwrap().mesh;
        let to_bone = least_distance(vessel, &bone, 20.0);
        let to_lung = least_distance(vessel, &lung, 20.0);
        println!(
            "{side} {}: {to_bone:.2} mm from bone, {to_lung:.2} mm from lung",
            role.name()
        );
        assert!(to_bone >= 0.5, "{}: {to_bone} mm from bone", role.name());
        assert!(to_lung >= 0.5, "{}: {to_lung} mm from lung", role.name());
    }

    // A straight insertion from the insertion site at the vein target, past it by 20 mm.
    let depth = made["vessels"]["needle_to_vein_mm"].as_f64().unwrap() + 20.0;
    let script = dir.path().join("vein.toml");
    std::fs::write(
        &script,
        format!(
            "[[step]]\naction = \"insert\"\nentry = \"insertion_site\"\naim = \"vein_target\"\n\
             speed_mm_s = 20.0\ndepth_mm = {:.1}\n",
            depth.min(150.0)
        ),
    )
    .unwrap();
    let run = json(&clem(&[
        "sim",
        "--headless",
        "--fast",
        "--scene",
        scene_dir.to_str().unwrap(),
        "--script",
        script.to_str().unwrap(),
        "--json",
    ]));
    println!(
        "{side} insertion: {} (score {})",
        run["outcome"], run["score"]
    );
    assert_eq!(run["outcome"], "success", "{side}: {run}");
}
