//! The trainer's per-frame CPU cost without a window, for `clem bench`: the same runtime and
//! per-frame path as the window — a [`LiveSession`] whose servo runs the session on a virtual
//! device, its frame (the skin deformed for the snapshot's contact, the moved vertices), the
//! upload of the moved vertices with their normals (`clem_render::SkinUploader` on an offscreen
//! renderer), and a headless egui pass of the side panel (layout and tessellation) — over a
//! synthetic palpation that moves around the insertion site.

use crate::loading::prepare;
use crate::panels::{self, PanelState, Readout, TissueToggle};
use crate::view3d::{add_scene, apply_frame, frame_desc, home_camera};
use anyhow::Result;
use clem_haptics::{BUTTON_2, VirtualClock, VirtualDevice, VirtualDeviceConfig, VirtualTarget};
use clem_render::{OffscreenRenderer, Quality, QualityChoice, StereoMode};
use clem_scene::Scene;
use clem_sim::needle::orientation_for;
use clem_sim::{LiveClock, LiveOptions, LiveSession, SessionConfig};
use eframe::egui;
use std::time::{Duration, Instant};

/// How the measurement runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameCostOptions {
    /// Frames to measure (after 3 warm-up frames).
    pub frames: usize,
    /// Also draw each frame at this size (`None`: no drawing) and time it to the GPU's finish:
    /// on a machine without a GPU, Mesa's llvmpipe/lavapipe frame rate.
    pub render_size: Option<(u32, u32)>,
    /// The stereo layout drawn.
    pub stereo: StereoMode,
    /// The skin's opacity.
    pub skin_opacity: f32,
    /// The detail drawn with (resolved on the adapter as the trainer does).
    pub quality: QualityChoice,
}

impl Default for FrameCostOptions {
    fn default() -> Self {
        Self {
            frames: 120,
            render_size: None,
            stereo: StereoMode::Mono,
            skin_opacity: 1.0,
            quality: QualityChoice::Auto,
        }
    }
}

/// Summary of per-frame times, µs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Quantiles {
    /// Mean.
    pub mean_us: f64,
    /// Median.
    pub p50_us: f64,
    /// 99th percentile (the largest of fewer than 100 frames).
    pub p99_us: f64,
    /// Largest.
    pub max_us: f64,
}

impl Quantiles {
    /// The summary of these durations.
    pub fn of(times: &[Duration]) -> Self {
        if times.is_empty() {
            return Self::default();
        }
        let mut us: Vec<f64> = times.iter().map(|d| d.as_secs_f64() * 1e6).collect();
        us.sort_by(f64::total_cmp);
        let at = |q: f64| us[((us.len() - 1) as f64 * q).round() as usize];
        Self {
            mean_us: us.iter().sum::<f64>() / us.len() as f64,
            p50_us: at(0.5),
            p99_us: at(0.99),
            max_us: us[us.len() - 1],
        }
    }

    fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "mean_us": self.mean_us,
            "p50_us": self.p50_us,
            "p99_us": self.p99_us,
            "max_us": self.max_us,
        })
    }
}

/// What [`measure_frame_cost`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameCost {
    /// Frames measured.
    pub frames: usize,
    /// Vertices of the skin.
    pub skin_vertices: usize,
    /// Triangles of the whole scene.
    pub scene_triangles: usize,
    /// Mean skin vertices uploaded per frame (moved ones, their neighbours, short gaps).
    pub uploaded_vertices_mean: f64,
    /// Mean separate writes per frame.
    pub upload_runs_mean: f64,
    /// Mean skin vertices the deformation moved per frame (exactly, from the live session).
    pub moved_vertices_mean: f64,
    /// Deforming the skin ([`clem_sim::SkinView::update`]).
    pub deform: Quantiles,
    /// Finding the moved vertices, their normals and upload ([`clem_render::SkinUploader`]),
    /// with the tools' placement.
    pub upload: Quantiles,
    /// The headless egui pass of the side panel (layout + tessellation).
    pub ui: Quantiles,
    /// Deform + upload + UI, per frame.
    pub cpu_total: Quantiles,
    /// Drawing (encode + GPU until finished) at `render_size`, when asked for.
    pub render: Option<Quantiles>,
    /// The size drawn at.
    pub render_size: Option<(u32, u32)>,
    /// The GPU adapter the upload and drawing used.
    pub adapter: String,
    /// The detail drawn with.
    pub quality: Quality,
}

