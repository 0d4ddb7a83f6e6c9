//! Prints the trainer's per-frame CPU cost on the built-in phantom and on a scene whose skin
//! has about a million triangles: `cargo run --release -p clem-app --example frame_cost --
//! [FRAMES] [--render]`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clem_app::scene_cache::{builtin_scene, default_cache_root};
use clem_app::{FrameCost, FrameCostOptions, measure_frame_cost};
use clem_render::primitives::uv_sphere_mesh;
use clem_scene::{Scene, Tissue, TissueRole};

fn print(name: &str, c: &FrameCost) {
    println!(
        "{name}: {} skin vertices, {} triangles; per frame the deformation moves {:.0} vertices, \
         {:.0} uploaded in {:.0} runs",
        c.skin_vertices,
        c.scene_triangles,
        c.moved_vertices_mean,
        c.uploaded_vertices_mean,
        c.upload_runs_mean
    );
    println!(
        "  deform p50 {:.0} µs (p99 {:.0}), upload p50 {:.0} µs (p99 {:.0}), UI p50 {:.0} µs (p99 {:.0})",
        c.deform.p50_us,
        c.deform.p99_us,
        c.upload.p50_us,
        c.upload.p99_us,
        c.ui.p50_us,
        c.ui.p99_us
    );
    println!(
        "  CPU total p50 {:.0} µs (p99 {:.0}) → {:.0} frames/s from the CPU path",
        c.cpu_total.p50_us,
        c.cpu_total.p99_us,
        c.cpu_fps()
    );
    if let (Some(r), Some((w, h))) = (c.render, c.render_size) {
        println!(
            "  drawing {w}x{h}: p50 {:.1} ms → {:.1} frames/s with the CPU path ({})",
            r.p50_us / 1e3,
            c.fps_with_render().unwrap_or(0.0),
            c.adapter
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let frames = args
        .iter()
        .find_map(|a| a.parse::<usize>().ok())
        .unwrap_or(240);
    let render = args.iter().any(|a| a == "--render");
    let options = FrameCostOptions {
        frames,
        render_size: render.then_some((1280, 720)),
        ..FrameCostOptions::default()
    };
    let (phantom, _) = builtin_scene(default_cache_root().as_deref()).unwrap();
    print("phantom", &measure_frame_cost(&phantom, &options).unwrap());
    // The phantom with its skin replaced by a 1M-triangle sphere through the same region.
    let (lo, hi) = phantom.bounds().unwrap();
    let centre = 0.5 * (lo + hi);
    let radius = 0.5 * (hi.y - lo.y);
    let skin = uv_sphere_mesh(centre, radius, 708, 708).unwrap();
    let mut big = Scene {
        name: "1M".to_owned(),
        tissues: vec![Tissue::new("skin", TissueRole::Skin, skin)],
        landmarks: Vec::new(),
    };
    big.tissues.extend(
        phantom
            .tissues
            .iter()
            .filter(|t| t.role != TissueRole::Skin)
            .cloned(),
    );
    print(
        "1M-triangle skin",
        &measure_frame_cost(&big, &options).unwrap(),
    );
}
