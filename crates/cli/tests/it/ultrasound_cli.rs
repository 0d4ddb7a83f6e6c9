//! `clem ultrasound` on the built-in phantom, checked on the PNG it writes and its JSON: the
//! short axis shows a dark vein where the JSON says it is, a press shrinks it, an in-plane
//! needle's tip is bright at the pixel the JSON gives, and bad input is one line.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use common::{clem, fails, json};
use image::GrayImage;

fn run(dir: &std::path::Path, name: &str, extra: &[&str]) -> (serde_json::Value, GrayImage) {
    let out = dir.join(name);
    let mut args = vec![
        "ultrasound",
        "--out",
        out.to_str().unwrap(),
        "--size",
        "256x256",
        "--json",
    ];
    args.extend_from_slice(extra);
    let v = json(&clem(&args));
    let img = image::open(&out).unwrap().to_luma8();
    (v, img)
}

fn structure<'a>(v: &'a serde_json::Value, name: &str) -> Option<&'a serde_json::Value> {
    v["structures"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == name)
}

#[test]
fn short_axis_press_and_needle() {
    let dir = tempfile::tempdir().unwrap();
    let (v, img) = run(dir.path(), "short.png", &["--probe", "insertion_site"]);
    assert_eq!(img.dimensions(), (256, 256));
    assert_eq!(v["width"], 256);
    assert_eq!(v["height"], 256);
    // 40 mm wide, 50 mm deep in 256 square pixels.
    let mm = v["mm_per_px"].as_f64().unwrap();
    assert!((mm - 50.0 / 256.0).abs() < 1e-9, "{mm}");
    assert!(v["frame_ms"].as_f64().unwrap() > 0.0);
    assert!(v["needle_tip_px"].is_null());
    let vein = structure(&v, "subclavian_vein").expect("the vein is crossed");
    assert_eq!(vein["role"], "vein");
    let area = vein["area_mm2"].as_f64().unwrap();
    assert!(area > 60.0 && area < 150.0, "{area}");
    // The vein's centre is dark; the tissue 8 mm beside it is not.
    let c = vein["centre_px"].as_array().unwrap();
    let (cx, cy) = (c[0].as_f64().unwrap() as u32, c[1].as_f64().unwrap() as u32);
    let mean = |x0: u32, y0: u32| {
        let mut s = 0.0;
        for y in y0 - 2..=y0 + 2 {
            for x in x0 - 2..=x0 + 2 {
                s += f64::from(img.get_pixel(x, y).0[0]);
            }
        }
        s / 25.0
    };
    let lumen = mean(cx, cy);
    let off = (8.0 / mm) as u32;
    // Beside it towards the image's middle (the vein may be near either edge).
    let beside = mean(if cx < 128 { cx + off } else { cx - off }, cy);
    assert!(lumen < 0.5 * beside, "lumen {lumen}, beside {beside}");

    // The probe pressed 8 mm: the vein's section shrinks below 70 %.
    let (p, _) = run(
        dir.path(),
        "pressed.png",
        &["--probe", "insertion_site", "--press-mm", "8"],
    );
    let pressed = structure(&p, "subclavian_vein").map_or(0.0, |s| s["area_mm2"].as_f64().unwrap());
    assert!(pressed <= 0.7 * area, "{area} -> {pressed}");
    assert!(p["probe_force_n"].as_f64().unwrap() > 5.0);

    // An in-plane needle through to the vein: its tip is in the image and bright.
    let (n, img) = run(
        dir.path(),
        "needle.png",
        &[
            "--probe",
            "-47.3,4.9,-16.4",
            "--plane",
            "needle",
            "--width-mm",
            "50",
            "--needle",
            "insertion_site:vein_target:43",
        ],
    );
    let tip = n["needle_tip_px"]
        .as_array()
        .expect("the tip is in the image");
    let (tx, ty) = (
        tip[0].as_f64().unwrap() as u32,
        tip[1].as_f64().unwrap() as u32,
    );
    let mut px: Vec<u8> = img.pixels().map(|p| p.0[0]).collect();
    px.sort_unstable();
    let median = f64::from(px[px.len() / 2]);
    let bright = f64::from(img.get_pixel(tx, ty).0[0]);
    assert!(
        bright >= 1.5 * median.max(1.0),
        "tip {bright}, median {median}"
    );
    assert_eq!(n["vein_wall"], "punctured");
}

#[test]
fn bad_input_is_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.png");
    let out = out.to_str().unwrap();
    fails(
        &["ultrasound", "--probe", "nowhere", "--out", out],
        &["--probe 'nowhere'", "landmark", "insertion_site"],
    );
    fails(
        &[
            "ultrasound",
            "--probe",
            "insertion_site",
            "--press-mm",
            "-2",
            "--out",
            out,
        ],
        &["--press-mm -2", "negative"],
    );
    fails(
        &["ultrasound", "--probe", "0,-100,0", "--out", out],
        &["--probe '0,-100,0'", "from the skin"],
    );
    fails(
        &[
            "ultrasound",
            "--probe",
            "insertion_site",
            "--plane",
            "oblique",
            "--out",
            out,
        ],
        &["--plane 'oblique'", "short, long or needle"],
    );
    fails(
        &[
            "ultrasound",
            "--probe",
            "insertion_site",
            "--plane",
            "needle",
            "--out",
            out,
        ],
        &["--needle"],
    );
    fails(
        &[
            "ultrasound",
            "--probe",
            "insertion_site",
            "--needle",
            "insertion_site:vein_target",
            "--out",
            out,
        ],
        &["ENTRY:AIM:DEPTH"],
    );
    fails(
        &[
            "ultrasound",
            "--probe",
            "insertion_site",
            "--out",
            dir.path().join("x.jpg").to_str().unwrap(),
        ],
        &["--out"],
    );
    assert!(!dir.path().join("x.png").exists());
}