impl FrameCost {
    /// The frame rate the CPU path alone allows (from the median), frames/s.
    pub fn cpu_fps(&self) -> f64 {
        1e6 / self.cpu_total.p50_us.max(1e-3)
    }

    /// The frame rate including drawing (CPU median + render median), frames/s.
    pub fn fps_with_render(&self) -> Option<f64> {
        self.render
            .map(|r| 1e6 / (self.cpu_total.p50_us + r.p50_us).max(1e-3))
    }

    /// As JSON (for `clem bench --json`).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "frames": self.frames,
            "skin_vertices": self.skin_vertices,
            "scene_triangles": self.scene_triangles,
            "uploaded_vertices_mean": self.uploaded_vertices_mean,
            "upload_runs_mean": self.upload_runs_mean,
            "moved_vertices_mean": self.moved_vertices_mean,
            "deform": self.deform.json(),
            "upload": self.upload.json(),
            "ui": self.ui.json(),
            "cpu_total": self.cpu_total.json(),
            "cpu_fps": self.cpu_fps(),
            "render": self.render.map(|r| r.json()),
            "render_size": self.render_size.map(|(w, h)| format!("{w}x{h}")),
            "fps_with_render": self.fps_with_render(),
            "adapter": self.adapter,
            "quality": self.quality.name(),
        })
    }
}

/// Runs the trainer's per-frame CPU path on `scene` (which needs a skin) for
/// `options.frames` frames without a window (the same runtime and per-frame path as the window: a live session on a virtual device, the skin deformed and its moved vertices uploaded, a headless egui pass of the side panel, over a synthetic palpation around the insertion site). Needs a wgpu
/// adapter (Mesa's lavapipe or llvmpipe do).
pub fn measure_frame_cost(scene: &Scene, options: &FrameCostOptions) -> Result<FrameCost> {
    let config = SessionConfig::shipped()?;
    let mut prepared = prepare(scene.clone(), config)?;
    let (mut renderer, quality) = OffscreenRenderer::with_quality(options.quality)?;
    let adapter = renderer.adapter_summary();
    let meshes = add_scene(
        &mut renderer,
        &prepared.scene,
        prepared.skin_index,
        options.skin_opacity,
        quality,
    )?;
    let tissues = TissueToggle::all_visible(&prepared.scene);
    let mut panel = PanelState::new(&prepared.config.skin, tissues);
    let ctx = egui::Context::default();
    let (w, h) = options.render_size.unwrap_or((1280, 720));
    let camera = home_camera(
        &prepared.scene,
        prepared.start_mm,
        f64::from(w) / f64::from(h),
    );
    panel.stereo.mode = options.stereo;
    let desc = frame_desc(w, h, camera, &panel.stereo);

    // The trainer's runtime: a live session on a virtual device whose hand palpates around
    // the start point, on the simulated clock (the servo's ticks are not timed: in the window
    // they run on their own thread).
    let mut live = LiveSession::start(
        &prepared.scene,
        Box::new(synthetic_press(&prepared)),
        prepared.config.clone(),
        LiveOptions {
            clock: LiveClock::Simulated,
            ..LiveOptions::default()
        },
    )?;
    let warmup = 3 + SETTLE_FRAMES;
    let total = options.frames.max(1) + warmup;
    let (mut deform, mut upload, mut ui, mut cpu, mut render) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut uploaded_sum, mut runs_sum, mut moved_sum) = (0usize, 0usize, 0usize);
    for i in 0..total {
        live.advance_to(i as f64 / 60.0);
        let plot = &mut panel.plot;
        live.drain_ticks(|_, row| plot.push(row));
        let t0 = Instant::now();
        let frame = live.frame()?;
        let t1 = Instant::now();
        let moved = frame.moved.len();
        let uploaded = apply_frame(&mut renderer, &meshes, &mut prepared.uploader, &frame)?;
        let snapshot = frame.snapshot;
        let t2 = Instant::now();
        panel.readout = Readout {
            mode: snapshot.mode,
            depth_mm: snapshot.depth_mm,
            force_n: snapshot.force_n.length(),
            axial_n: snapshot.axial_n,
            in_contact: snapshot.skin_contact.is_some(),
            metrics: snapshot.metrics,
            device: "synthetic".to_owned(),
            uploaded_vertices: uploaded.as_ref().map_or(0, |u| u.vertices),
            ..Readout::default()
        };
        let raw = egui::RawInput {
            screen_rect: Some(egui::Rect::from_min_size(
                egui::Pos2::ZERO,
                egui::vec2(w as f32, h as f32),
            )),
            time: Some(i as f64 / 60.0),
            ..egui::RawInput::default()
        };
        let mut out = ctx.run_ui(raw, |ui| {
            egui::Panel::right("clem_side_panel")
                .default_size(360.0)
                .show(ui, |ui| {
                    let _ = panels::side_panel(ui, &mut panel);
                });
        });
        // No GPU upload of egui's font atlas here: only layout and tessellation are timed.
        out.textures_delta.clear();
        let primitives = ctx.tessellate(out.shapes, out.pixels_per_point);
        std::hint::black_box(primitives.len());
        let t3 = Instant::now();
        let drawn = match options.render_size {
            Some(_) => Some(renderer.render_timed(&desc)?.total()),
            None => None,
        };
        if i >= warmup {
            deform.push(t1 - t0);
            upload.push(t2 - t1);
            ui.push(t3 - t2);
            cpu.push(t3 - t0);
            if let Some(d) = drawn {
                render.push(d);
            }
            uploaded_sum += uploaded.as_ref().map_or(0, |u| u.vertices);
            runs_sum += uploaded.as_ref().map_or(0, |u| u.runs);
            moved_sum += moved;
        }
    }
    let frames = total - warmup;
    let skin_vertices = live.skin().positions().len();
    live.finish(|_, _| {})?;
    Ok(FrameCost {
        frames,
        skin_vertices,
        scene_triangles: prepared
            .scene
            .tissues
            .iter()
            .map(|t| t.mesh.triangle_count())
            .sum(),
        uploaded_vertices_mean: uploaded_sum as f64 / frames as f64,
        upload_runs_mean: runs_sum as f64 / frames as f64,
        moved_vertices_mean: moved_sum as f64 / frames as f64,
        deform: Quantiles::of(&deform),
        upload: Quantiles::of(&upload),
        ui: Quantiles::of(&ui),
        cpu_total: Quantiles::of(&cpu),
        render: options.render_size.map(|_| Quantiles::of(&render)),
        render_size: options.render_size,
        adapter,
        quality,
    })
}

