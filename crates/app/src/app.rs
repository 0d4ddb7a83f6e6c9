//! The trainer window: [`run_trainer`] and the eframe app behind it.

use crate::device::{DeviceChoice, OpenedDevice, PendingDevice, open_device};
use crate::input::{
    HOVER_STANDOFF_MM, HandDriver, ORBIT_KEY_RAD, ORBIT_RAD_PER_PX, STEP_MM, Stylus, ZOOM_PER_POINT,
};
use crate::loading::{Loader, PreparedScene, SceneSource};
use crate::material::{FINGER_SET, MaterialChoice, NEEDLE_SET, choose_materials};
use crate::panels::{self, ModelChoice, PanelAction, PanelState, Readout, TissueToggle};
use crate::recording::{RecordsOptions, WindowRecords};
use crate::replay::{PathMarkers, REPLAY_SKIN_OPACITY, Replay, ReplaySource, read_replay_log};
use crate::status::{DeviceMonitor, DeviceStatus};
use crate::ultrasound_view::{Probe, UltrasoundView};
use crate::view3d::{
    SceneMeshes, ViewTexture, add_scene, apply_frame, apply_materials, frame_desc, home_camera,
    pick_ray,
};
use anyhow::{Context, Result, anyhow, bail};
use clem_haptics::{DeviceModel, HapticDevice};
use clem_records::Location;
use clem_render::quality::LIGHT_TISSUE_TRIANGLES;
use clem_render::{Camera, FrameDesc, Quality, QualityChoice, Renderer, StereoMode};
use clem_sim::{LiveOptions, LiveSession, Log, Metrics, PlaybackDevice, SessionConfig, Snapshot};
use eframe::egui;
use eframe::egui_wgpu;
use std::ffi::OsStr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The window title.
pub const WINDOW_TITLE: &str = "clem — subclavian puncture trainer";

/// How the trainer starts.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainerOptions {
    /// A scene folder (scene.toml and meshes); without it (and without `ct`), the built-in
    /// phantom.
    pub scene: Option<PathBuf>,
    /// A CT to build the scene from (DICOM series folder or NIfTI file).
    pub ct: Option<PathBuf>,
    /// The haptic device.
    pub device: DeviceChoice,
    /// The limits the virtual device takes (a real device reports its own).
    pub device_model: DeviceModel,
    /// The skin's parameter sets (see [`crate::material::choose_materials`]).
    pub materials: Option<MaterialChoice>,
    /// The stereo layout to start with.
    pub stereo: StereoMode,
    /// The skin's opacity to start with, 0..1 (0.3 shows the vessels).
    pub skin_opacity: f32,
    /// The window's inner size, points.
    pub window_size: [f32; 2],
    /// Write one status line on stderr this often (frames drawn, the device's status), for
    /// the log of a long run; `None`: only when the device's status changes. [`run_trainer`]
    /// takes it from the environment variable [`STATUS_EVERY_ENV`] when it is not set here.
    pub status_every: Option<Duration>,
    /// The training records: the trainee, the database, what a row says of the run.
    pub records: RecordsOptions,
    /// The frame's detail: `Auto` draws lighter on a CPU rasteriser ([`Quality::resolve`]).
    pub quality: QualityChoice,
    /// Start by replaying this session log ([`crate::replay`]; it must have been recorded
    /// with this window's configuration).
    pub replay: Option<ReplaySource>,
}

/// The environment variable that asks for a status line every this many seconds.
pub const STATUS_EVERY_ENV: &str = "CLEM_TRAINER_STATUS_EVERY_S";

/// The status interval [`STATUS_EVERY_ENV`] asks for (`None` when it is unset or empty).
pub fn status_every_from_env(value: Option<&OsStr>) -> Result<Option<Duration>> {
    let Some(v) = value.filter(|v| !v.is_empty()) else {
        return Ok(None);
    };
    let text = v.to_string_lossy();
    match text.trim().parse::<f64>() {
        Ok(s) if s.is_finite() && s > 0.0 && s < 1e9 => Ok(Some(Duration::from_secs_f64(s))),
        _ => bail!("{STATUS_EVERY_ENV}='{text}': expected a number of seconds above 0"),
    }
}

