//! Pixel tests of opaque and transparent tissue, OIT order independence, coincident surfaces, partial vertex updates, the needle and stylus.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use clem_geom::TriMesh;
use clem_render::primitives::{needle_transform, sphere_mesh};
use clem_render::{
    Camera, Eye, FrameDesc, HeadlessGpu, Material, OffscreenRenderer, RenderError, RendererOptions,
    SkinUploader, headless_gpu, wgpu,
};
use common::*;
use glam::{DMat4, DVec3};

const W: u32 = 320;
const H: u32 = 240;

fn front_desc(r: &OffscreenRenderer) -> FrameDesc {
    let (lo, hi) = r.scene_bounds().unwrap();
    FrameDesc::new(W, H, Camera::front(lo, hi, f64::from(W) / f64::from(H)))
}

/// Pixel position of a world point in the mono frame.
fn px(desc: &FrameDesc, p: DVec3) -> (f64, f64) {
    let q = desc
        .eye_view(Eye::Centre)
        .project_px(p, desc.width, desc.height)
        .unwrap();
    (q.x, q.y)
}

/// Skin sphere (opaque) around a blue vessel; returns the renderer and the skin's handle.
fn skin_and_vessel() -> (OffscreenRenderer, clem_render::MeshHandle) {
    let mut r = renderer();
    let skin = r.add_mesh(&skin_sphere(), Material::opaque(SKIN)).unwrap();
    r.add_mesh(&vessel(DVec3::ZERO, 10.0, 80.0), Material::opaque(VEIN))
        .unwrap();
    (r, skin)
}

#[test]
fn opaque_skin_fills_its_silhouette_and_hides_the_vessel() {
    let (mut r, _) = skin_and_vessel();
    let desc = front_desc(&r);
    let img = r.render_image(&desc).unwrap();
    eprintln!("{}", keep(&img, "opaque_skin").display());
    let (cx, cy) = px(&desc, DVec3::ZERO);
    let radius = px(&desc, DVec3::new(60.0, 0.0, 0.0)).0 - cx;
    assert!(radius > 40.0, "sphere too small on screen: {radius} px");
    let (mut inside, mut skin) = (0, 0);
    for y in 0..H {
        for x in 0..W {
            let c = rgb(&img, x, y);
            assert!(
                !is_blue(c),
                "vessel colour {c:?} at ({x}, {y}) through opaque skin"
            );
            let d = ((f64::from(x) + 0.5 - cx).hypot(f64::from(y) + 0.5 - cy)) / radius;
            if d < 0.95 {
                inside += 1;
                skin += usize::from(is_skin(c));
            }
        }
    }
    assert_eq!(
        skin, inside,
        "every pixel inside the silhouette is skin-coloured"
    );
    // Far outside: the background.
    let bg = rgb(&img, 2, 2);
    assert!(bg.iter().all(|&v| v < 40), "background {bg:?}");
}

#[test]
fn transparent_skin_shows_the_vessel_where_it_projects() {
    let (mut r, skin) = skin_and_vessel();
    r.set_opacity(skin, 0.3).unwrap();
    let desc = front_desc(&r);
    let img = r.render_image(&desc).unwrap();
    eprintln!("{}", keep(&img, "transparent_skin").display());
    // Inside the vessel's projection (shrunk by a margin): blue.
    let (x0, y0) = px(&desc, DVec3::new(-34.0, -10.0, 6.0));
    let (x1, y1) = px(&desc, DVec3::new(34.0, -10.0, -6.0));
    let (mut n, mut blue) = (0, 0);
    for y in y0.ceil() as u32..y1.floor() as u32 {
        for x in x0.ceil() as u32..x1.floor() as u32 {
            n += 1;
            blue += usize::from(is_blue(rgb(&img, x, y)));
        }
    }
    assert!(n > 500, "vessel projection too small: {n} px");
    assert_eq!(blue, n, "vessel colour shows through the 0.3-opaque skin");
    // On the skin well above and below the vessel: skin-coloured, not blue.
    for z in [-35.0, 35.0] {
        let (x, y) = px(&desc, DVec3::new(0.0, -60.0, z));
        let c = rgb(&img, x as u32, y as u32);
        assert!(is_skin(c), "skin at z = {z}: {c:?}");
    }
    // Same as the opaque render away from the sphere.
    assert_eq!(rgb(&img, 2, 2), {
        r.set_opacity(skin, 1.0).unwrap();
        rgb(&r.render_image(&desc).unwrap(), 2, 2)
    });
}

