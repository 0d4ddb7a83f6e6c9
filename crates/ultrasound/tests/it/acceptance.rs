//! Issue 13's "what must be shown", as pixel tests on the built-in scene (and a block of
//! tissue for the speckle's motion, where the true displacement is known).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use clem_anatomy::builtin_scene;
use clem_geom::{DVec3, TriMesh};
use clem_scene::{Scene, Tissue, TissueRole, landmark};
use clem_ultrasound::{
    Frame, FrameRequest, Imaging, NO_TISSUE, ProbePlane, ProbePose, UltrasoundScene, VeinWall,
};
use std::sync::OnceLock;

struct Builtin {
    scene: Scene,
    us: UltrasoundScene,
}

fn builtin() -> &'static Builtin {
    static B: OnceLock<Builtin> = OnceLock::new();
    B.get_or_init(|| {
        let scene = builtin_scene().unwrap();
        let us = UltrasoundScene::new(&scene).unwrap();
        Builtin { scene, us }
    })
}

fn at(name: &str) -> DVec3 {
    builtin().scene.landmark(name).unwrap()
}

fn index_of(name: &str) -> u16 {
    builtin()
        .scene
        .tissues
        .iter()
        .position(|t| t.name == name)
        .unwrap() as u16
}

fn request(pose: ProbePose, press_mm: f64) -> FrameRequest {
    FrameRequest {
        pose,
        press_mm,
        needle: None,
        time_s: 0.0,
        imaging: Imaging {
            width_px: 256,
            height_px: 256,
            ..Imaging::default()
        },
    }
}

fn median(mut v: Vec<u8>) -> f64 {
    assert!(!v.is_empty());
    v.sort_unstable();
    f64::from(v[v.len() / 2])
}

/// Pixels with a label, and pixels within `margin` px of them without it (and not bone).
fn inside_and_around(frame: &Frame, label: u16, margin: i64) -> (Vec<u8>, Vec<u8>) {
    let (w, h) = (frame.width as i64, frame.height as i64);
    let is = |x: i64, y: i64| frame.labels[(y * w + x) as usize] == label;
    let (mut inside, mut around) = (Vec::new(), Vec::new());
    for y in 0..h {
        for x in 0..w {
            let v = frame.pixels[(y * w + x) as usize];
            if is(x, y) {
                inside.push(v);
                continue;
            }
            let l = frame.labels[(y * w + x) as usize];
            let bone =
                l != NO_TISSUE && builtin().scene.tissues[l as usize].role == TissueRole::Bone;
            let near = (-margin..=margin).any(|dy| {
                (-margin..=margin).any(|dx| {
                    let (a, b) = (x + dx, y + dy);
                    a >= 0 && b >= 0 && a < w && b < h && is(a, b)
                })
            });
            if near && !bone {
                around.push(v);
            }
        }
    }
    (inside, around)
}

#[test]
fn short_axis_vein_lumen_is_dark() {
    let b = builtin();
    let pose =
        b.us.place_probe(at(landmark::INSERTION_SITE), ProbePlane::Short, None)
            .unwrap();
    let frame = b.us.render(&request(pose, 0.0)).unwrap();
    let vein = index_of("subclavian_vein");
    let (inside, around) = inside_and_around(&frame, vein, (3.0 / frame.mm_per_px) as i64);
    assert!(
        inside.len() > 200,
        "the vein is in view: {} px",
        inside.len()
    );
    let (lumen, tissue) = (median(inside), median(around));
    assert!(lumen < 0.5 * tissue, "lumen {lumen} vs tissue {tissue}");
    // The image also has the structures measured: the vein's area is that of an 11 mm tube
    // cut across (π 5.5² ≈ 95 mm²) within the meshing's and the obliquity's margin.
    let s = frame.structure("subclavian_vein").unwrap();
    assert!(s.area_mm2 > 70.0 && s.area_mm2 < 140.0, "{}", s.area_mm2);
}

/// A probe between the insertion site and the clavicle point sees both vessels.
fn both_vessels_pose() -> ProbePose {
    let p = at(landmark::INSERTION_SITE) * 0.6 + at(landmark::CLAVICLE_POINT) * 0.4;
    builtin()
        .us
        .place_probe(p, ProbePlane::Short, None)
        .unwrap()
}

fn wide_deep(pose: ProbePose, press_mm: f64) -> FrameRequest {
    FrameRequest {
        imaging: Imaging {
            width_mm: 50.0,
            depth_mm: 60.0,
            ..request(pose, press_mm).imaging
        },
        ..request(pose, press_mm)
    }
}

