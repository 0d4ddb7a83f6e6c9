//! The trainer's per-frame CPU cost without a window, for `clem bench`: the same per-frame
//! path as the window — the skin's deformation for a contact (`SkinView::update`), the
//! upload of the moved vertices with their normals (`view3d::SkinUploader` on an offscreen
//! renderer), and a headless egui pass of the side panel (layout and tessellation) — over a
//! synthetic press that moves around the insertion site.

use crate::loading::prepare;
use crate::panels::{self, PanelState, Readout, TissueToggle};
use crate::view3d::{add_scene, frame_desc, home_camera, place_tools};
use anyhow::Result;
use clem_anatomy::Scene;
use clem_render::{OffscreenRenderer, StereoMode};
use clem_sim::{SessionConfig, Snapshot, ToolMode};
use eframe::egui;
use glam::DVec3;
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
}

impl Default for FrameCostOptions {
    fn default() -> Self {
        Self {
            frames: 120,
            render_size: None,
            stereo: StereoMode::Mono,
            skin_opacity: 1.0,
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
    /// Mean length of the one index range the Deformer reports as changed.
    pub changed_range_mean: f64,
    /// Deforming the skin ([`clem_sim::SkinView::update`]).
    pub deform: Quantiles,
    /// Finding the moved vertices, their normals and upload ([`crate::view3d::SkinUploader`]),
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
            "changed_range_mean": self.changed_range_mean,
            "deform": self.deform.json(),
            "upload": self.upload.json(),
            "ui": self.ui.json(),
            "cpu_total": self.cpu_total.json(),
            "cpu_fps": self.cpu_fps(),
            "render": self.render.map(|r| r.json()),
            "render_size": self.render_size.map(|(w, h)| format!("{w}x{h}")),
            "fps_with_render": self.fps_with_render(),
            "adapter": self.adapter,
        })
    }
}

/// Runs the trainer's per-frame CPU path on `scene` (which needs a skin) for
/// `options.frames` frames without a window (see the [module docs](self)). Needs a wgpu
/// adapter (Mesa's lavapipe or llvmpipe do).
pub fn measure_frame_cost(scene: &Scene, options: &FrameCostOptions) -> Result<FrameCost> {
    let config = SessionConfig::shipped()?;
    let mut prepared = prepare(scene.clone(), config)?;
    let mut renderer = OffscreenRenderer::new()?;
    let adapter = renderer.adapter_summary();
    let meshes = add_scene(
        &mut renderer,
        &prepared.scene,
        prepared.skin_index,
        options.skin_opacity,
    )?;
    let tissues = prepared
        .scene
        .tissues
        .iter()
        .map(|t| TissueToggle {
            name: t.name.clone(),
            role: t.role,
            visible: true,
        })
        .collect();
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

    let into = -prepared.start_normal;
    let warmup = 3;
    let total = options.frames.max(1) + warmup;
    let (mut deform, mut upload, mut ui, mut cpu, mut render) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut uploaded_sum, mut runs_sum, mut span_sum) = (0usize, 0usize, 0usize);
    for i in 0..total {
        let snapshot = synthetic_press(&prepared, into, i);
        let t0 = Instant::now();
        let changed = prepared.skin_view.update(&snapshot)?;
        let t1 = Instant::now();
        let changed_span = changed.as_ref().map_or(0, |r| r.len());
        // What `view3d::apply_snapshot` does, split so that the two parts are timed apart.
        let uploaded = match changed {
            Some(range) => Some(prepared.uploader.upload(
                &mut renderer,
                meshes.skin(),
                prepared.skin_view.positions(),
                range,
            )?),
            None => None,
        };
        place_tools(&mut renderer, &meshes, &snapshot)?;
        let t2 = Instant::now();
        panel.readout = Readout {
            mode: snapshot.mode,
            depth_mm: snapshot.depth_mm,
            force_n: snapshot.force_n.length(),
            axial_n: snapshot.axial_n,
            in_contact: true,
            metrics: snapshot.metrics,
            device: "synthetic".to_owned(),
            uploaded_vertices: uploaded.as_ref().map_or(0, |u| u.vertices),
            ..Readout::default()
        };
        // The trace row of the synthetic tick (an ideal device: rendered as the tissue's).
        panel.plot.push(&clem_sim::TraceRow {
            time_s: snapshot.time_s,
            tool: Some(snapshot.mode),
            depth_mm: snapshot.depth_mm,
            force_n: -snapshot.axial_n,
            rendered_force_n: -snapshot.axial_n,
            tissue: None,
            events: [None, None],
        });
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
            span_sum += changed_span;
        }
    }
    let frames = total - warmup;
    Ok(FrameCost {
        frames,
        skin_vertices: prepared.skin_view.positions().len(),
        scene_triangles: prepared
            .scene
            .tissues
            .iter()
            .map(|t| t.mesh.triangle_count())
            .sum(),
        uploaded_vertices_mean: uploaded_sum as f64 / frames as f64,
        upload_runs_mean: runs_sum as f64 / frames as f64,
        changed_range_mean: span_sum as f64 / frames as f64,
        deform: Quantiles::of(&deform),
        upload: Quantiles::of(&upload),
        ui: Quantiles::of(&ui),
        cpu_total: Quantiles::of(&cpu),
        render: options.render_size.map(|_| Quantiles::of(&render)),
        render_size: options.render_size,
        adapter,
    })
}

/// Frame `i` of the synthetic press: a needle dent 2–8 mm deep whose contact circles 4 mm
/// around the start point, so that each frame moves a new set of vertices. (Switching
/// between needle and finger changes the Deformer's radius and rebuilds its grid: a one-off
/// cost when the trainee presses P, left out here.)
fn synthetic_press(p: &crate::loading::PreparedScene, into: DVec3, i: usize) -> Snapshot {
    let phase = i as f64 / 60.0;
    let side = into.any_orthonormal_vector();
    let up = into.cross(side);
    let offset = 4.0 * (side * (phase * 3.0).cos() + up * (phase * 3.0).sin());
    let aim = p.start_mm + offset;
    let rest = p
        .caster
        .cast(aim - 50.0 * into, into, 100.0)
        .map_or(aim, |h| h.point);
    let depth = 5.0 + 3.0 * (phase * 5.0).sin();
    let tip = rest + depth * into;
    let mode = ToolMode::Needle;
    Snapshot {
        tick: i as u64 + 1,
        time_s: phase,
        tip_mm: tip,
        direction: into,
        mode,
        force_n: -0.34 * depth * into,
        axial_n: -0.34 * depth,
        depth_mm: depth,
        skin_contact: Some((rest, tip)),
        dent_mode: mode,
        ..Snapshot::default()
    }
}
