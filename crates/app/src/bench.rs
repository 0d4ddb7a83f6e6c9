//! The trainer's drawing figures: a frame at full and at light detail, the deform-and-upload
//! path of a moving contact, the whole per-frame CPU path; and a busy render thread to run
//! beside the servo's figures. `clem bench` runs these and prints what they return.

use crate::{FrameCostOptions, measure_frame_cost, view3d};
use anyhow::{Context, Result};
use clem_geom::timing::{BenchSize, median};
use clem_geom::{DVec3, RayCaster, TriMesh};
use clem_model::Deformer;
use clem_render::{
    Camera, FrameDesc, Material, OffscreenRenderer, Quality, QualityChoice, SkinUploader,
    ViewPreset,
};
use clem_scene::{Scene, Tissue, TissueRole};
use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// The frame size of every figure here, px.
pub const FRAME_PX: (u32, u32) = (1280, 720);

/// A frame at [`FRAME_PX`] offscreen (the skin opaque) at full detail (4× MSAA) and at light
/// detail ([`Quality::Light`]), and the per-frame CPU work of a moving contact: the C-LEM
/// deformation of the skin and the upload of the moved vertices.
#[derive(Debug, Default, Serialize)]
pub struct RenderFigures {
    /// Triangles drawn at full detail.
    pub triangles: usize,
    /// The adapter (name, driver, CPU or GPU).
    pub adapter: String,
    /// Median frame time (encode + GPU) at full detail, ms.
    pub frame_ms: f64,
    /// The frame rate it gives.
    pub fps: f64,
    /// The same at light detail (no MSAA, the tissues under the skin decimated), ms.
    pub light_frame_ms: f64,
    /// Its frame rate.
    pub light_fps: f64,
    /// Triangles drawn at light detail.
    pub light_triangles: usize,
    /// Median CPU time of deform + normals + upload of the moved vertices, µs (`None` when
    /// the scene has no skin).
    pub deform_upload_us: Option<f64>,
    /// The trainer's whole per-frame CPU path (deform, upload, UI).
    pub frame_cost: serde_json::Value,
    /// Its median, µs.
    pub cpu_frame_us: f64,
}

/// A skin-like sheet facing the front camera: 708 × 708 vertices at 0.2 mm make 1 000 000
/// triangles.
///
/// # Errors
/// Never in practice (the grid is valid); typed for the mesh constructors.
pub fn million_triangle_scene() -> Result<Scene> {
    let grid = TriMesh::planar_grid(708, 708, 0.2)?;
    // Stand it up facing anterior (−y), with a gentle curve so it is lit like a chest.
    let positions = grid
        .positions()
        .iter()
        .map(|p| DVec3::new(p.x, 0.002 * (p.x - 70.0).powi(2), p.y))
        .collect();
    Ok(Scene {
        name: "1M triangles".to_owned(),
        tissues: vec![Tissue::new(
            "skin",
            TissueRole::Skin,
            grid.with_positions(positions)?,
        )],
        landmarks: vec![("insertion_site".to_owned(), DVec3::new(70.0, 0.0, 70.0))],
    })
}

/// The front view of `scene` at [`FRAME_PX`].
fn front_view(scene: &Scene) -> Result<FrameDesc> {
    let (lo, hi) = scene.bounds().context("empty scene")?;
    let (w, h) = FRAME_PX;
    Ok(FrameDesc::new(
        w,
        h,
        Camera::preset(ViewPreset::Front, lo, hi, f64::from(w) / f64::from(h)),
    ))
}