#[test]
fn a_press_collapses_the_vein_and_spares_the_artery() {
    let b = builtin();
    let pose = both_vessels_pose();
    let rest = b.us.render(&wide_deep(pose, 0.0)).unwrap();
    let pressed = b.us.render(&wide_deep(pose, 8.0)).unwrap();
    let area = |f: &Frame, n: &str| f.structure(n).map_or(0.0, |s| s.area_mm2);
    let (v0, v1) = (
        area(&rest, "subclavian_vein"),
        area(&pressed, "subclavian_vein"),
    );
    let (a0, a1) = (
        area(&rest, "subclavian_artery"),
        area(&pressed, "subclavian_artery"),
    );
    assert!(
        v0 > 40.0 && a0 > 20.0,
        "both in view: vein {v0}, artery {a0}"
    );
    assert!(v1 <= 0.7 * v0, "vein {v0} -> {v1} mm²");
    assert!(a1 >= 0.85 * a0, "artery {a0} -> {a1} mm²");
    assert!(pressed.probe_force_n > 5.0 && pressed.probe_force_n < 30.0);
    // The press brings the deep tissue nearer the face: the artery's centre rises.
    let y = |f: &Frame| f.structure("subclavian_artery").unwrap().centre_px[1];
    assert!(
        y(&pressed) < y(&rest) - 2.0 / rest.mm_per_px,
        "{} {}",
        y(&rest),
        y(&pressed)
    );
}

#[test]
fn the_artery_pulses_by_a_few_percent() {
    let b = builtin();
    let pose = both_vessels_pose();
    let at_time = |t: f64| {
        let f =
            b.us.render(&FrameRequest {
                time_s: t,
                ..wide_deep(pose, 0.0)
            })
            .unwrap();
        f.structure("subclavian_artery").unwrap().area_mm2
    };
    // Systole (t = 0.25 s, 113 mmHg) and diastole (0.75 s, 73 mmHg) at 1 Hz.
    let (sys, dia) = (at_time(0.25), at_time(0.75));
    let change = sys / dia - 1.0;
    assert!(change > 0.01 && change < 0.12, "{sys} {dia}");
}

#[test]
fn below_the_clavicle_is_shadowed() {
    let b = builtin();
    let pose =
        b.us.place_probe(at(landmark::CLAVICLE_POINT), ProbePlane::Short, None)
            .unwrap();
    let frame = b.us.render(&request(pose, 0.0)).unwrap();
    let clavicle = index_of("clavicle");
    let (w, h) = (frame.width as usize, frame.height as usize);
    let below = (2.0 / frame.mm_per_px) as usize;
    let (mut shadow, mut lit) = (Vec::new(), Vec::new());
    for x in 0..w {
        let first = (0..h).find(|&y| frame.labels[y * w + x] == clavicle);
        let any_bone = (0..h).find(|&y| {
            let l = frame.labels[y * w + x];
            l != NO_TISSUE && b.scene.tissues[l as usize].role == TissueRole::Bone
        });
        match (first, any_bone) {
            (Some(y0), _) => {
                // Under the bone's surface and its bright line.
                let ys = (y0 + below)..h;
                shadow.extend(ys.map(|y| frame.pixels[y * w + x]));
            }
            (None, None) => {
                let l0 = (0..h).find(|&y| frame.labels[y * w + x] != NO_TISSUE);
                if l0.is_some() {
                    lit.extend((h / 4..h).map(|y| frame.pixels[y * w + x]));
                }
            }
            _ => {}
        }
    }
    assert!(
        shadow.len() > 1000 && lit.len() > 1000,
        "{} {}",
        shadow.len(),
        lit.len()
    );
    let mean = |v: &[u8]| v.iter().map(|&p| f64::from(p)).sum::<f64>() / v.len() as f64;
    assert!(
        mean(&shadow) < 0.2 * mean(&lit),
        "{} vs {}",
        mean(&shadow),
        mean(&lit)
    );
}

/// A needle from the insertion site to the vein target, imaged in its plane from the skin
/// over the middle of its path; the tip `short_mm` short of the target.
fn needle_frame(short_mm: f64) -> (Frame, Frame) {
    let b = builtin();
    let (site, target) = (at(landmark::INSERTION_SITE), at(landmark::VEIN_TARGET));
    let depth = site.distance(target) - short_mm;
    let needle = b.us.needle(site, target, depth).unwrap();
    // The probe on the skin over the middle of the needle's path (the skin faces -y there).
    let mid = (site + target) * 0.5;
    let over = DVec3::new(mid.x, site.y, mid.z);
    let pose =
        b.us.place_probe(over, ProbePlane::Needle, Some(&needle))
            .unwrap();
    let mut req = request(pose, 0.0);
    req.imaging.width_mm = 50.0;
    let without = b.us.render(&req).unwrap();
    req.needle = Some(needle);
    (b.us.render(&req).unwrap(), without)
}