impl Default for TrainerOptions {
    fn default() -> Self {
        Self {
            scene: None,
            ct: None,
            device: DeviceChoice::Virtual,
            device_model: DeviceModel::Touch,
            materials: None,
            stereo: StereoMode::Mono,
            skin_opacity: 1.0,
            window_size: [1280.0, 800.0],
            status_every: None,
            records: RecordsOptions::default(),
            quality: QualityChoice::Auto,
            replay: None,
        }
    }
}

impl TrainerOptions {
    /// Where the scene comes from, or why the options contradict each other.
    pub fn scene_source(&self) -> Result<SceneSource> {
        match (&self.scene, &self.ct) {
            (Some(_), Some(_)) => bail!("give either a scene folder or a CT, not both"),
            (Some(dir), None) => {
                if !dir.join(clem_anatomy::SCENE_FILE).is_file() {
                    bail!(
                        "{} is not a scene folder (it has no {})",
                        dir.display(),
                        clem_anatomy::SCENE_FILE
                    );
                }
                Ok(SceneSource::Dir(dir.clone()))
            }
            (None, Some(ct)) => {
                if !ct.exists() {
                    bail!("the CT {} does not exist", ct.display());
                }
                Ok(SceneSource::Ct(ct.clone()))
            }
            (None, None) => Ok(SceneSource::Builtin),
        }
    }
}

/// The one-line error without a display: what was wrong and what to run instead.
pub fn no_display_message(detail: &str) -> String {
    format!(
        "no display to open the trainer window on ({detail}): render offscreen with \
         `clem render --out FILE.png`, or run a scripted session with \
         `clem sim --headless --script FILE`"
    )
}

/// Checks that a display server is named (`DISPLAY` for X11, `WAYLAND_DISPLAY`).
pub fn check_display(display: Option<&OsStr>, wayland_display: Option<&OsStr>) -> Result<()> {
    let set = |v: Option<&OsStr>| v.is_some_and(|v| !v.is_empty());
    if cfg!(target_os = "linux") && !set(display) && !set(wayland_display) {
        bail!(no_display_message(
            "DISPLAY and WAYLAND_DISPLAY are not set"
        ));
    }
    Ok(())
}

/// Opens the trainer window and runs it until it is closed.
///
/// The device is opened first ([`PendingDevice::open`]): one that cannot be opened (a UDP
/// address in use or not an address, no OpenHaptics) is an error before any window opens.
/// Without a display (no `DISPLAY` and no `WAYLAND_DISPLAY`, or the window cannot be
/// created) it returns at once with an error whose one-line message points to
/// `clem render --out FILE.png` and `clem sim --headless --script FILE`.
pub fn run_trainer(mut options: TrainerOptions) -> Result<()> {
    let source = options.scene_source()?;
    if options.status_every.is_none() {
        options.status_every =
            status_every_from_env(std::env::var_os(STATUS_EVERY_ENV).as_deref())?;
    }
    // A --db or CLEM_DB that is no location is one line before the window opens.
    Location::resolve(options.records.db.as_deref())?;
    let device = PendingDevice::open(&options.device, options.device_model)?;
    if options.materials.is_none() {
        options.materials = Some(choose_materials(None, NEEDLE_SET, FINGER_SET)?);
    }
    check_display(
        std::env::var_os("DISPLAY").as_deref(),
        std::env::var_os("WAYLAND_DISPLAY").as_deref(),
    )?;
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title(WINDOW_TITLE)
            .with_inner_size(options.window_size)
            .with_min_inner_size([640.0, 400.0]),
        renderer: eframe::Renderer::Wgpu,
        wgpu_options: wgpu_configuration(),
        ..eframe::NativeOptions::default()
    };
    let result = eframe::run_native(
        WINDOW_TITLE,
        native,
        Box::new(move |cc| {
            let app = TrainerApp::new(cc, options, source, device).map_err(|e| format!("{e:#}"))?;
            Ok(Box::new(app) as Box<dyn eframe::App>)
        }),
    );
    match result {
        Ok(()) => Ok(()),
        Err(eframe::Error::AppCreation(e)) => Err(anyhow!("cannot start the trainer: {e}")),
        Err(e) => Err(anyhow!(no_display_message(&format!(
            "the window could not be created: {e}"
        )))),
    }
}

