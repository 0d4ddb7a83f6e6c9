//! Synthetic scenes and pixel helpers shared by the pixel tests.
#![allow(clippy::unwrap_used, clippy::expect_used, dead_code)]

use clem_geom::TriMesh;
use clem_render::primitives::{needle_mesh, uv_sphere_mesh};
use clem_render::{OffscreenRenderer, image::RgbaImage};
use glam::{DMat4, DVec3};

/// Skin colour (sRGB).
pub const SKIN: [f32; 3] = [0.92, 0.74, 0.64];
/// Vessel colour (sRGB): clearly blue.
pub const VEIN: [f32; 3] = [0.15, 0.25, 0.9];
/// Background colour (sRGB): black, so that anaglyph channels separate cleanly.
pub const BLACK: [f32; 3] = [0.0, 0.0, 0.0];

/// A headless renderer; fails the test with the renderer's one-line reason when there is no adapter.
pub fn renderer() -> OffscreenRenderer {
    match OffscreenRenderer::new() {
        Ok(r) => {
            eprintln!("rendering on {}", r.adapter_summary());
            r
        }
        Err(e) => panic!("cannot render offscreen: {e}"),
    }
}

/// The "skin": a sphere of radius 60 mm about the origin.
pub fn skin_sphere() -> TriMesh {
    uv_sphere_mesh(DVec3::ZERO, 60.0, 48, 96).unwrap()
}

/// A closed cylinder (the "vessel") along x through `centre`.
pub fn vessel(centre: DVec3, radius_mm: f64, length_mm: f64) -> TriMesh {
    vessel_with_sides(centre, radius_mm, length_mm, 32)
}

/// [`vessel`] with `sides` sides.
pub fn vessel_with_sides(centre: DVec3, radius_mm: f64, length_mm: f64, sides: u32) -> TriMesh {
    let m = needle_mesh(radius_mm, sides);
    let x = DMat4::from_translation(centre - DVec3::new(0.5 * length_mm, 0.0, 0.0))
        * DMat4::from_rotation_y(std::f64::consts::FRAC_PI_2)
        * DMat4::from_scale(DVec3::new(1.0, 1.0, length_mm));
    let p = m
        .positions()
        .iter()
        .map(|&p| x.transform_point3(p))
        .collect();
    TriMesh::new(p, m.triangles().to_vec()).unwrap()
}

/// RGB of pixel (x, y) as 0..255 integers.
pub fn rgb(img: &RgbaImage, x: u32, y: u32) -> [i32; 3] {
    let p = img.get_pixel(x, y).0;
    [i32::from(p[0]), i32::from(p[1]), i32::from(p[2])]
}

/// Blue clearly dominates red: the vessel, not the skin.
pub fn is_blue(c: [i32; 3]) -> bool {
    c[2] > c[0] + 40
}

/// Red dominates blue: skin-like.
pub fn is_skin(c: [i32; 3]) -> bool {
    c[0] > c[2] + 30
}

/// Largest per-channel difference between two images.
pub fn max_diff(a: &RgbaImage, b: &RgbaImage) -> i32 {
    a.pixels()
        .zip(b.pixels())
        .flat_map(|(p, q)| (0..3).map(move |k| (i32::from(p.0[k]) - i32::from(q.0[k])).abs()))
        .max()
        .unwrap_or(0)
}

/// Saves an image under the target's tmp dir for inspection, returning its path.
pub fn keep(img: &RgbaImage, name: &str) -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("clem-render");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.png"));
    clem_render::save_png(img, &path).unwrap();
    path
}