#[test]
fn an_in_plane_needle_tip_is_bright() {
    let (frame, _) = needle_frame(0.0);
    let tip = frame.needle_tip_px.expect("the tip is in the image");
    assert!(frame.needle_tip_elevation_mm.unwrap() < 0.1);
    let (w, h) = (frame.width as i64, frame.height as i64);
    let (tx, ty) = (tip[0] as i64, tip[1] as i64);
    let mut best = 0u8;
    for dy in -1..=1 {
        for dx in -1..=1 {
            let (x, y) = (tx + dx, ty + dy);
            if x >= 0 && y >= 0 && x < w && y < h {
                best = best.max(frame.pixels[(y * w + x) as usize]);
            }
        }
    }
    let med = median(frame.pixels.clone());
    assert!(
        f64::from(best) >= 1.5 * med.max(1.0),
        "tip {best} vs median {med}"
    );
    assert_eq!(frame.vein_wall, VeinWall::Punctured);
}

/// How far short of the vein target the needle's tip is when it tents the vein's wall by
/// 2 mm, mm.
fn tenting_by_2_mm_short_mm() -> f64 {
    let b = builtin();
    let (site, target) = (at(landmark::INSERTION_SITE), at(landmark::VEIN_TARGET));
    // Where the vein's wall is along the needle: the first depth that touches it.
    let wall = (0..2000)
        .map(|k| k as f64 * 0.05)
        .find(|&s| {
            let n = b.us.needle(site, target, s).unwrap();
            b.us.vein_wall(&n) != VeinWall::Untouched
        })
        .unwrap();
    site.distance(target) - (wall + 2.0)
}

#[test]
fn the_needle_tents_the_vein_wall_before_it_gives_way() {
    let (tented, plain) = needle_frame(tenting_by_2_mm_short_mm());
    match tented.vein_wall {
        VeinWall::Tenting(d) => assert!((d - 2.0).abs() < 0.1, "{d}"),
        w => panic!("{w:?}"),
    }
    // The vein's upper wall under the tip is deeper than without the needle.
    let vein = index_of("subclavian_vein");
    let tip = tented.needle_tip_px.unwrap();
    let w = tented.width as usize;
    let top = |f: &Frame, x: usize| (0..f.height as usize).find(|&y| f.labels[y * w + x] == vein);
    let x = tip[0] as usize;
    let (Some(a), Some(b)) = (top(&tented, x), top(&plain, x)) else {
        panic!("the vein under the tip");
    };
    let pushed_mm = (a as f64 - b as f64) * tented.mm_per_px;
    assert!(pushed_mm > 0.8, "the wall moved {pushed_mm} mm");
}

#[test]
fn speckle_is_the_same_from_frame_to_frame() {
    let b = builtin();
    let pose =
        b.us.place_probe(at(landmark::INSERTION_SITE), ProbePlane::Short, None)
            .unwrap();
    let one = b.us.render(&request(pose, 3.0)).unwrap();
    let two = b.us.render(&request(pose, 3.0)).unwrap();
    assert_eq!(one.pixels, two.pixels);
    // And it is speckle: neighbouring tissue pixels differ.
    let w = one.width as usize;
    let row = 128 * w;
    let distinct: std::collections::BTreeSet<u8> =
        one.pixels[row + 60..row + 200].iter().copied().collect();
    assert!(distinct.len() > 20, "{distinct:?}");
}

/// Pearson correlation of two equal-length rows.
fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    sab / (saa * sbb).sqrt().max(1e-12)
}

