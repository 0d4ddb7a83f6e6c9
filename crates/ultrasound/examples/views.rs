//! Writes the short-axis, long-axis, compressed and needle views of the built-in phantom to a
//! folder (default `.`): `cargo run -p clem-ultrasound --release --example views -- DIR`.

use clem_anatomy::builtin_scene;
use clem_scene::landmark;
use clem_ultrasound::{FrameRequest, Imaging, ProbePlane, UltrasoundScene};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args().nth(1).unwrap_or_else(|| ".".to_owned());
    let scene = builtin_scene()?;
    for t in &scene.tissues {
        println!(
            "{} {:?} {} tris {:?}",
            t.name,
            t.role,
            t.mesh.triangle_count(),
            t.mesh.bounds()
        );
    }
    for (n, p) in &scene.landmarks {
        println!("{n} {p}");
    }
    let us = UltrasoundScene::new(&scene)?;
    let site = scene
        .landmark(landmark::INSERTION_SITE)
        .ok_or("no insertion site")?;
    let vein = scene
        .landmark(landmark::VEIN_TARGET)
        .ok_or("no vein target")?;
    let clav = scene
        .landmark(landmark::CLAVICLE_POINT)
        .ok_or("no clavicle point")?;
    let imaging = Imaging {
        width_px: 384,
        height_px: 384,
        ..Imaging::default()
    };
    let shots: Vec<(&str, clem_geom::DVec3, ProbePlane, f64, Option<f64>)> = vec![
        ("short", site, ProbePlane::Short, 0.0, None),
        ("long", site, ProbePlane::Long, 0.0, None),
        ("compressed", site, ProbePlane::Short, 8.0, None),
        ("clavicle", clav, ProbePlane::Short, 0.0, None),
        (
            "needle",
            clem_geom::DVec3::new((site.x + vein.x) / 2.0, site.y, (site.z + vein.z) / 2.0),
            ProbePlane::Needle,
            0.0,
            Some(0.0),
        ),
        (
            "tent",
            clem_geom::DVec3::new((site.x + vein.x) / 2.0, site.y, (site.z + vein.z) / 2.0),
            ProbePlane::Needle,
            0.0,
            Some(-8.0),
        ),
    ];
    for (name, at, plane, press, needle_extra) in shots {
        let needle = match needle_extra {
            Some(extra) if extra < 0.0 => {
                // 2 mm past the vein's wall along the needle: the wall tents.
                let wall = (0..4000)
                    .map(|k| k as f64 * 0.05)
                    .find(|&s| {
                        us.needle(site, vein, s)
                            .is_ok_and(|n| us.vein_wall(&n) != clem_ultrasound::VeinWall::Untouched)
                    })
                    .ok_or("no vein wall on the needle's path")?;
                Some(us.needle(site, vein, wall - extra / 4.0)?)
            }
            Some(extra) => Some(us.needle(site, vein, vein.distance(site) + extra)?),
            None => None,
        };
        let pose = us.place_probe(at, plane, needle.as_ref())?;
        let req = FrameRequest {
            pose,
            press_mm: press,
            needle,
            time_s: 0.0,
            imaging,
        };
        let t = std::time::Instant::now();
        let frame = us.render(&req)?;
        println!(
            "{name}: {:.1} ms, wall {:?}, force {:.2} N, vessels {:?}",
            t.elapsed().as_secs_f64() * 1e3,
            frame.vein_wall,
            frame.probe_force_n,
            frame.vessels
        );
        for s in &frame.structures {
            println!(
                "   {} {:?} {:?} {:.1} mm2",
                s.name, s.role, s.centre_px, s.area_mm2
            );
        }
        println!(
            "   tip {:?} el {:?}",
            frame.needle_tip_px, frame.needle_tip_elevation_mm
        );
        frame.to_image().save(format!("{dir}/us-{name}.png"))?;
    }
    Ok(())
}
