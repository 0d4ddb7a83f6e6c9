//! Pixel tests of the stereo modes: anaglyph parallax against the rig geometry, real scale, side-by-side and top-bottom layouts.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use clem_render::image::RgbaImage;
use clem_render::primitives::sphere_mesh;
use clem_render::{Camera, FrameDesc, Material, StereoMode, StereoRig};
use common::*;
use glam::DMat4;

/// The physical set-up of these tests: a 400 × 300 mm picture viewed from 600 mm, 64 mm IPD.
const RIG: StereoRig = StereoRig {
    screen_width_mm: 400.0,
    screen_height_mm: 300.0,
    viewing_distance_mm: 600.0,
    eye_separation_mm: 64.0,
};
const W: u32 = 800;
const H: u32 = 600;

/// Expected on-screen parallax in px of a point `d` mm behind the screen, from similar
/// triangles (independent of the renderer's code): the rays from the two eyes, `e` apart at
/// distance `D` from the screen, to a point at `D + d` cross the screen `e·d/(D + d)` apart.
fn expected_parallax_px(d: f64, px_per_mm: f64) -> f64 {
    RIG.eye_separation_mm * d / (RIG.viewing_distance_mm + d) * px_per_mm
}

/// Centroid `(x, y)` and count of the pixels where channel `k` exceeds 60, within the rectangle.
fn centroid(img: &RgbaImage, k: usize, x0: u32, y0: u32, x1: u32, y1: u32) -> (f64, f64, usize) {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
    for y in y0..y1 {
        for x in x0..x1 {
            if img.get_pixel(x, y).0[k] > 60 {
                sx += f64::from(x) + 0.5;
                sy += f64::from(y) + 0.5;
                n += 1;
            }
        }
    }
    assert!(n > 0, "nothing drawn in channel {k}");
    (sx / n as f64, sy / n as f64, n)
}

/// A white ball of `radius_mm` at `depth_mm` behind the screen plane (the camera target at
/// the origin, viewing along +y), on black.
fn ball_scene(depth_mm: f64, radius_mm: f64) -> (clem_render::OffscreenRenderer, FrameDesc) {
    let mut r = renderer();
    let h = r
        .add_mesh(
            &sphere_mesh(radius_mm, 4),
            Material::opaque([1.0, 1.0, 1.0]),
        )
        .unwrap();
    let camera = Camera::default();
    r.set_transform(h, DMat4::from_translation(depth_mm * camera.forward()))
        .unwrap();
    let mut desc = FrameDesc::new(W, H, camera);
    desc.rig = Some(RIG);
    desc.background_srgb = BLACK;
    (r, desc)
}

#[test]
fn anaglyph_channels_are_shifted_by_the_rig_parallax() {
    let px_per_mm = f64::from(W) / RIG.screen_width_mm;
    for depth in [-150.0, 0.0, 200.0] {
        let (mut r, mut desc) = ball_scene(depth, 6.0);
        desc.stereo = StereoMode::Anaglyph;
        let img = r.render_image(&desc).unwrap();
        eprintln!("{}", keep(&img, &format!("anaglyph_{depth}")).display());
        let (lx, ly, _) = centroid(&img, 0, 0, 0, W, H);
        let (rx, ry, _) = centroid(&img, 1, 0, 0, W, H);
        let expected = expected_parallax_px(depth, px_per_mm);
        let shift = rx - lx;
        eprintln!("depth {depth} mm: parallax {shift:.2} px, expected {expected:.2} px");
        assert!(
            (shift - expected).abs() < 1.5,
            "depth {depth} mm: cyan - red = {shift:.2} px, expected {expected:.2} px"
        );
        // Each eye's image is displaced by half the parallax about the screen centre.
        let c = f64::from(W) / 2.0;
        assert!((lx - (c - expected / 2.0)).abs() < 1.5, "red at {lx:.2}");
        assert!((rx - (c + expected / 2.0)).abs() < 1.5, "cyan at {rx:.2}");
        assert!(
            (ly - ry).abs() < 0.5,
            "no vertical parallax: {ly:.2} vs {ry:.2}"
        );
        // Blue follows green (both from the right eye).
        let (bx, _, _) = centroid(&img, 2, 0, 0, W, H);
        assert!((bx - rx).abs() < 0.5);
    }
}