/// Frames (of 1/60 s) the hand takes to come down onto the skin before the measured ones.
const SETTLE_FRAMES: usize = 30;

/// The synthetic press: a virtual device (the Touch's limits, simulated clock) whose hand
/// holds the palpation button and comes down onto the skin at the start point, then presses
/// 1–4 mm deep while circling 4 mm around it, so that each frame moves a new set of vertices.
/// (Switching between needle and finger changes the Deformer's radius and rebuilds its grid: a
/// one-off cost when the trainee presses P, left out here.)
fn synthetic_press(p: &crate::loading::PreparedScene) -> VirtualDevice {
    let into = -p.start_normal;
    let side = into.any_orthonormal_vector();
    let up = into.cross(side);
    let start = p.start_mm;
    let hover = start - 5.0 * into;
    let settle_s = SETTLE_FRAMES as f64 / 60.0;
    let config = VirtualDeviceConfig {
        initial_position_mm: hover,
        clock: VirtualClock::Stepped {
            dt_s: clem_sim::SIMULATED_TICK_S,
        },
        ..VirtualDeviceConfig::default()
    };
    VirtualDevice::scripted_poses(config, move |t| {
        let position_mm = if t < settle_s {
            hover + (t / settle_s) * 7.5 * into
        } else {
            let phase = t - settle_s;
            let offset = 4.0 * (side * (phase * 3.0).cos() + up * (phase * 3.0).sin());
            let depth = 2.5 + 1.5 * (phase * 5.0).sin();
            start + offset + depth * into
        };
        VirtualTarget {
            position_mm,
            orientation: orientation_for(into),
            buttons: BUTTON_2,
        }
    })
}