#[test]
fn transparent_draw_order_does_not_change_the_image() {
    let mut r = renderer();
    let skin_m = skin_sphere();
    let vessel_m = vessel(DVec3::new(0.0, -20.0, 0.0), 14.0, 90.0);
    let ball_m = sphere_mesh(25.0, 4);
    let skin_mat = Material::opaque(SKIN).with_opacity(0.4);
    let vessel_mat = Material::opaque(VEIN).with_opacity(0.6);
    let ball_mat = Material::opaque([0.2, 0.8, 0.3]).with_opacity(0.5);
    let order_a = [
        r.add_mesh(&skin_m, skin_mat).unwrap(),
        r.add_mesh(&vessel_m, vessel_mat).unwrap(),
        r.add_mesh(&ball_m, ball_mat).unwrap(),
    ];
    let desc = front_desc(&r);
    let a = r.render_image(&desc).unwrap();
    for h in order_a {
        r.remove_mesh(h).unwrap();
    }
    // Reversed order: the slots are reused back to front.
    r.add_mesh(&ball_m, ball_mat).unwrap();
    r.add_mesh(&vessel_m, vessel_mat).unwrap();
    r.add_mesh(&skin_m, skin_mat).unwrap();
    let b = r.render_image(&desc).unwrap();
    eprintln!(
        "{} {}",
        keep(&a, "oit_order_a").display(),
        keep(&b, "oit_order_b").display()
    );
    let d = max_diff(&a, &b);
    assert!(d <= 2, "draw order changed a pixel by {d}/255");
    // Not trivially equal: the overlapping layers all contribute at the centre.
    let (cx, cy) = px(&desc, DVec3::ZERO);
    let c = rgb(&a, cx as u32, cy as u32);
    assert!(
        c[1] > 60 && c[2] > 60 && c[0] > 40,
        "mixed colour at the centre: {c:?}"
    );
}

/// A flat 120 × 80 mm patch in the x–z plane (y = 0), 1 mm spacing, facing the camera.
fn patch() -> (TriMesh, usize) {
    let nx = 121;
    let grid = TriMesh::planar_grid(nx, 81, 1.0).unwrap();
    let p = grid
        .positions()
        .iter()
        .map(|q| DVec3::new(q.x - 60.0, 0.0, q.y - 40.0))
        .collect();
    (grid.with_positions(p).unwrap(), nx)
}

#[test]
fn uploading_moved_vertices_changes_pixels_only_near_them() {
    let mut r = renderer();
    let (mesh, nx) = patch();
    let h = r.add_mesh(&mesh, Material::opaque(SKIN)).unwrap();
    let desc = front_desc(&r);
    let before = r.render_image(&desc).unwrap();
    // Press 11 vertices of the middle row 6 mm toward the camera.
    let changed = 40 * nx + 55..40 * nx + 66;
    let mut p = mesh.positions().to_vec();
    for q in &mut p[changed.clone()] {
        q.y -= 6.0;
    }
    let moved: Vec<u32> = changed.clone().map(|i| i as u32).collect();
    let mut uploader = SkinUploader::new(&mesh);
    let stats = uploader.upload(&mut r, h, &p, &moved).unwrap();
    // The moved vertices and their one-ring (the rows above and below, the ends beside).
    let uploaded = stats.span.clone();
    assert!(
        uploaded.start < changed.start && uploaded.end > changed.end,
        "{stats:?}"
    );
    assert!(
        stats.vertices < 3 * nx && stats.runs <= 3,
        "uploads only the rows around: {stats:?}"
    );
    let again = uploader.upload(&mut r, h, &p, &[]).unwrap();
    assert_eq!(again.vertices, 0, "nothing moved, nothing uploaded");
    assert!(
        uploader.upload(&mut r, h, &p[1..], &moved).is_err(),
        "wrong vertex count refused"
    );
    let after = r.render_image(&desc).unwrap();
    eprintln!("{}", keep(&after, "update_vertices").display());
    let (cx, cy) = px(&desc, DVec3::ZERO);
    let near_px = px(&desc, DVec3::new(12.0, 0.0, 0.0)).0 - cx;
    let mut changed_px = 0;
    for y in 0..H {
        for x in 0..W {
            let (a, b) = (rgb(&before, x, y), rgb(&after, x, y));
            if (0..3).any(|k| (a[k] - b[k]).abs() > 3) {
                changed_px += 1;
                let d = (f64::from(x) + 0.5 - cx).hypot(f64::from(y) + 0.5 - cy);
                assert!(
                    d < near_px,
                    "pixel ({x}, {y}) changed {d:.1} px from the dent (limit {near_px:.1})"
                );
            }
        }
    }
    assert!(
        changed_px > 30,
        "the dent is visible: {changed_px} px changed"
    );
}