#[test]
fn an_object_at_the_screen_plane_is_drawn_at_real_scale() {
    let (mut r, desc) = ball_scene(0.0, 20.0);
    let img = r.render_image(&desc).unwrap();
    let row = H / 2;
    let lit: Vec<u32> = (0..W)
        .filter(|&x| img.get_pixel(x, row).0[..3].iter().any(|&v| v > 20))
        .collect();
    let width_px = f64::from(lit.last().unwrap() - lit.first().unwrap() + 1);
    // 40 mm at 2 px/mm (the silhouette of a sphere at 600 mm is 0.06 % wider than its diameter).
    assert!(
        (width_px - 80.0).abs() <= 2.0,
        "40 mm ball spans {width_px} px"
    );
}

#[test]
fn side_by_side_and_top_bottom_put_each_eye_in_its_half() {
    let depth = 200.0;
    let (mut r, mut desc) = ball_scene(depth, 6.0);

    desc.stereo = StereoMode::SideBySide;
    let img = r.render_image(&desc).unwrap();
    eprintln!("{}", keep(&img, "side_by_side").display());
    // Each eye image is 400 px wide for the 400 mm screen: 1 px/mm horizontally.
    let half = expected_parallax_px(depth, 1.0) / 2.0;
    let (lx, ly, _) = centroid(&img, 0, 0, 0, W / 2, H);
    let (rx, ry, _) = centroid(&img, 0, W / 2, 0, W, H);
    assert!((lx - (200.0 - half)).abs() < 1.5, "left eye at {lx:.2}");
    assert!((rx - (600.0 + half)).abs() < 1.5, "right eye at {rx:.2}");
    assert!((ly - 300.0).abs() < 1.0 && (ry - 300.0).abs() < 1.0);

    desc.stereo = StereoMode::TopBottom;
    let img = r.render_image(&desc).unwrap();
    eprintln!("{}", keep(&img, "top_bottom").display());
    // Each eye image is 800 px wide: 2 px/mm; left eye on top.
    let half = expected_parallax_px(depth, 2.0) / 2.0;
    let (tx, ty, _) = centroid(&img, 0, 0, 0, W, H / 2);
    let (bx, by, _) = centroid(&img, 0, 0, H / 2, W, H);
    assert!(
        (tx - (400.0 - half)).abs() < 1.5,
        "left eye (top) at {tx:.2}"
    );
    assert!(
        (bx - (400.0 + half)).abs() < 1.5,
        "right eye (bottom) at {bx:.2}"
    );
    assert!((ty - 150.0).abs() < 1.0 && (by - 450.0).abs() < 1.0);
}

#[test]
fn mono_without_a_rig_matches_the_camera_field_of_view() {
    // A 40 mm ball at 600 mm with a 30 degree vertical field of view on a 600 px high image:
    // half height at the target is 600 tan(15 deg) = 160.8 mm, so 40 mm spans 40 / 321.5 * 600 px.
    let (mut r, mut desc) = ball_scene(0.0, 20.0);
    desc.rig = None;
    let img = r.render_image(&desc).unwrap();
    let col = W / 2;
    let lit: Vec<u32> = (0..H)
        .filter(|&y| img.get_pixel(col, y).0[..3].iter().any(|&v| v > 20))
        .collect();
    let height_px = f64::from(lit.last().unwrap() - lit.first().unwrap() + 1);
    let expected = 40.0 / (2.0 * 600.0 * 15f64.to_radians().tan()) * f64::from(H);
    assert!(
        (height_px - expected).abs() <= 2.0,
        "{height_px} px vs {expected:.1}"
    );
}
