//! Frame times on the built-in phantom (release): `cargo run -p clem-ultrasound --release --example timing`.

use clem_anatomy::builtin_scene;
use clem_scene::landmark;
use clem_ultrasound::{UltrasoundScene, bench_frames};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let scene = builtin_scene()?;
    let us = UltrasoundScene::new(&scene)?;
    let site = scene
        .landmark(landmark::INSERTION_SITE)
        .ok_or("no insertion site")?;
    for size in [256, 512] {
        let ms = bench_frames(&us, site, size, 30)?;
        println!("{size}x{size}: median {ms:.2} ms");
    }
    Ok(())
}