/// Median frame time of `scene` at one quality, ms, with the triangles drawn; returns the
/// renderer and the skin's handle and tissue for the deform-and-upload figure.
fn time_frames<'s>(
    scene: &'s Scene,
    choice: QualityChoice,
    reps: usize,
    f: &mut RenderFigures,
) -> Result<(
    OffscreenRenderer,
    Option<(clem_render::MeshHandle, &'s Tissue)>,
)> {
    let desc = front_view(scene)?;
    let (mut gpu, quality) = OffscreenRenderer::with_quality(choice)?;
    f.adapter = gpu.adapter_summary();
    let mut skin = None;
    let mut triangles = 0;
    for t in &scene.tissues {
        let is_skin = t.role == TissueRole::Skin;
        let mesh = view3d::display_mesh(&t.mesh, is_skin, quality)?;
        let h = gpu.add_mesh(&mesh, Material::opaque(t.colour).with_opacity(t.opacity))?;
        triangles += mesh.triangle_count();
        if is_skin && skin.is_none() {
            skin = Some((h, t));
        }
    }
    gpu.render_image(&desc)?;
    let frames: Vec<f64> = (0..reps)
        .map(|_| {
            gpu.render_timed(&desc)
                .map(|t| t.total().as_secs_f64() * 1e3)
        })
        .collect::<std::result::Result<_, _>>()?;
    let frame_ms = median(frames).context("no frame timed")?;
    if quality == Quality::Full {
        f.triangles = triangles;
        f.frame_ms = frame_ms;
        f.fps = 1e3 / frame_ms;
    } else {
        f.light_triangles = triangles;
        f.light_frame_ms = frame_ms;
        f.light_fps = 1e3 / frame_ms;
    }
    Ok((gpu, skin))
}

/// Renders `scene` at both qualities, times a moving contact's deform and upload on the
/// full-detail renderer, and measures the trainer's per-frame CPU path.
///
/// # Errors
/// When no adapter opens, the scene is empty, or a mesh cannot be uploaded.
pub fn render_figures(scene: &Scene, size: BenchSize) -> Result<RenderFigures> {
    let mut f = RenderFigures::default();
    let reps = size.pick(1, 3, 7);
    // Light first, so the full renderer is the one left for the deform-and-upload figure.
    time_frames(scene, QualityChoice::Light, reps, &mut f)?;
    let (mut gpu, skin) = time_frames(scene, QualityChoice::Full, reps, &mut f)?;
    if let Some((handle, tissue)) = skin {
        let (lo, hi) = scene.bounds().context("empty scene")?;
        let mechanics = clem_sim::SkinMechanics::shipped()?;
        let mut uploader = SkinUploader::new(&tissue.mesh);
        let mut moved = Vec::new();
        let mut deformer = Deformer::new(
            Arc::clone(tissue.mesh.shared_positions()),
            mechanics.finger.profile,
        )?;
        let centre = (lo + hi) / 2.0;
        let caster = RayCaster::new(&tissue.mesh)?;
        let mut times = Vec::new();
        for k in 0..60 {
            let probe = centre + DVec3::new(10.0 * (f64::from(k) * 0.1).sin(), -500.0, 0.0);
            let Some(near) = caster.nearest_point(probe, 1e4) else {
                continue;
            };
            let t = Instant::now();
            moved.clear();
            moved.extend_from_slice(deformer.apply(near.point, near.point + DVec3::Y * 5.0));
            uploader.upload(&mut gpu, handle, deformer.positions(), &moved)?;
            times.push(t.elapsed().as_secs_f64() * 1e6);
        }
        f.deform_upload_us = median(times);
    }
    let cost = measure_frame_cost(
        scene,
        &FrameCostOptions {
            frames: size.pick(4, 30, 120),
            render_size: None,
            ..FrameCostOptions::default()
        },
    )?;
    f.cpu_frame_us = cost.cpu_total.p50_us;
    f.frame_cost = cost.to_json();
    Ok(f)
}

/// A frame thread that never sleeps: `scene` rendered offscreen at [`FRAME_PX`] over and over
/// (Mesa's llvmpipe rasterises on every core), until dropped.
pub struct BusyRenderer {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl BusyRenderer {
    /// Starts rendering `scene` on a thread of its own (it stops at once, quietly, when no
    /// adapter opens).
    pub fn start(scene: &Scene) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let scene = scene.clone();
        let thread = {
            let stop = Arc::clone(&stop);
            std::thread::spawn(move || {
                let Ok(desc) = front_view(&scene) else {
                    return;
                };
                let Ok(mut gpu) = OffscreenRenderer::new() else {
                    return;
                };
                for t in &scene.tissues {
                    let m = Material::opaque(t.colour).with_opacity(t.opacity);
                    if gpu.add_mesh(&t.mesh, m).is_err() {
                        return;
                    }
                }
                while !stop.load(Ordering::Relaxed) {
                    if gpu.render_timed(&desc).is_err() {
                        return;
                    }
                }
            })
        };
        Self {
            stop,
            thread: Some(thread),
        }
    }
}

impl Drop for BusyRenderer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
