//! `clem render` on the built-in phantom, checked on the pixels: opaque skin fills the body,
//! transparent skin shows the vessels, anaglyph channels carry opposite parallax, and a contact
//! changes pixels only around itself.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use common::{clem, fails};
use image::RgbaImage;

const SIZE: &str = "640x360";

fn render(dir: &std::path::Path, name: &str, extra: &[&str]) -> RgbaImage {
    let out = dir.join(name);
    let mut args = vec!["render", "--out", out.to_str().unwrap(), "--size", SIZE];
    args.extend_from_slice(extra);
    let r = clem(&args);
    assert_eq!(r.code, 0, "{}", r.stderr);
    image::open(&out).unwrap().to_rgba8()
}

fn is_skin(p: &image::Rgba<u8>) -> bool {
    let [r, g, b, _] = p.0.map(i32::from);
    r > 110 && r > g && g > b && r - b > 30
}
/// Blue, or the purple of blue seen through the skin-coloured layers over it.
fn is_vein(p: &image::Rgba<u8>) -> bool {
    let [r, g, b, _] = p.0.map(i32::from);
    b > g + 15 && b + 10 >= r
}
fn is_artery(p: &image::Rgba<u8>) -> bool {
    let [r, g, b, _] = p.0.map(i32::from);
    r > 120 && r > g + 50 && r > b + 50 && (g - b).abs() < 40
}
fn count(img: &RgbaImage, f: impl Fn(&image::Rgba<u8>) -> bool) -> usize {
    img.pixels().filter(|p| f(p)).count()
}

#[test]
fn opaque_skin_fills_the_body_and_transparent_skin_shows_the_vessels() {
    let dir = tempfile::tempdir().unwrap();
    let opaque = render(dir.path(), "opaque.png", &[]);
    let (w, h) = opaque.dimensions();
    // The body fills the middle of the frame: there, everything is skin.
    let (mut skin, mut total) = (0, 0);
    for y in h * 3 / 10..h * 7 / 10 {
        for x in w * 4 / 10..w * 6 / 10 {
            total += 1;
            skin += usize::from(is_skin(opaque.get_pixel(x, y)));
        }
    }
    assert!(skin * 100 >= total * 98, "{skin} of {total} skin pixels");
    assert_eq!(count(&opaque, is_vein), 0);
    assert_eq!(count(&opaque, is_artery), 0);
    let clear = render(dir.path(), "clear.png", &["--skin-opacity", "0.3"]);
    let (vein, artery) = (count(&clear, is_vein), count(&clear, is_artery));
    assert!(vein > 800, "{vein} vein pixels");
    assert!(artery > 100, "{artery} artery pixels");
}

/// The first column from the left in row `y` where channel `c` rises above the background.
fn left_edge(img: &RgbaImage, y: u32, c: usize) -> u32 {
    let bg = img.get_pixel(0, y).0[c];
    (0..img.width())
        .find(|&x| img.get_pixel(x, y).0[c] > bg.saturating_add(40))
        .unwrap()
}

#[test]
fn anaglyph_channels_carry_opposite_parallax() {
    let dir = tempfile::tempdir().unwrap();
    let mono = render(dir.path(), "mono.png", &[]);
    let ana = render(dir.path(), "ana.png", &["--stereo", "anaglyph"]);
    let y = mono.height() / 2;
    let m = left_edge(&mono, y, 0) as i64;
    let red = left_edge(&ana, y, 0) as i64;
    let cyan = left_edge(&ana, y, 1) as i64;
    // The skin is in front of the screen plane (the scene's centre): crossed parallax, the
    // left eye's (red) image lies to the right of the right eye's (cyan), the mono image
    // between them.
    assert!(red > cyan, "red {red}, cyan {cyan}");
    assert!(
        red - cyan >= 2 && red - cyan < 60,
        "parallax {} px",
        red - cyan
    );
    assert!(
        (m - (red + cyan) / 2).abs() <= 2,
        "mono {m}, red {red}, cyan {cyan}"
    );
}

