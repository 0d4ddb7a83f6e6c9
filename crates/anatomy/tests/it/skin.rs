//! The skin from the body mask: on the phantom against its ground-truth labels, and on the real
//! POPI thorax CT.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clem_anatomy::phantom::{LABEL_AIR, LABEL_LUNG};
use clem_anatomy::phantom::{PhantomOptions, thorax_phantom};
use clem_anatomy::{TAUBIN_LAMBDA, TAUBIN_MU};
use clem_anatomy::{body_mask, marching_cubes, taubin_smooth};
use clem_geom::{TriMesh, Volume};
use std::collections::HashMap;

fn as_levels(mask: &Volume<bool>) -> Volume<f32> {
    let mut v = mask.filled_like(0.0f32);
    for (o, &m) in v.data_mut().iter_mut().zip(mask.data()) {
        *o = if m { 1.0 } else { 0.0 };
    }
    v
}

#[test]
fn phantom_body_mask_is_its_labelled_body() {
    let phantom = thorax_phantom(&PhantomOptions::default()).unwrap();
    let mask = body_mask(&phantom.ct, -300.0);
    // The phantom's box cuts the body behind and below, so its lung reaches the box's edge:
    // only the lung may be left open. Everything else labelled is body, air is not.
    let mut wrong = 0usize;
    for (&m, &l) in mask.data().iter().zip(phantom.labels.data()) {
        if l != LABEL_LUNG && m != (l != LABEL_AIR) {
            wrong += 1;
        }
    }
    assert!(wrong < 100, "{wrong} voxels wrong");
}

/// The edges used by one triangle only, as vertex pairs.
fn boundary_edges(mesh: &TriMesh) -> Vec<(u32, u32)> {
    let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
    for t in mesh.triangles() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    edges
        .into_iter()
        .filter(|&(_, c)| c == 1)
        .map(|(e, _)| e)
        .collect()
}

#[test]
fn popi_skin_is_the_outer_surface() {
    let Some(ct) = crate::common::popi() else {
        return;
    };
    let raw = marching_cubes(ct, -300.0).unwrap();
    let mask = body_mask(ct, -300.0);
    let skin = marching_cubes(&as_levels(&mask), 0.5).unwrap();
    let smooth = taubin_smooth(&skin, 10, TAUBIN_LAMBDA, TAUBIN_MU).unwrap();
    println!(
        "POPI at −300 HU: every surface {:.0} mm², {} triangles; skin only {:.0} mm², {} triangles; smoothed {:.0} mm²",
        raw.area_mm2(),
        raw.triangle_count(),
        skin.area_mm2(),
        skin.triangle_count(),
        smooth.area_mm2()
    );
    // The skin is closed but where the scan cuts the body, at its first and last slices, and
    // is a fraction of all −300 HU surfaces (lungs, airways, table).
    let p = skin.positions();
    let (z0, z1) = (
        ct.origin_mm().z,
        ct.index_to_world(0.0, 0.0, (ct.dims()[2] - 1) as f64).z,
    );
    for (a, b) in boundary_edges(&skin) {
        for v in [a, b] {
            let z = p[v as usize].z;
            assert!(
                (z - z0).abs() < 1e-6 || (z - z1).abs() < 1e-6,
                "open edge at z = {z}"
            );
        }
    }
    assert!(skin.area_mm2() < 0.5 * raw.area_mm2());
    // A thorax of about 330 × 220 mm over 282 mm of slices: a skin of 0.2–0.4 m².
    assert!((2e5..4e5).contains(&skin.area_mm2()), "{}", skin.area_mm2());
}