#[test]
fn vertex_updates_and_handles_are_checked() {
    let mut r = renderer();
    let (mesh, _) = patch();
    let h = r.add_mesh(&mesh, Material::default()).unwrap();
    let n = mesh.vertex_count();
    let p = [DVec3::ZERO; 4];
    assert!(matches!(
        r.update_vertices(h, n - 2, &p, &p),
        Err(RenderError::BadVertices(_))
    ));
    assert!(matches!(
        r.update_vertices(h, 0, &p, &p[..3]),
        Err(RenderError::BadVertices(_))
    ));
    assert!(matches!(
        r.update_vertices(h, 0, &[DVec3::NAN], &[DVec3::Z]),
        Err(RenderError::BadVertices(_))
    ));
    assert!(r.update_vertices(h, n - 4, &p, &p).is_ok());
    assert!(matches!(
        r.add_mesh_raw(&p, &p, &[[0, 1, 4]], Material::default()),
        Err(RenderError::BadIndex { vertex: 4, .. })
    ));
    r.remove_mesh(h).unwrap();
    let again = r.add_mesh(&mesh, Material::default()).unwrap();
    assert!(matches!(
        r.set_opacity(h, 0.5),
        Err(RenderError::UnknownMesh(_))
    ));
    assert!(r.set_opacity(again, 0.5).is_ok());
    // An empty mesh is allowed and draws nothing.
    assert!(r.add_mesh_raw(&[], &[], &[], Material::default()).is_ok());
    let desc = FrameDesc::new(0, 10, Camera::default());
    assert!(matches!(
        r.render_image(&desc),
        Err(RenderError::BadSize { .. })
    ));
    let mut bad = FrameDesc::new(10, 10, Camera::default());
    bad.camera.distance_mm = f64::NAN;
    assert!(matches!(
        r.render_image(&bad),
        Err(RenderError::BadParameter { .. })
    ));
}