#[test]
fn a_contact_changes_pixels_only_around_itself() {
    let dir = tempfile::tempdir().unwrap();
    let view = ["--view", "oblique"];
    let rest = render(dir.path(), "rest.png", &view);
    let pressed = render(
        dir.path(),
        "pressed.png",
        &[
            "--view",
            "oblique",
            "--contact=-64.7,4.9,-18",
            "--depth",
            "8",
        ],
    );
    let changed: Vec<(f64, f64)> = rest
        .enumerate_pixels()
        .filter(|(x, y, p)| {
            let q = pressed.get_pixel(*x, *y);
            p.0.iter().zip(q.0).any(|(a, b)| a.abs_diff(b) > 12)
        })
        .map(|(x, y, _)| (f64::from(x), f64::from(y)))
        .collect();
    assert!(changed.len() > 100, "{} pixels changed", changed.len());
    let n = changed.len() as f64;
    let (cx, cy) = changed
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let far = changed
        .iter()
        .map(|(x, y)| ((x - cx).powi(2) + (y - cy).powi(2)).sqrt())
        .fold(0.0, f64::max);
    // The finger's dent reaches 20 mm; the body (160 mm wide) spans about 300 px here.
    assert!(far < 60.0, "a pixel {far:.0} px from the dent changed");
}

/// Light detail (no MSAA, no back faces of opaque meshes, the tissues under the skin
/// decimated) draws the same picture as full detail but for the edges: the same vessels
/// through the skin at 0.3, and few pixels far from their full-detail colour.
#[test]
fn light_detail_draws_the_full_detail_picture() {
    let dir = tempfile::tempdir().unwrap();
    let see_through = ["--skin-opacity", "0.3", "--view", "oblique"];
    let full = render(
        dir.path(),
        "full.png",
        &[&see_through[..], &["--quality", "full"]].concat(),
    );
    let light = render(
        dir.path(),
        "light.png",
        &[&see_through[..], &["--quality", "light"]].concat(),
    );
    let (mut sum, mut far) = (0.0, 0usize);
    for (a, b) in full.pixels().zip(light.pixels()) {
        let d = (0..3)
            .map(|c| (i32::from(a.0[c]) - i32::from(b.0[c])).abs())
            .max()
            .unwrap_or(0);
        sum += f64::from(d);
        far += usize::from(d > 40);
    }
    let n = (full.width() * full.height()) as f64;
    let (mean, far_share) = (sum / n, far as f64 / n);
    println!(
        "light vs full: mean {mean:.2} levels, {:.3} % of pixels off by > 40",
        100.0 * far_share
    );
    assert!(mean < 2.0, "mean difference {mean:.2} levels");
    assert!(
        far_share < 0.01,
        "{:.2} % of pixels off by > 40 levels",
        100.0 * far_share
    );
    for (name, f) in [
        ("vein", is_vein as fn(&image::Rgba<u8>) -> bool),
        ("artery", is_artery),
    ] {
        let (a, b) = (count(&full, f) as f64, count(&light, f) as f64);
        assert!(a > 500.0, "{name}: {a} px at full detail");
        // A vessel is a few pixels across here: MSAA's blended edge pixels alone move its
        // count by several per cent.
        assert!((b - a).abs() < 0.1 * a, "{name}: {b} px light, {a} px full");
    }
    let said = common::json(&clem(&[
        "render",
        "--out",
        dir.path().join("q.png").to_str().unwrap(),
        "--size",
        SIZE,
        "--quality",
        "light",
        "--json",
    ]));
    assert_eq!(said["quality"], "light", "{said}");
}

#[test]
fn bad_render_arguments_are_one_line() {
    fails(
        &["render", "--out", "/tmp/x.png", "--size", "12x9000"],
        &["--size"],
    );
    fails(
        &["render", "--out", "/tmp/x.png", "--stereo", "holo"],
        &["holo"],
    );
    fails(
        &["render", "--out", "/tmp/x.png", "--skin-opacity", "2"],
        &["skin-opacity"],
    );
    fails(
        &["render", "--out", "/tmp/x.png", "--quality", "fast"],
        &["fast", "auto, full or light"],
    );
    fails(
        &["render", "--out", "/no/such/dir/x.png"],
        &["/no/such/dir/x.png"],
    );
}