/// eframe's wgpu set-up with the adapter's own limits (the renderer's OIT targets and large
/// meshes need more than the WebGL2 defaults eframe asks for on GL).
fn wgpu_configuration() -> egui_wgpu::WgpuConfiguration {
    let setup = egui_wgpu::WgpuSetupCreateNew {
        device_descriptor: Arc::new(|adapter| eframe::wgpu::DeviceDescriptor {
            label: Some("clem trainer device"),
            required_limits: adapter.limits(),
            ..Default::default()
        }),
        ..egui_wgpu::WgpuSetupCreateNew::without_display_handle()
    };
    egui_wgpu::WgpuConfiguration {
        wgpu_setup: egui_wgpu::WgpuSetup::CreateNew(setup),
        ..egui_wgpu::WgpuConfiguration::default()
    }
}

enum Stage {
    Loading(Loader),
    Ready(Box<Trainer>),
    Failed(String),
}

struct TrainerApp {
    render_state: egui_wgpu::RenderState,
    options: TrainerOptions,
    /// The device opened before the window, until the scene is ready.
    device: Option<PendingDevice>,
    stage: Stage,
}

impl TrainerApp {
    fn new(
        cc: &eframe::CreationContext<'_>,
        options: TrainerOptions,
        source: SceneSource,
        device: PendingDevice,
    ) -> Result<Self> {
        let render_state = cc
            .wgpu_render_state
            .clone()
            .context("eframe started without its wgpu renderer")?;
        let ctx = cc.egui_ctx.clone();
        let config = SessionConfig::with_skin(
            options
                .materials
                .as_ref()
                .map(|m| m.mechanics.clone())
                .context("the trainer's parameter sets were not chosen")?,
        );
        let loader = Loader::start(source, config, move || ctx.request_repaint());
        Ok(Self {
            render_state,
            options,
            device: Some(device),
            stage: Stage::Loading(loader),
        })
    }
}

impl eframe::App for TrainerApp {
    /// The window closes: the procedure in progress ends and is recorded (waited for).
    fn on_exit(&mut self) {
        if let Stage::Ready(trainer) =
            std::mem::replace(&mut self.stage, Stage::Failed(String::new()))
        {
            trainer.close();
        }
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        if let Stage::Loading(loader) = &mut self.stage {
            match loader.poll() {
                None => {
                    let (what, step) = (loader.what.clone(), loader.step.clone());
                    let t = loader.started.elapsed().as_secs_f64();
                    egui::CentralPanel::default().show(ui, |ui| {
                        panels::loading_screen(ui, &what, &step, t);
                    });
                    ui.ctx()
                        .request_repaint_after(std::time::Duration::from_millis(200));
                    return;
                }
                Some(Ok(prepared)) => {
                    let triangles: usize = prepared
                        .scene
                        .tissues
                        .iter()
                        .map(|t| t.mesh.triangle_count())
                        .sum();
                    let info = self.render_state.adapter.get_info();
                    eprintln!(
                        "clem trainer: scene ready ({}: {} tissues, {triangles} triangles, {:.1} s; \
                         GPU {} ({:?}))",
                        prepared.scene.name,
                        prepared.scene.tissues.len(),
                        loader.started.elapsed().as_secs_f64(),
                        info.name,
                        info.backend
                    );
                    let trainer = self
                        .device
                        .take()
                        .context("the haptic device was already given to a scene")
                        .and_then(|d| {
                            Trainer::new(prepared, &self.options, d, &self.render_state, ui.ctx())
                        });
                    self.stage = match trainer {
                        Ok(t) => Stage::Ready(Box::new(t)),
                        Err(e) => Stage::Failed(format!("{e:#}")),
                    };
                }
                Some(Err(e)) => self.stage = Stage::Failed(e),
            }
            if let Stage::Failed(e) = &self.stage {
                eprintln!("clem trainer: the scene could not be loaded: {e}");
            }
        }
        match &mut self.stage {
            Stage::Ready(trainer) => trainer.frame(ui, &self.render_state),
            Stage::Failed(message) => {
                let message = message.clone();
                egui::CentralPanel::default().show(ui, |ui| panels::failure_screen(ui, &message));
            }
            Stage::Loading(_) => {}
        }
    }
}

