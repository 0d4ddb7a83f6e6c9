//! The running trainer: the scene on the GPU, the servo with the session, the stylus, the
//! panels; its construction and the frame loop. The controls ([`controls`]), what is shown
//! over the 3D view ([`hud`]) and the glue to the live session ([`session`]) are its
//! submodules.

mod controls;
mod hud;
mod session;

use crate::app::TrainerOptions;
use crate::device::{DeviceChoice, OpenedDevice, PendingDevice};
use crate::input::{HandDriver, Stylus};
use crate::loading::PreparedScene;
use crate::panels::{self, ModelChoice, PanelAction, PanelState, TissueToggle};
use crate::recording::WindowRecords;
use crate::replay::{PathMarkers, Replay, read_replay_log};
use crate::status::{DeviceMonitor, DeviceStatus};
use crate::ultrasound_view::{Probe, UltrasoundView};
use crate::view3d::{SceneMeshes, ViewTexture, add_scene, apply_frame, apply_materials};
use anyhow::{Context, Result};
use clem_haptics::DeviceModel;
use clem_render::LIGHT_TISSUE_TRIANGLES;
use clem_render::{Camera, Quality, QualityChoice, Renderer};
use clem_sim::{LiveOptions, LiveSession, Metrics, Snapshot};
use eframe::egui;
use eframe::egui_wgpu;
use std::time::{Duration, Instant};

/// The running trainer: the scene on the GPU, the servo with the session, the stylus, the
/// panels.
pub(crate) struct Trainer {
    prepared: PreparedScene,
    renderer: Renderer,
    meshes: SceneMeshes,
    texture: Option<ViewTexture>,
    camera: Option<Camera>,
    camera_drag: Option<egui::Pos2>,
    stylus: Stylus,
    /// The servo with the session, the deformed skin; every servo tick's state (for the
    /// device status: a trip lasts a few ticks; and the force plot's trace).
    live: LiveSession,
    device_monitor: DeviceMonitor,
    /// The device status last written to stderr, and when.
    reported_status: Option<(DeviceStatus, Instant)>,
    hand: Option<HandDriver>,
    device_choice: DeviceChoice,
    device_model: DeviceModel,
    device_label: String,
    panel: PanelState,
    error: Option<String>,
    frame_ms: f64,
    fps: f64,
    fps_since: Option<(Instant, u64)>,
    started: Instant,
    status_every: Option<Duration>,
    last_status_line: Instant,
    /// The training records of the procedures done here.
    records: WindowRecords,
    /// The last procedure's metrics when it ended at its outcome (its banner stays up until
    /// the next touch of the skin).
    last_outcome: Option<Metrics>,
    /// The ultrasound probe and its view.
    ultrasound: UltrasoundView,
    /// The detail the 3D view is drawn with.
    quality: Quality,
    /// The recorded procedure being replayed, if one is.
    replay: Option<Replay>,
    /// The replayed needle's path.
    path_markers: PathMarkers,
    /// The probe as last kept in the session log.
    logged_probe: Option<Probe>,
}