#[test]
fn needle_and_stylus_tip_are_drawn_where_placed_and_hidden_on_request() {
    let mut r = renderer();
    let tip_mm = DVec3::new(-20.0, 0.0, -10.0);
    let needle = r
        .add_needle(1.0, Material::opaque([0.9, 0.9, 0.9]))
        .unwrap();
    r.set_transform(
        needle,
        needle_transform(tip_mm, DVec3::new(-1.0, 0.0, -1.0), 40.0),
    )
    .unwrap();
    let ball_mm = DVec3::new(25.0, 0.0, 15.0);
    let ball = r
        .add_stylus_tip(4.0, Material::opaque([0.1, 0.9, 0.2]))
        .unwrap();
    r.set_transform(ball, DMat4::from_translation(ball_mm))
        .unwrap();
    let camera = Camera {
        target_mm: DVec3::ZERO,
        distance_mm: 300.0,
        ..Camera::default()
    };
    let mut desc = FrameDesc::new(W, H, camera);
    desc.background_srgb = BLACK;
    let img = r.render_image(&desc).unwrap();
    eprintln!("{}", keep(&img, "needle_and_tip").display());
    let lit = |img: &clem_render::image::RgbaImage, p: DVec3| {
        let (x, y) = px(&desc, p);
        rgb(img, x as u32, y as u32).iter().sum::<i32>() > 60
    };
    let hub = tip_mm + 40.0 * DVec3::new(1.0, 0.0, 1.0).normalize();
    assert!(lit(&img, 0.5 * (tip_mm + hub)), "needle shaft");
    assert!(
        lit(&img, tip_mm + DVec3::new(0.6, 0.0, 0.6)),
        "near the tip"
    );
    assert!(
        !lit(&img, tip_mm - DVec3::new(3.0, 0.0, 3.0)),
        "beyond the tip"
    );
    assert!(lit(&img, ball_mm), "stylus tip");
    assert!(
        !lit(&img, ball_mm + DVec3::new(6.0, 0.0, 0.0)),
        "beside the stylus tip"
    );
    let c = rgb(
        &img,
        px(&desc, ball_mm).0 as u32,
        px(&desc, ball_mm).1 as u32,
    );
    assert!(c[1] > c[0] + 50 && c[1] > c[2] + 50, "green tip: {c:?}");
    r.set_visible(ball, false).unwrap();
    r.set_opacity(needle, 0.0).unwrap();
    let empty = r.render_image(&desc).unwrap();
    assert!(
        empty.pixels().all(|p| p.0[..3] == [0, 0, 0]),
        "hidden meshes draw nothing"
    );
}

#[test]
fn non_srgb_target_single_sampling_and_culling_give_the_same_picture() {
    let gpu: HeadlessGpu = headless_gpu().unwrap_or_else(|e| panic!("{e}"));
    let mut images = Vec::new();
    for (format, msaa_samples) in [
        (wgpu::TextureFormat::Rgba8UnormSrgb, 4),
        (wgpu::TextureFormat::Rgba8Unorm, 4),
        (wgpu::TextureFormat::Rgba8UnormSrgb, 1),
    ] {
        let mut r = OffscreenRenderer::from_gpu(
            &gpu,
            RendererOptions {
                target_format: format,
                msaa_samples,
                cull_back_faces: msaa_samples == 1,
            },
        )
        .unwrap();
        let skin = r.add_mesh(&skin_sphere(), Material::opaque(SKIN)).unwrap();
        r.set_opacity(skin, 0.5).unwrap();
        r.add_mesh(&vessel(DVec3::ZERO, 10.0, 80.0), Material::opaque(VEIN))
            .unwrap();
        images.push(r.render_image(&front_desc(&r)).unwrap());
    }
    let d = max_diff(&images[0], &images[1]);
    assert!(d <= 1, "sRGB encoding in the shader differs by {d}");
    // Without MSAA only silhouette pixels differ noticeably.
    let differing = images[0]
        .pixels()
        .zip(images[2].pixels())
        .filter(|(p, q)| (0..3).any(|k| p.0[k].abs_diff(q.0[k]) > 8))
        .count();
    assert!(
        differing < (W * H / 50) as usize,
        "{differing} pixels differ without MSAA"
    );
    assert!(
        OffscreenRenderer::from_gpu(
            &gpu,
            RendererOptions {
                target_format: wgpu::TextureFormat::Bgra8Unorm,
                ..RendererOptions::default()
            }
        )
        .is_err()
    );
}

