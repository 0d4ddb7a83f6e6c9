//! The trainer window: [`run_trainer`] and the eframe app behind it.

use crate::device::{DeviceChoice, PendingDevice};
use crate::loading::{Loader, SceneSource};
use crate::material::{FINGER_SET, MaterialChoice, NEEDLE_SET, choose_materials};
use crate::panels;
use crate::recording::RecordsOptions;
use crate::replay::ReplaySource;
use crate::trainer::Trainer;
use anyhow::{Context, Result, anyhow, bail};
use clem_haptics::DeviceModel;
use clem_records::Location;
use clem_render::{QualityChoice, StereoMode};
use clem_sim::SessionConfig;
use eframe::egui;
use eframe::egui_wgpu;
use std::ffi::OsStr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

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
    /// The frame's detail: `Auto` draws lighter on a CPU rasteriser ([`clem_render::Quality::resolve`]).
    pub quality: QualityChoice,
    /// Start by replaying this session log (it must have been recorded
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
                if !dir.join(clem_scene::SCENE_FILE).is_file() {
                    bail!(
                        "{} is not a scene folder (it has no {})",
                        dir.display(),
                        clem_scene::SCENE_FILE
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
/// The device is opened first: one that cannot be opened (a UDP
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
                Some(Err(e)) => self.stage = Stage::Failed(format!("{e:#}")),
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