impl Trainer {
    pub(crate) fn new(
        prepared: PreparedScene,
        options: &TrainerOptions,
        device: PendingDevice,
        rs: &egui_wgpu::RenderState,
        ctx: &egui::Context,
    ) -> Result<Self> {
        let repaint = ctx.clone();
        let ultrasound = UltrasoundView::start(&prepared.scene, move || repaint.request_repaint())?;
        let info = rs.adapter.get_info();
        let quality = Quality::resolve(options.quality, &info);
        if quality == Quality::Light && options.quality == QualityChoice::Auto {
            eprintln!(
                "clem trainer: {} rasterises on the CPU: drawing at light quality (no MSAA, \
                 no back faces of opaque meshes, the tissues under the skin decimated to at \
                 most {LIGHT_TISSUE_TRIANGLES} triangles each, the skin in full); \
                 --quality full draws full detail",
                info.name
            );
        }
        let mut renderer = Renderer::with_options(
            &rs.device,
            &rs.queue,
            quality.renderer_options(eframe::wgpu::TextureFormat::Rgba8UnormSrgb),
        );
        let opacity = options.skin_opacity.clamp(0.0, 1.0);
        let meshes = add_scene(
            &mut renderer,
            &prepared.scene,
            prepared.skin_index,
            opacity,
            quality,
        )?;
        let path_markers = PathMarkers::new(&mut renderer)?;
        let stylus = Stylus::new(prepared.start_mm, -prepared.start_normal);
        let mut history = crate::history::HistoryState::default();
        let params = options
            .materials
            .as_ref()
            .map(|m| crate::material::params_json(options.records.params_file.as_deref(), m))
            .unwrap_or_default();
        let mut records = WindowRecords::start(
            &options.records,
            params,
            &scene_label(options),
            options.device_model.name(),
            &mut history,
        );
        let OpenedDevice {
            device,
            setter,
            label,
        } = device.place(stylus.target_mm(), prepared.start_mm);
        let live = LiveSession::start(
            &prepared.scene,
            device,
            prepared.config.clone(),
            LiveOptions {
                log: Some(records.next_log()),
                ..LiveOptions::default()
            },
        )
        .context("cannot start a session on this scene")?;
        let mapping = live.mapping().describe();
        let tissues = TissueToggle::all_visible(&prepared.scene);
        let mut panel = PanelState::new(&prepared.config.skin, tissues);
        if let Some(m) = &options.materials {
            panel.model = ModelChoice::new(&prepared.config.skin, &m.available);
        }
        panel.model.mapping = mapping;
        panel.applied = panel.model.clone();
        panel.skin_opacity = opacity;
        panel.stereo.mode = options.stereo;
        panel.history = history;
        let mut trainer = Self {
            prepared,
            renderer,
            meshes,
            texture: None,
            camera: None,
            camera_drag: None,
            stylus,
            live,
            device_monitor: DeviceMonitor::new(),
            reported_status: None,
            hand: setter
                .map(|s| HandDriver::spawn(s, stylus))
                .transpose()
                .context("cannot start the virtual hand")?,
            device_choice: options.device.clone(),
            device_model: options.device_model,
            device_label: label,
            panel,
            error: None,
            frame_ms: 0.0,
            fps: 0.0,
            fps_since: None,
            started: Instant::now(),
            status_every: options.status_every,
            last_status_line: Instant::now(),
            records,
            last_outcome: None,
            ultrasound,
            quality,
            replay: None,
            path_markers,
            logged_probe: None,
        };
        if let Some(source) = &options.replay {
            let log = read_replay_log(&source.log, trainer.live.config())?;
            trainer.start_replay(&log, source.label.clone())?;
        }
        Ok(trainer)
    }

    /// The window closes: the session ends (its log closed) and its procedure is recorded.
    pub(crate) fn close(self) {
        let Self {
            live,
            records,
            mut panel,
            ..
        } = self;
        match live.finish(|_, _| {}) {
            Ok(end) => records.close(&end.metrics, &mut panel.history),
            Err(e) => eprintln!("clem trainer: the session did not end cleanly: {e}"),
        }
    }

    pub(crate) fn frame(&mut self, ui: &mut egui::Ui, rs: &egui_wgpu::RenderState) {
        let started = Instant::now();
        // The one snapshot this frame draws, plots and shows (the servo renders its force),
        // with the skin deformed for it and its moved vertices uploaded.
        let snapshot = match self.live_frame() {
            Ok(s) => s,
            Err(e) => {
                self.error = Some(format!("{e:#}"));
                self.live.snapshot()
            }
        };
        self.panel.readout = self.readout(&snapshot);
        let mut actions = Vec::new();
        for (id, jsonl) in self.records.poll(&mut self.panel.history) {
            if let Err(e) = self.replay_recorded(id, &jsonl) {
                self.panel.history.message = Some((format!("procedure {id}: {e:#}"), true));
            }
        }
        if let Some(replay) = &mut self.replay {
            if let Some(p) = replay.probe_at(snapshot.time_s) {
                self.ultrasound.probe = Some(Probe::from_placement(p));
            }
            if replay.track(&snapshot)
                && let Err(e) = self.path_markers.show(&mut self.renderer, replay.path())
            {
                self.error = Some(format!("{e:#}"));
            }
        }
        let out_of_skin = !snapshot.inserted && snapshot.skin_contact.is_none();
        if snapshot.metrics.finished() && out_of_skin && self.replay.is_none() {
            // The procedure ended at its outcome and the needle is out: record it, start anew.
            actions.push(PanelAction::NewAttempt);
        }
        if !out_of_skin {
            self.last_outcome = None;
        }
        self.keyboard(ui, &mut actions);
        egui::Panel::right("clem_side_panel")
            .default_size(360.0)
            .show(ui, |ui| {
                actions.extend(panels::side_panel(ui, &mut self.panel));
                if let Some(e) = &self.error {
                    ui.colored_label(egui::Color32::from_rgb(230, 80, 60), e);
                }
            });
        self.log_probe(snapshot.time_s);
        self.ultrasound.update(ui.ctx(), &snapshot);
        if self.ultrasound.active || self.ultrasound.probe.is_some() {
            egui::Panel::right("clem_ultrasound")
                .default_size(300.0)
                .show(ui, |ui| self.ultrasound.show(ui));
        }
        egui::CentralPanel::no_frame().show(ui, |ui| {
            if let Err(e) = self.view_3d(ui, rs, &snapshot, &mut actions) {
                self.error = Some(format!("{e:#}"));
            }
        });
        for a in actions {
            self.handle(a);
        }
        self.frame_ms = started.elapsed().as_secs_f64() * 1e3;
        if let Some(every) = self.status_every
            && started.duration_since(self.last_status_line) >= every
        {
            self.last_status_line = started;
            eprintln!(
                "clem trainer: status: {:.0} s, {} frames, {:.1} fps, device {}",
                started.duration_since(self.started).as_secs_f64(),
                ui.ctx().cumulative_frame_nr(),
                self.fps,
                self.panel.readout.device_status
            );
        }
        ui.ctx().request_repaint();
    }