#[test]
fn one_transparent_layer_blends_exactly_like_alpha_over() {
    // Weighted blended OIT is exact for a single layer: C = a·front + (1 − a)·behind, in linear light.
    let mut r = renderer();
    let (flat, _) = patch();
    let back = r
        .add_mesh(&flat, Material::opaque([0.2, 0.45, 0.9]))
        .unwrap();
    let front = r
        .add_mesh(&flat, Material::opaque([0.95, 0.6, 0.3]))
        .unwrap();
    r.set_transform(front, DMat4::from_translation(DVec3::new(10.0, -20.0, 5.0)))
        .unwrap();
    let mut desc = front_desc(&r);
    desc.camera.zoom(0.6);
    r.set_visible(back, false).unwrap();
    let only_front = r.render_image(&desc).unwrap();
    r.set_visible(back, true).unwrap();
    r.set_visible(front, false).unwrap();
    let only_back = r.render_image(&desc).unwrap();
    r.set_visible(front, true).unwrap();
    r.set_opacity(front, 0.35).unwrap();
    let both = r.render_image(&desc).unwrap();
    eprintln!("{}", keep(&both, "one_layer").display());
    let lin = |v: i32| clem_render::srgb_to_linear(v as f32 / 255.0);
    let (cx, cy) = px(&desc, DVec3::new(10.0, -20.0, 5.0));
    let mut checked = 0;
    for y in (cy as u32 - 30)..(cy as u32 + 30) {
        for x in (cx as u32 - 30)..(cx as u32 + 30) {
            let (f, b, got) = (
                rgb(&only_front, x, y),
                rgb(&only_back, x, y),
                rgb(&both, x, y),
            );
            for k in 0..3 {
                let want = 0.35 * lin(f[k]) + 0.65 * lin(b[k]);
                let want = clem_render::linear_to_srgb(want) * 255.0;
                assert!(
                    (want - got[k] as f32).abs() <= 2.5,
                    "({x}, {y}) channel {k}: {} vs {want:.1}",
                    got[k]
                );
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 3600);
}

#[test]
fn a_transparent_surface_lying_on_an_opaque_one_leaves_it_clean() {
    // A transparent tissue that wraps an opaque one (the muscle round a rib or a vessel) has a
    // surface on the opaque one's, tessellated differently. Without the transparent pass's
    // depth bias its fragments pass or fail the depth test by rounding and blot the opaque
    // surface with the transparent tissue's colour.
    let mut r = renderer();
    r.add_mesh(
        &vessel_with_sides(DVec3::ZERO, 10.0, 80.0, 96),
        Material::opaque(VEIN),
    )
    .unwrap();
    let muscle = Material::opaque([0.7, 0.25, 0.22]).with_opacity(0.4);
    // 101 sides on the same radius: within 0.005 mm of the vessel's 96-sided surface, either side.
    let coincident = r
        .add_mesh(&vessel_with_sides(DVec3::ZERO, 10.0, 80.0, 101), muscle)
        .unwrap();
    // 1 mm in front of the vessel: drawn over it.
    let outside = r
        .add_mesh(&vessel_with_sides(DVec3::ZERO, 11.0, 80.0, 101), muscle)
        .unwrap();
    let mut desc = front_desc(&r);
    desc.camera.zoom(0.7);
    r.set_visible(coincident, false).unwrap();
    r.set_visible(outside, false).unwrap();
    let bare = r.render_image(&desc).unwrap();
    r.set_visible(coincident, true).unwrap();
    let wrapped = r.render_image(&desc).unwrap();
    r.set_visible(coincident, false).unwrap();
    r.set_visible(outside, true).unwrap();
    let covered = r.render_image(&desc).unwrap();
    eprintln!("{}", keep(&wrapped, "coincident").display());
    let (mut vessel_px, mut blotted, mut tinted) = (0, 0, 0);
    for y in 0..H {
        for x in 0..W {
            let b = rgb(&bare, x, y);
            if !is_blue(b) {
                continue;
            }
            vessel_px += 1;
            let diff = |img| {
                let c = rgb(img, x, y);
                (0..3).map(|k| (c[k] - b[k]).abs()).max().unwrap()
            };
            if diff(&wrapped) > 2 {
                blotted += 1;
            }
            if diff(&covered) > 20 {
                tinted += 1;
            }
        }
    }
    assert!(vessel_px > 5000, "only {vessel_px} vessel pixels");
    assert_eq!(blotted, 0, "{blotted} of {vessel_px} vessel pixels changed");
    assert!(
        tinted * 100 >= vessel_px * 95,
        "the muscle 1 mm in front tints only {tinted} of {vessel_px} pixels"
    );
}