#[test]
fn speckle_follows_the_tissue_under_a_press() {
    // A block of soft tissue 100 mm deep; the probe on its top face (y = 0), beam along +y.
    let skin =
        TriMesh::closed_box(DVec3::new(-60.0, 0.0, -60.0), DVec3::new(60.0, 100.0, 60.0)).unwrap();
    let scene = Scene {
        name: "block".to_owned(),
        tissues: vec![Tissue::new("skin", TissueRole::Skin, skin)],
        landmarks: Vec::new(),
    };
    let us = UltrasoundScene::new(&scene).unwrap();
    let pose = ProbePose::new(DVec3::new(0.3, 0.0, 0.2), DVec3::Y, DVec3::X).unwrap();
    let req = |press: f64| FrameRequest {
        pose,
        press_mm: press,
        needle: None,
        time_s: 0.0,
        imaging: Imaging {
            width_mm: 40.0,
            depth_mm: 60.0,
            width_px: 200,
            height_px: 300,
            ..Imaging::default()
        },
    };
    let press = 3.0;
    let rest = us.render(&req(0.0)).unwrap();
    let pressed = us.render(&req(press)).unwrap();
    let mm = rest.mm_per_px;
    assert!((mm - 0.2).abs() < 1e-12);
    let w = rest.width as usize;
    let band = |f: &Frame, y0: usize, rows: usize| -> Vec<f64> {
        (y0..y0 + rows)
            .flat_map(|y| (20..180).map(move |x| (y, x)))
            .map(|(y, x)| f64::from(f.pixels[y * w + x]))
            .collect()
    };
    // Below the floor (40 mm under the skin) the tissue does not move, while the face went
    // 3 mm (15 rows) deeper: the pressed image there is the rest image 15 rows up.
    let shift = (press / mm).round() as usize;
    let deep = 46.0 / mm;
    let (y0, rows) = (deep as usize, 40);
    let b_pressed = band(&pressed, y0, rows);
    let followed = correlation(&b_pressed, &band(&rest, y0 + shift, rows));
    let fixed_to_image = correlation(&b_pressed, &band(&rest, y0, rows));
    assert!(followed > 0.95, "{followed}");
    assert!(fixed_to_image < 0.3, "{fixed_to_image}");
    // In the compressed tissue the speckle tracks too: the best match of a band at 20 mm lies
    // between no shift and the full press, with a high correlation (speckle tracking).
    let y1 = (20.0 / mm) as usize;
    let b1 = band(&pressed, y1, 20);
    let (best_shift, best) = (0..=shift + 2)
        .map(|s| (s, correlation(&b1, &band(&rest, y1 + s, 20))))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap();
    assert!(best > 0.7, "{best} at {best_shift}");
    assert!(
        best_shift >= 1 && best_shift < shift,
        "{best_shift} of {shift}"
    );
}

/// A fingerprint of everything a frame shows (FNV-1a over its bytes): the pixels, the labels,
/// the structures, the needle tip, the vein wall, the probe's force and the vessels.
fn fingerprint(f: &Frame) -> u64 {
    let mut bytes = f.pixels.clone();
    bytes.extend(f.labels.iter().flat_map(|l| l.to_le_bytes()));
    let mut numbers = vec![f.mm_per_px, f.probe_force_n];
    for s in &f.structures {
        bytes.extend(s.name.bytes());
        numbers.extend([s.centre_px[0], s.centre_px[1], s.area_mm2]);
    }
    for v in &f.vessels {
        bytes.extend(v.name.bytes());
        numbers.extend([v.external_mmhg, v.lumen_mmhg, v.area_ratio]);
    }
    numbers.extend(f.needle_tip_px.into_iter().flatten());
    numbers.extend(f.needle_tip_elevation_mm);
    bytes.extend(format!("{:?}", f.vein_wall).bytes());
    bytes.extend(numbers.iter().flat_map(|x| x.to_bits().to_le_bytes()));
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// The fingerprints of the phantom's views, taken before issue 22 split `bmode.rs` by
/// concern (the split must not move a pixel). A change meant to alter the image updates
/// them, saying why in its commit; any other change must leave them.
const PINNED: [(&str, u64); 5] = [
    (
        "short axis, pressed 8 mm, at systole",
        0xa8db_cfc5_bdac_e23b,
    ),
    ("long axis, 50 mm wide, 60 mm deep", 0xb863_1690_8923_9122),
    ("the clavicle's shadow", 0x47e0_4c22_e8e6_c38b),
    ("needle in plane, tip at the target", 0x76c4_2dfc_b4aa_d0bb),
    (
        "needle tenting the vein's wall by 2 mm",
        0xdd19_8823_05d1_6f5f,
    ),
];

#[test]
fn the_phantoms_views_keep_their_pinned_fingerprints() {
    let b = builtin();
    let site = at(landmark::INSERTION_SITE);
    let short = b.us.place_probe(site, ProbePlane::Short, None).unwrap();
    let long = b.us.place_probe(site, ProbePlane::Long, None).unwrap();
    let clavicle =
        b.us.place_probe(at(landmark::CLAVICLE_POINT), ProbePlane::Short, None)
            .unwrap();
    let frames = [
        b.us.render(&FrameRequest {
            time_s: 0.25,
            ..request(short, 8.0)
        })
        .unwrap(),
        b.us.render(&wide_deep(long, 0.0)).unwrap(),
        b.us.render(&request(clavicle, 0.0)).unwrap(),
        needle_frame(0.0).0,
        needle_frame(tenting_by_2_mm_short_mm()).0,
    ];
    let got: Vec<(&str, u64)> = PINNED
        .iter()
        .zip(&frames)
        .map(|(&(name, _), f)| (name, fingerprint(f)))
        .collect();
    assert_eq!(got, PINNED, "the frames changed: {got:#x?}");
}