    /// The live session's frame: the skin's moved vertices uploaded, the tools placed; returns
    /// the frame's snapshot.
    fn live_frame(&mut self) -> Result<Snapshot> {
        let frame = self.live.frame().context("cannot deform the skin")?;
        let uploaded = apply_frame(
            &mut self.renderer,
            &self.meshes,
            &mut self.prepared.uploader,
            &frame,
        )?;
        self.panel.readout.uploaded_vertices = uploaded.map_or(0, |u| u.vertices);
        Ok(frame.snapshot)
    }

    fn view_3d(
        &mut self,
        ui: &mut egui::Ui,
        rs: &egui_wgpu::RenderState,
        snapshot: &Snapshot,
        actions: &mut Vec<PanelAction>,
    ) -> Result<()> {
        let rect = ui.available_rect_before_wrap();
        let response = ui.allocate_rect(rect, egui::Sense::click_and_drag());
        let ppp = ui.ctx().pixels_per_point();
        let width = (rect.width() * ppp).round().max(1.0) as u32;
        let height = (rect.height() * ppp).round().max(1.0) as u32;
        let desc = self.pointer(ui, &response, rect, width, height);
        let now = Instant::now();
        // Frames per second: frames painted over the last second or more.
        let frame_nr = ui.ctx().cumulative_frame_nr();
        match self.fps_since {
            Some((t0, n0)) if now.duration_since(t0).as_secs_f64() >= 1.0 => {
                self.fps =
                    frame_nr.saturating_sub(n0) as f64 / now.duration_since(t0).as_secs_f64();
                self.fps_since = Some((now, frame_nr));
            }
            Some(_) => {}
            None => self.fps_since = Some((now, frame_nr)),
        }
        if let Some(hand) = &mut self.hand {
            hand.set(&self.stylus);
            self.stylus.set_hand_depth_mm(hand.hand_depth_mm());
        }
        // Draw what the snapshot says.
        apply_materials(
            &mut self.renderer,
            &self.meshes,
            self.panel.skin_opacity,
            self.panel.tissues.iter().map(|t| t.visible),
        )?;
        ViewTexture::ensure(&mut self.texture, &self.renderer, rs, width, height);
        if let Some(tex) = &self.texture {
            // A pass egui will discard is not shown: skip the drawing.
            if !ui.ctx().will_discard() {
                self.renderer.render(tex.output.view(), &desc)?;
            }
            ui.painter().image(
                tex.id,
                rect,
                egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
                egui::Color32::WHITE,
            );
        }
        self.overlay(ui, rect, snapshot, &desc, actions);
        Ok(())
    }
}

/// What names the scene in the records and logs: `builtin`, or the scene's folder or CT.
fn scene_label(options: &TrainerOptions) -> String {
    match (&options.scene, &options.ct) {
        (Some(dir), _) => dir.display().to_string(),
        (None, Some(ct)) => ct.display().to_string(),
        (None, None) => "builtin".to_owned(),
    }
}
