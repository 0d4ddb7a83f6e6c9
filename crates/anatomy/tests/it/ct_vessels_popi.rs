//! `ct_vessels` on the POPI thorax CT (non-contrast, arms raised): on both sides the clavicle,
//! the first rib and the lung apex are found, the vessels keep their clearance from the bone
//! and lung masks, and every landmark is placed on the procedure side.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use clem_anatomy::SceneOptions;
use clem_anatomy::ct_vessels::{CLEARANCE_MM, ct_vessels};
use clem_anatomy::patient::Side;
use clem_scene::landmark;

#[test]
fn popi_vessels_on_both_sides_clear_of_bone_and_lung() {
    let Some(ct) = common::popi() else {
        return;
    };
    for side in [Side::Right, Side::Left] {
        let started = std::time::Instant::now();
        let v = ct_vessels(ct, &SceneOptions::default(), side, &mut |_| {})
            .unwrap_or_else(|e| panic!("{side:?}: {e}"));
        let f = &v.found;
        let c = &v.clearances;
        let p = |p: clem_geom::DVec3| format!("({:.1}, {:.1}, {:.1})", p.x, p.y, p.z);
        println!(
            "{} side, {:.1} s: midline x {:.1}; manubrium top {}",
            side.name(),
            started.elapsed().as_secs_f64(),
            f.midline_x_mm,
            p(f.manubrium_top)
        );
        println!(
            "  clavicle {} to {}, {:.1} mm tracked (cut by the scan: {}); first rib {} to {}; \
             lung apex {}",
            p(f.clavicle[0]),
            p(*f.clavicle.last().unwrap()),
            f.clavicle_length_mm(),
            f.clavicle_cut,
            p(f.first_rib[0]),
            p(*f.first_rib.last().unwrap()),
            p(f.lung_apex)
        );
        let length = |t: &[(clem_geom::DVec3, f64)]| -> f64 {
            t.windows(2).map(|w| w[0].0.distance(w[1].0)).sum()
        };
        println!(
            "  vein {} to {} ({:.1} mm long, {:.1} mm across); artery {} to {} ({:.1} mm across)",
            p(v.vein[0].0),
            p(v.vein.last().unwrap().0),
            length(&v.vein),
            2.0 * v.vein[0].1,
            p(v.artery[0].0),
            p(v.artery.last().unwrap().0),
            2.0 * v.artery[0].1
        );
        println!("  {c:.2?}");
        for (n, q) in &v.landmarks {
            println!("  {n}: {}", p(*q));
        }

        assert!(f.clavicle_length_mm() >= 50.0, "{side:?}: {f:?}");
        assert!(length(&v.vein) >= 30.0, "{side:?}");
        // Checked at the knots and the quarter points of each segment (about 0.6 mm apart);
        // between them the wall may come a little nearer.
        for (what, d) in [
            ("vein-bone", c.vein_bone_mm),
            ("vein-lung", c.vein_lung_mm),
            ("artery-bone", c.artery_bone_mm),
            ("artery-lung", c.artery_lung_mm),
        ] {
            assert!(d >= CLEARANCE_MM - 0.1, "{side:?}: {what} {d} mm");
        }
        assert!(c.artery_vein_gap_mm > 0.0, "{side:?}: {c:?}");
        assert!(
            c.needle_to_vein_mm > 0.0 && c.needle_to_vein_mm < 150.0,
            "{side:?}: {c:?}"
        );
        for name in landmark::ALL {
            assert!(
                v.landmarks.iter().any(|(n, _)| n == name),
                "{side:?}: no {name}"
            );
        }
        let at = |name: &str| v.landmarks.iter().find(|(n, _)| n == name).unwrap().1;
        let sign = if side == Side::Right { -1.0 } else { 1.0 };
        for name in [
            landmark::INSERTION_SITE,
            landmark::VEIN_TARGET,
            landmark::ARTERY_TARGET,
            landmark::PLEURA_TARGET,
            landmark::CLAVICLE_POINT,
        ] {
            assert!(
                sign * (at(name).x - f.midline_x_mm) > 20.0,
                "{side:?}: {name} not on the side"
            );
        }
        // The sternal notch at the manubrium's top, on the midline.
        let notch = at(landmark::STERNAL_NOTCH);
        assert!((notch.z - f.manubrium_top.z).abs() < 1e-9);
        assert!((notch.x - f.midline_x_mm).abs() < 1e-9);
    }
}