/// The running trainer: the scene on the GPU, the servo with the session, the stylus, the
/// panels.
struct Trainer {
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
    fn new(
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

    /// Plays `log` back in place of the device (see [`crate::replay`]): the procedure in
    /// progress ends (and is recorded), the skin turns see-through, the mouse only moves the
    /// camera. New attempt (N) returns to training.
    fn start_replay(&mut self, log: &Log, label: String) -> Result<()> {
        let device = PlaybackDevice::new(log, self.device_model.capabilities())?;
        let metrics = self.live.snapshot().metrics;
        self.hand = None;
        self.stylus.withdraw_now();
        self.live
            .restart(&self.prepared.scene, Some(Box::new(device)))
            .context("cannot start the replay")?;
        self.records.ended(&metrics, &mut self.panel.history);
        let saved = self
            .replay
            .take()
            .map_or(self.panel.skin_opacity, |r| r.saved_opacity);
        self.panel.skin_opacity = REPLAY_SKIN_OPACITY;
        self.panel.history.message = Some((
            format!(
                "replaying {label}: the skin see-through, the needle's path in yellow; New \
                 attempt (N) returns to training"
            ),
            false,
        ));
        self.replay = Some(Replay::new(label, saved, log.probes.clone()));
        self.last_outcome = None;
        self.after_restart();
        Ok(())
    }

    /// Ends the replay: the skin as it was, the path hidden, a new procedure on the chosen
    /// device (opened again: the replay had taken its place).
    fn leave_replay(&mut self) -> Result<()> {
        let Some(replay) = self.replay.take() else {
            return Ok(());
        };
        self.panel.skin_opacity = replay.saved_opacity;
        self.panel.history.message = None;
        self.path_markers.show(&mut self.renderer, &[])?;
        let log = self.records.next_log();
        self.live.log_next_attempt(log);
        self.stylus.withdraw_now();
        let device = self.open_device()?;
        self.live.restart(&self.prepared.scene, Some(device))?;
        self.after_restart();
        Ok(())
    }

    /// Keeps the probe's placement in the session log when it changed (not in a replay).
    fn log_probe(&mut self, t_s: f64) {
        let Some(probe) = self.ultrasound.probe else {
            return;
        };
        if self.replay.is_some() || self.logged_probe.is_some_and(|p| !probe.differs_from(&p)) {
            return;
        }
        if self.live.log_probe(probe.placement(t_s)) {
            self.logged_probe = Some(probe);
        }
    }

    /// Replays the recorded procedure `id` whose session log the records thread sent.
    fn replay_recorded(&mut self, id: i64, jsonl: &[u8]) -> Result<()> {
        let path = std::env::temp_dir().join(format!(
            "clem-window-replay-{}-{id}.jsonl",
            std::process::id()
        ));
        std::fs::write(&path, jsonl).with_context(|| format!("cannot write {}", path.display()))?;
        let log = read_replay_log(&path, self.live.config());
        let _ = std::fs::remove_file(&path);
        self.start_replay(&log?, format!("procedure {id}"))
    }

    /// The window closes: the session ends (its log closed) and its procedure is recorded.
    fn close(self) {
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

    /// Ends the current procedure and starts the next (`start` restarts the live session, with
    /// the next log named): the ended one is recorded, or its log removed.
    fn next_procedure(&mut self, start: impl FnOnce(&mut Self) -> Result<()>) -> Result<()> {
        let metrics = self.live.snapshot().metrics;
        let log = self.records.next_log();
        self.live.log_next_attempt(log);
        start(self)?;
        self.last_outcome = metrics.finished().then_some(metrics);
        self.records.ended(&metrics, &mut self.panel.history);
        Ok(())
    }

    /// Stops the servo and starts it again with a new session. The virtual handle starts
    /// afresh at the hover point, out of the skin; a real device is kept (the trainee should
    /// take the stylus out of the skin first: a new session starts where it is), or opened
    /// again when its servo ended in an error.
    fn restart(&mut self) -> Result<()> {
        if self.replay.is_some() {
            return self.leave_replay();
        }
        self.next_procedure(Self::restart_session)
    }

    fn restart_session(&mut self) -> Result<()> {
        self.stylus.withdraw_now();
        let device = self.fresh_virtual_device()?;
        if let Err(e) = self.live.restart(&self.prepared.scene, device) {
            eprintln!("clem trainer: {e}; opening the device again");
            let device = self.open_device()?;
            self.live.restart(&self.prepared.scene, Some(device))?;
        }
        self.after_restart();
        Ok(())
    }

    /// A new virtual device (with its hand at the hover point) when the device is virtual.
    fn fresh_virtual_device(&mut self) -> Result<Option<Box<dyn HapticDevice>>> {
        if self.device_choice != DeviceChoice::Virtual {
            return Ok(None);
        }
        self.open_device().map(Some)
    }

    /// Opens the chosen device at the stylus (and the virtual hand for it).
    fn open_device(&mut self) -> Result<Box<dyn HapticDevice>> {
        let opened = open_device(
            &self.device_choice,
            self.device_model,
            self.stylus.target_mm(),
            self.prepared.start_mm,
        )?;
        self.hand = opened
            .setter
            .map(|s| HandDriver::spawn(s, self.stylus))
            .transpose()
            .context("cannot start the virtual hand")?;
        Ok(opened.device)
    }

    /// The panel and the monitor after the live session started a new attempt.
    fn after_restart(&mut self) {
        // The new attempt's log starts without the probe: it is kept again at the next frame.
        self.logged_probe = None;
        let mapping = self.live.mapping().describe();
        self.panel.model.mapping = mapping.clone();
        self.panel.applied.mapping = mapping;
        self.device_monitor.reset();
        self.panel.plot.clear();
    }

    fn apply_model(&mut self) -> Result<()> {
        let mechanics = self
            .panel
            .model
            .to_mechanics()
            .map_err(|e| anyhow!("{e}"))?;
        self.next_procedure(|t| {
            t.stylus.withdraw_now();
            let device = t.fresh_virtual_device()?;
            t.live
                .apply(&t.prepared.scene, mechanics, device)
                .context("cannot apply the parameter sets")?;
            t.panel.applied = t.panel.model.clone();
            t.after_restart();
            Ok(())
        })
    }

    fn handle(&mut self, action: PanelAction) {
        let result = match action {
            PanelAction::ApplyModel => self.leave_replay().and_then(|()| self.apply_model()),
            PanelAction::NewAttempt => self.restart(),
            PanelAction::ResetCamera => {
                self.camera = None;
                Ok(())
            }
            PanelAction::EmergencyStop(engage) => {
                self.live.set_emergency_stop(engage);
                Ok(())
            }
            PanelAction::TraineeChanged => {
                self.records.trainee_changed(&mut self.panel.history);
                Ok(())
            }
            PanelAction::Replay(id) => {
                self.records.ask_log(id);
                Ok(())
            }
        };
        if let Err(e) = &result {
            eprintln!("clem trainer: {action:?} failed: {e:#}");
        }
        match (action, result) {
            (PanelAction::ApplyModel, Err(e)) => self.panel.model_error = Some(format!("{e:#}")),
            (PanelAction::ApplyModel, Ok(())) => self.panel.model_error = None,
            (_, Err(e)) => self.error = Some(format!("{e:#}")),
            (_, Ok(())) => {}
        }
    }

    fn keyboard(&mut self, ui: &egui::Ui, actions: &mut Vec<PanelAction>) {
        if ui.ctx().egui_wants_keyboard_input() {
            return;
        }
        ui.input(|i| {
            if i.key_pressed(egui::Key::P) {
                self.stylus.toggle_mode();
            }
            if i.key_pressed(egui::Key::W) || i.key_pressed(egui::Key::Escape) {
                self.stylus.withdraw();
            }
            if i.key_pressed(egui::Key::R) {
                actions.push(PanelAction::ResetCamera);
            }
            if i.key_pressed(egui::Key::N) {
                actions.push(PanelAction::NewAttempt);
            }
            if i.key_pressed(egui::Key::U) {
                self.ultrasound.toggle();
            }
            if i.key_pressed(egui::Key::L)
                && let Some(probe) = &mut self.ultrasound.probe
            {
                probe.next_plane();
            }
            let presses = |k| i.num_presses(k) as f64;
            let press = presses(egui::Key::ArrowDown) - presses(egui::Key::ArrowUp);
            if press != 0.0 {
                self.stylus.press_by(press * STEP_MM);
            }
            let turn = presses(egui::Key::ArrowRight) - presses(egui::Key::ArrowLeft);
            if let Some(camera) = &mut self.camera
                && turn != 0.0
            {
                camera.orbit(turn * ORBIT_KEY_RAD, 0.0);
            }
        });
    }

    /// Takes the servo's states since the last frame into the device monitor; writes the
    /// device status to stderr when it changes (at most one line a second).
    fn watch_device(&mut self) -> DeviceStatus {
        let (monitor, plot) = (&mut self.device_monitor, &mut self.panel.plot);
        self.live.drain_ticks(|state, row| {
            monitor.observe(state);
            plot.push(row);
        });
        self.device_monitor.observe(&self.live.state());
        let status = self.device_monitor.status();
        let now = Instant::now();
        let changed = self
            .reported_status
            .is_none_or(|(last, at)| last.kind() != status.kind() && now - at >= STATUS_LINE_EVERY);
        if changed && status != DeviceStatus::Starting {
            eprintln!("clem trainer: device {}: {status}", self.device_label);
            self.reported_status = Some((status, now));
        }
        status
    }

    fn readout(&mut self, s: &Snapshot) -> Readout {
        let device_status = self.watch_device();
        let servo = self.live.servo_stats();
        let estop = self.live.emergency_stop_engaged();
        // What the device renders (after the mapping and the safety), not the field's force.
        let commanded = self.live.state().force_n;
        let (force_n, axial_n, tissue_force_n) =
            panels::shown_forces(commanded, self.panel.plot.latest());
        Readout {
            mode: s.mode,
            depth_mm: s.depth_mm,
            force_n,
            axial_n,
            tissue_force_n,
            inserted: s.inserted,
            in_contact: s.skin_contact.is_some(),
            tip_tissue: s.tip_tissue,
            metrics: s.metrics,
            servo,
            emergency_stop: estop,
            device: self.device_label.clone(),
            device_status,
            frame_ms: self.frame_ms,
            uploaded_vertices: self.panel.readout.uploaded_vertices,
        }
    }

    fn frame(&mut self, ui: &mut egui::Ui, rs: &egui_wgpu::RenderState) {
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
        let aspect = f64::from(width) / f64::from(height);
        let camera = self.camera.get_or_insert_with(|| {
            home_camera(&self.prepared.scene, self.prepared.start_mm, aspect)
        });
        // Camera controls: right-drag orbits, middle-drag pans (from the pointer's motion
        // since the last frame while the button that went down on the view is held).
        let (pos, secondary, middle) = ui.input(|i| {
            (
                i.pointer.latest_pos(),
                i.pointer.button_down(egui::PointerButton::Secondary),
                i.pointer.button_down(egui::PointerButton::Middle),
            )
        });
        let held = (secondary || middle)
            && (response.is_pointer_button_down_on() || self.camera_drag.is_some());
        let delta = match (held, pos, self.camera_drag) {
            (true, Some(p), Some(last)) => p - last,
            _ => egui::Vec2::ZERO,
        };
        self.camera_drag = if held { pos } else { None };
        if secondary {
            camera.orbit(
                -f64::from(delta.x) * ORBIT_RAD_PER_PX,
                f64::from(delta.y) * ORBIT_RAD_PER_PX,
            );
        } else if middle {
            let d = delta * ppp;
            let desc = frame_desc(width, height, *camera, &self.panel.stereo);
            let mm = desc.target_mm_per_px();
            camera.pan(-f64::from(d.x) * mm, f64::from(d.y) * mm);
        }
        let probe_held = self.ultrasound.active;
        if response.hovered() {
            let (notches, shift, ctrl) =
                ui.input(|i| (wheel_notches(i), i.modifiers.shift, i.modifiers.command));
            if notches != 0.0 {
                if probe_held && !ctrl {
                    // With the probe the wheel tilts it (Ctrl+wheel still zooms).
                    self.ultrasound.mouse(None, false, false, 0.0, notches);
                } else if shift {
                    self.stylus.press_by(-notches * STEP_MM);
                } else {
                    camera.zoom((-notches * 50.0 * ZOOM_PER_POINT).exp());
                }
            }
        }
        let desc = frame_desc(width, height, *camera, &self.panel.stereo);
        // The stylus, or the probe.
        let primary_down = response.is_pointer_button_down_on()
            && ui.input(|i| i.pointer.button_down(egui::PointerButton::Primary));
        let dy = ui.input(
            |i| match (i.pointer.press_origin(), i.pointer.latest_pos()) {
                (Some(a), Some(b)) => f64::from(b.y - a.y),
                _ => 0.0,
            },
        );
        let hit = response.hover_pos().and_then(|pos| {
            let px = (pos - rect.min) * ppp;
            let (origin, dir) = pick_ray(&desc, f64::from(px.x), f64::from(px.y));
            self.prepared
                .caster
                .cast(origin, dir, 1e5)
                .map(|hit| (hit.point, dir))
        });
        if probe_held {
            let shift = ui.input(|i| i.modifiers.shift);
            self.ultrasound
                .mouse(hit.map(|h| h.0), primary_down, shift, dy, 0.0);
        } else {
            self.stylus.set_dragging(primary_down);
            if primary_down {
                self.stylus.drag_to(dy);
            }
            if let Some((point, dir)) = hit {
                self.stylus.hover(point, dir);
            }
        }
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

    fn overlay(
        &self,
        ui: &mut egui::Ui,
        rect: egui::Rect,
        s: &Snapshot,
        desc: &FrameDesc,
        actions: &mut Vec<PanelAction>,
    ) {
        let banner = egui::Rect::from_min_size(
            rect.min + egui::vec2(12.0, 12.0),
            egui::vec2(rect.width() - 24.0, 60.0),
        );
        let shown = if s.metrics.finished() {
            &s.metrics
        } else {
            self.last_outcome.as_ref().unwrap_or(&s.metrics)
        };
        ui.scope_builder(egui::UiBuilder::new().max_rect(banner), |ui| {
            if panels::outcome_banner(ui, shown) {
                actions.push(PanelAction::NewAttempt);
            }
        });
        // The device status, above the two lines of the HUD text.
        let badge = egui::Rect::from_min_size(
            rect.left_bottom() + egui::vec2(12.0, -90.0),
            egui::vec2((rect.width() - 24.0).max(0.0), 32.0),
        );
        ui.scope_builder(egui::UiBuilder::new().max_rect(badge), |ui| {
            panels::device_badge(ui, &self.panel.readout.device_status);
        });
        self.probe_overlay(ui, rect, desc);
        let press = self.stylus.hand_depth_mm() + HOVER_STANDOFF_MM;
        let shown = format!("{} · {} detail", desc.stereo.name(), self.quality);
        let text = panels::hud_text(&self.panel.readout, press, &shown, self.fps);
        ui.painter().text(
            rect.left_bottom() + egui::vec2(12.0, -12.0),
            egui::Align2::LEFT_BOTTOM,
            text,
            egui::FontId::proportional(14.0),
            egui::Color32::from_gray(235),
        );
    }
}

impl Trainer {
    /// The probe's image plane in the 3D view (mono only): its face on the skin and the
    /// plane down to the image's depth, translucent.
    fn probe_overlay(&self, ui: &egui::Ui, rect: egui::Rect, desc: &FrameDesc) {
        let Some(Ok(shown)) = &self.ultrasound.shown else {
            return;
        };
        if desc.stereo != clem_render::StereoMode::Mono {
            return;
        }
        let ppp = ui.ctx().pixels_per_point();
        let (ew, eh) = desc.eye_size();
        let eye = desc.eye_view(clem_render::Eye::Centre);
        let pose = &shown.pose;
        let half = 0.5 * f64::from(crate::ultrasound_view::IMAGE_PX) * shown.mm_per_px;
        let depth = f64::from(crate::ultrasound_view::IMAGE_PX) * shown.mm_per_px;
        let corners = [
            pose.point(-half, 0.0, 0.0),
            pose.point(half, 0.0, 0.0),
            pose.point(half, depth, 0.0),
            pose.point(-half, depth, 0.0),
        ];
        let on_screen: Option<Vec<egui::Pos2>> = corners
            .iter()
            .map(|p| {
                eye.project_px(*p, ew, eh)
                    .map(|q| rect.min + egui::vec2(q.x as f32, q.y as f32) / ppp)
            })
            .collect();
        let Some(points) = on_screen else {
            return;
        };
        let colour = if self.ultrasound.active {
            egui::Color32::from_rgb(90, 200, 255)
        } else {
            egui::Color32::from_rgb(150, 170, 190)
        };
        ui.painter().add(egui::Shape::convex_polygon(
            points.clone(),
            colour.gamma_multiply(0.18),
            egui::Stroke::new(1.0, colour.gamma_multiply(0.6)),
        ));
        ui.painter()
            .line_segment([points[0], points[1]], egui::Stroke::new(4.0, colour));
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

/// The shortest interval between two device status lines on stderr.
const STATUS_LINE_EVERY: Duration = Duration::from_secs(1);

/// Wheel notches this frame (positive: wheel turned up / away from the user).
fn wheel_notches(i: &egui::InputState) -> f64 {
    i.events
        .iter()
        .map(|e| match e {
            egui::Event::MouseWheel { unit, delta, .. } => {
                let d = f64::from(delta.x + delta.y);
                match unit {
                    egui::MouseWheelUnit::Point => d / 50.0,
                    egui::MouseWheelUnit::Line => d,
                    egui::MouseWheelUnit::Page => d * 10.0,
                }
            }
            _ => 0.0,
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_display_is_one_clear_line() {
        let e = check_display(None, Some(OsStr::new(""))).unwrap_err();
        let m = e.to_string();
        if cfg!(target_os = "linux") {
            assert!(!m.contains('\n'));
            assert!(m.contains("no display"), "{m}");
            assert!(m.contains("clem render --out FILE.png"), "{m}");
            assert!(m.contains("clem sim --headless --script FILE"), "{m}");
        }
        assert!(check_display(Some(OsStr::new(":99")), None).is_ok());
        assert!(check_display(None, Some(OsStr::new("wayland-0"))).is_ok());
    }

    #[test]
    fn the_status_interval_comes_from_the_environment_or_is_refused_in_one_line() {
        assert_eq!(status_every_from_env(None).unwrap(), None);
        assert_eq!(status_every_from_env(Some(OsStr::new(""))).unwrap(), None);
        assert_eq!(
            status_every_from_env(Some(OsStr::new("2.5"))).unwrap(),
            Some(Duration::from_millis(2500))
        );
        for bad in ["0", "-1", "ten", "inf"] {
            let m = status_every_from_env(Some(OsStr::new(bad)))
                .unwrap_err()
                .to_string();
            assert!(m.contains(STATUS_EVERY_ENV) && m.contains(bad), "{m}");
        }
    }

    #[test]
    fn options_refuse_a_scene_and_a_ct_together() {
        let o = TrainerOptions {
            scene: Some("a".into()),
            ct: Some("b".into()),
            ..TrainerOptions::default()
        };
        assert!(o.scene_source().is_err());
        assert_eq!(
            TrainerOptions::default().scene_source().unwrap(),
            SceneSource::Builtin
        );
        let missing = TrainerOptions {
            scene: Some("/nonexistent/scene".into()),
            ..TrainerOptions::default()
        };
        assert!(
            missing
                .scene_source()
                .unwrap_err()
                .to_string()
                .contains("scene.toml")
        );
    }
}
