//! The side panel: deformation model, view (skin opacity, stereo, tissues), procedure metrics,
//! the force plot; the outcome banner and the loading screen.
//!
//! Everything here draws into a `&mut egui::Ui` from plain data ([`PanelState`]) and reports
//! what the user asked for as [`PanelAction`]s, so it renders without a window (the
//! `egui_kittest` snapshot tests in `tests/panels.rs`).

use crate::history::{HistoryState, history_section};
use crate::plot::ForcePlot;
use crate::status::DeviceStatus;
use clem_geom::DVec3;
use clem_haptics::ServoStats;
use clem_model::AnyProfile;
use clem_render::{Camera, StereoMode, StereoRig};
use clem_scene::{Scene, TissueRole};
use clem_sim::{Metrics, Outcome, SkinMechanics, ToolMaterial, ToolMode, TraceRow};
use eframe::egui;
use egui::{Color32, RichText};

/// The skin's parameter sets as chosen in the panel: one for the needle and one for the
/// fingertip, each with its model (C-LEM or continuum), its stiffness and its source, from the
/// sets on offer (the shipped two and a `--params` file's).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelChoice {
    /// The sets on offer.
    pub available: Vec<ToolMaterial>,
    /// The needle's, an index into `available`.
    pub needle: usize,
    /// The finger's, an index into `available`.
    pub finger: usize,
    /// What the haptic mapping does on the device, e.g. "on Geomagic Touch (nominal): needle
    /// forces × 1.00, finger × 0.46 of the tissue's".
    pub mapping: String,
}

impl ModelChoice {
    /// The choice of `mechanics`' two sets, with `more` on offer as well.
    pub fn new(mechanics: &SkinMechanics, more: &[ToolMaterial]) -> Self {
        let mut available: Vec<ToolMaterial> = Vec::new();
        for m in [&mechanics.needle, &mechanics.finger]
            .into_iter()
            .chain(more)
        {
            if !available.contains(m) {
                available.push(m.clone());
            }
        }
        let index = |m: &ToolMaterial| available.iter().position(|a| a == m).unwrap_or(0);
        Self {
            needle: index(&mechanics.needle),
            finger: index(&mechanics.finger),
            available,
            mapping: String::new(),
        }
    }

    /// The mechanics of the chosen sets.
    pub fn to_mechanics(&self) -> anyhow::Result<SkinMechanics> {
        let get = |i: usize| {
            self.available
                .get(i)
                .cloned()
                .ok_or_else(|| anyhow::anyhow!("no parameter set {i}"))
        };
        Ok(SkinMechanics {
            needle: get(self.needle)?,
            finger: get(self.finger)?,
        })
    }

    /// Whether the same sets are chosen as in `other`.
    pub fn same_sets(&self, other: &Self) -> bool {
        self.needle == other.needle && self.finger == other.finger
    }
}

/// One line on a set: its name, model and parameters, and its stiffness.
pub fn describe_set(m: &ToolMaterial) -> String {
    use clem_model::Profile as _;
    let shape = match &m.profile {
        AnyProfile::Clem(p) => format!(
            "C-LEM α {:.4}, C1 {:.4}, C2 {:.3}",
            p.alpha(),
            p.c1(),
            p.c2()
        ),
        AnyProfile::Continuum(p) => format!(
            "continuum λ {:.2} mm, a {:.2} mm",
            p.lambda_mm(),
            p.contact_radius_mm()
        ),
    };
    format!(
        "{}: {shape}, R {:.0} mm; {:.3} N/mm",
        m.set,
        m.profile.radius_mm(),
        m.stiffness_n_per_mm
    )
}

/// Stereo settings: the layout and the physical rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoSettings {
    /// Mono, anaglyph, side-by-side or top-bottom.
    pub mode: StereoMode,
    /// Real scale: project for the physical screen and viewer below (zoom then has no
    /// effect); otherwise a virtual rig fitted to the camera with this eye separation.
    pub real_scale: bool,
    /// Width of the 3D view's picture on the display, mm.
    pub screen_width_mm: f64,
    /// Distance from the eyes to the display, mm.
    pub viewing_distance_mm: f64,
    /// Interpupillary distance, mm.
    pub eye_separation_mm: f64,
}

impl Default for StereoSettings {
    fn default() -> Self {
        let rig = StereoRig::default();
        Self {
            mode: StereoMode::Mono,
            real_scale: false,
            screen_width_mm: rig.screen_width_mm,
            viewing_distance_mm: rig.viewing_distance_mm,
            eye_separation_mm: rig.eye_separation_mm,
        }
    }
}

impl StereoSettings {
    /// The rig for a view of this width/height `aspect` seen through `camera`.
    pub fn rig(&self, camera: &Camera, aspect: f64) -> StereoRig {
        let aspect = if aspect.is_finite() && aspect > 0.0 {
            aspect
        } else {
            1.0
        };
        let sep = self.eye_separation_mm.max(0.0);
        if self.real_scale {
            StereoRig {
                screen_width_mm: self.screen_width_mm.max(1.0),
                screen_height_mm: self.screen_width_mm.max(1.0) / aspect,
                viewing_distance_mm: self.viewing_distance_mm.max(1.0),
                eye_separation_mm: sep,
            }
        } else {
            StereoRig::fitted(camera, aspect, sep)
        }
    }
}

/// One tissue's visibility.
#[derive(Debug, Clone, PartialEq)]
pub struct TissueToggle {
    /// Its name in the scene.
    pub name: String,
    /// Its role.
    pub role: TissueRole,
    /// Whether it is drawn.
    pub visible: bool,
}

impl TissueToggle {
    /// A toggle for each of the scene's tissues, in its order, all drawn.
    pub fn all_visible(scene: &Scene) -> Vec<Self> {
        scene
            .tissues
            .iter()
            .map(|t| Self {
                name: t.name.clone(),
                role: t.role,
                visible: true,
            })
            .collect()
    }
}

/// What the procedure panel (and the HUD) shows, taken from one servo snapshot, the servo's
/// latest state (the force the device renders) and its statistics.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Readout {
    /// Needle or finger.
    pub mode: ToolMode,
    /// Depth of the tip past the skin, mm.
    pub depth_mm: f64,
    /// |force| the device is commanded, after the haptic mapping and the servo's safety, N.
    pub force_n: f64,
    /// That rendered force along the tool's axis, N, positive against the motion (resisting
    /// the needle's insertion; the skin pushing the finger back): the force trace's
    /// `rendered_force_n`.
    pub axial_n: f64,
    /// The tissue's force along the same axis, N (before the mapping and the device's
    /// limits): the force trace's `force_n`.
    pub tissue_force_n: f64,
    /// Whether the needle is through the skin.
    pub inserted: bool,
    /// Whether the skin is dented (tenting or palpation).
    pub in_contact: bool,
    /// The tissue at the needle tip.
    pub tip_tissue: Option<TissueRole>,
    /// The session's metrics.
    pub metrics: Metrics,
    /// The servo's statistics (`None` before the first report).
    pub servo: Option<ServoStats>,
    /// Whether the emergency stop is engaged.
    pub emergency_stop: bool,
    /// The device's name.
    pub device: String,
    /// What the device is doing.
    pub device_status: DeviceStatus,
    /// CPU time of the last frame (deform + upload + UI + render encoding), ms.
    pub frame_ms: f64,
    /// Skin vertices uploaded in the last frame.
    pub uploaded_vertices: usize,
}

/// Everything the side panel shows and edits.
#[derive(Debug, Clone, PartialEq)]
pub struct PanelState {
    /// The parameter sets being chosen.
    pub model: ModelChoice,
    /// The sets in use.
    pub applied: ModelChoice,
    /// Why the last "Apply" was refused.
    pub model_error: Option<String>,
    /// Skin opacity, 0..1 (0.3 shows the vessels).
    pub skin_opacity: f32,
    /// Stereo.
    pub stereo: StereoSettings,
    /// Tissue visibility, in scene order.
    pub tissues: Vec<TissueToggle>,
    /// The procedure's numbers.
    pub readout: Readout,
    /// Force against depth.
    pub plot: ForcePlot,
    /// The trainee and their records.
    pub history: HistoryState,
}

impl PanelState {
    /// The panel for these mechanics and tissues, with everything at its default.
    pub fn new(mechanics: &SkinMechanics, tissues: Vec<TissueToggle>) -> Self {
        let model = ModelChoice::new(mechanics, &[]);
        Self {
            applied: model.clone(),
            model,
            model_error: None,
            skin_opacity: 1.0,
            stereo: StereoSettings::default(),
            tissues,
            readout: Readout::default(),
            plot: ForcePlot::default(),
            history: HistoryState::default(),
        }
    }
}

/// What the user asked for in the panels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PanelAction {
    /// Use the chosen parameter sets (rebuilds the skin's deformer and the session).
    ApplyModel,
    /// Start a new attempt (a new session; the needle is withdrawn).
    NewAttempt,
    /// Back to the starting view.
    ResetCamera,
    /// Engage (`true`) or release the servo's emergency stop.
    EmergencyStop(bool),
    /// The trainee field was changed (the name is in [`HistoryState::trainee_edit`]).
    TraineeChanged,
    /// Replay the recorded procedure with this id.
    Replay(i64),
}

/// The whole side panel's contents, top to bottom.
pub fn side_panel(ui: &mut egui::Ui, state: &mut PanelState) -> Vec<PanelAction> {
    let mut actions = Vec::new();
    egui::ScrollArea::vertical()
        .auto_shrink([false, false])
        .show(ui, |ui| {
            ui.heading("Subclavian puncture");
            section(ui, "Procedure", |ui| {
                metrics_section(ui, &state.readout, &mut actions)
            });
            section(ui, "Force against depth", |ui| state.plot.show(ui, 150.0));
            section(ui, "Trainee and records", |ui| {
                history_section(ui, &mut state.history, &mut actions)
            });
            section(ui, "View", |ui| view_section(ui, state, &mut actions));
            section(ui, "Deformation model", |ui| {
                model_section(ui, state, &mut actions)
            });
            section(ui, "Controls", controls_help);
        });
    actions
}

fn section(ui: &mut egui::Ui, title: &str, add: impl FnOnce(&mut egui::Ui)) {
    egui::CollapsingHeader::new(title)
        .default_open(true)
        .show(ui, add);
}

/// The parameter sets of the needle and the finger (each with its model, stiffness and
/// source), the haptic mapping, with Apply and Revert.
pub fn model_section(ui: &mut egui::Ui, state: &mut PanelState, actions: &mut Vec<PanelAction>) {
    let m = &mut state.model;
    let names: Vec<String> = m
        .available
        .iter()
        .map(|a| format!("{} ({})", a.set, a.model_name()))
        .collect();
    for (label, chosen) in [("needle", &mut m.needle), ("finger", &mut m.finger)] {
        ui.horizontal(|ui| {
            let caption = ui.label(format!("{label} set"));
            egui::ComboBox::from_id_salt(label)
                .selected_text(names.get(*chosen).cloned().unwrap_or_default())
                .show_ui(ui, |ui| {
                    for (i, name) in names.iter().enumerate() {
                        ui.selectable_value(chosen, i, name);
                    }
                })
                .response
                .labelled_by(caption.id);
        });
        if let Some(set) = m.available.get(*chosen) {
            ui.label(describe_set(set));
            ui.small(&set.source);
        }
    }
    if !m.mapping.is_empty() {
        ui.label(format!("forces {}", m.mapping));
    }
    let changed = !state.model.same_sets(&state.applied);
    ui.horizontal(|ui| {
        if ui
            .add_enabled(changed, egui::Button::new("Apply"))
            .on_hover_text("rebuild the skin's deformer and start a new session with these")
            .clicked()
        {
            actions.push(PanelAction::ApplyModel);
        }
        if ui
            .add_enabled(changed, egui::Button::new("Revert"))
            .clicked()
        {
            state.model.needle = state.applied.needle;
            state.model.finger = state.applied.finger;
            state.model_error = None;
        }
        if changed {
            ui.label("not applied yet");
        }
    });
    if let Some(e) = &state.model_error {
        ui.colored_label(Color32::from_rgb(230, 80, 60), e);
    }
    ui.small("Apply restarts the session: each tool's force and drawn dent come from one set.");
}

fn mm_value(v: &mut f64, lo: f64, hi: f64) -> egui::DragValue<'_> {
    egui::DragValue::new(v)
        .range(lo..=hi)
        .speed(0.01 * (hi - lo).max(1.0) / 10.0)
        .max_decimals(3)
        .suffix(" mm")
}

/// Skin opacity, stereo mode and rig, tissue visibility, camera reset.
pub fn view_section(ui: &mut egui::Ui, state: &mut PanelState, actions: &mut Vec<PanelAction>) {
    ui.add(
        egui::Slider::new(&mut state.skin_opacity, 0.0..=1.0)
            .text("skin opacity")
            .fixed_decimals(2),
    );
    let st = &mut state.stereo;
    egui::ComboBox::from_label("stereo")
        .selected_text(st.mode.name())
        .show_ui(ui, |ui| {
            for mode in [
                StereoMode::Mono,
                StereoMode::Anaglyph,
                StereoMode::SideBySide,
                StereoMode::TopBottom,
            ] {
                ui.selectable_value(&mut st.mode, mode, mode.name());
            }
        });
    ui.checkbox(&mut st.real_scale, "real scale (physical screen)");
    egui::Grid::new("rig_grid").num_columns(2).show(ui, |ui| {
        ui.add_enabled_ui(st.real_scale, |ui| ui.label("view width on screen"));
        ui.add_enabled(
            st.real_scale,
            mm_value(&mut st.screen_width_mm, 50.0, 3000.0),
        );
        ui.end_row();
        ui.add_enabled_ui(st.real_scale, |ui| ui.label("viewing distance"));
        ui.add_enabled(
            st.real_scale,
            mm_value(&mut st.viewing_distance_mm, 100.0, 3000.0),
        );
        ui.end_row();
        ui.label("eye separation");
        ui.add(mm_value(&mut st.eye_separation_mm, 0.0, 90.0));
        ui.end_row();
    });
    ui.separator();
    ui.label("tissues");
    ui.horizontal_wrapped(|ui| {
        for t in &mut state.tissues {
            ui.checkbox(&mut t.visible, t.name.replace('_', " "));
        }
    });
    if ui.button("Reset camera (R)").clicked() {
        actions.push(PanelAction::ResetCamera);
    }
}

/// Outcome, attempts, depth, tissue at the tip, force, servo timing; New attempt and the
/// emergency stop.
pub fn metrics_section(ui: &mut egui::Ui, r: &Readout, actions: &mut Vec<PanelAction>) {
    let m = &r.metrics;
    egui::Grid::new("metrics_grid")
        .num_columns(2)
        .spacing([12.0, 3.0])
        .show(ui, |ui| {
            let row = |ui: &mut egui::Ui, k: &str, v: String| {
                ui.label(k);
                ui.label(v);
                ui.end_row();
            };
            row(
                ui,
                "tool",
                match r.mode {
                    ToolMode::Needle => "needle".to_owned(),
                    ToolMode::Palpate => "finger (palpation)".to_owned(),
                },
            );
            row(ui, "outcome", outcome_text(m.outcome()).to_owned());
            row(ui, "score", format!("{:.0}", m.score()));
            row(
                ui,
                "attempts",
                format!("{} ({} redirections)", m.attempts, m.redirections),
            );
            let state = if r.inserted {
                "inserted"
            } else if r.in_contact {
                "pressing the skin"
            } else {
                "outside"
            };
            row(ui, "needle", state.to_owned());
            row(
                ui,
                "depth",
                format!("{:.1} mm (max {:.1} mm)", r.depth_mm, m.max_depth_mm),
            );
            row(
                ui,
                "tissue at tip",
                r.tip_tissue.map_or("—", TissueRole::name).to_owned(),
            );
            row(
                ui,
                "rendered force",
                format!("{:.2} N (axial {:+.2} N)", r.force_n, r.axial_n),
            );
            row(
                ui,
                "tissue force",
                format!("{:+.2} N along the axis", r.tissue_force_n),
            );
            if let Some(t) = m.time_to_flashback_s() {
                row(ui, "time to flashback", format!("{t:.1} s"));
            }
            if let Some(a) = m.angle_to_skin_deg {
                row(ui, "angle to skin", format!("{a:.0}°"));
            }
            if let Some(a) = m.angle_to_notch_deg {
                row(ui, "angle to notch", format!("{a:.0}°"));
            }
            row(ui, "device", r.device.clone());
            ui.label("device state");
            ui.colored_label(status_colour(&r.device_status), r.device_status.to_string());
            ui.end_row();
            match &r.servo {
                Some(s) => {
                    row(ui, "servo rate", format!("{:.0} Hz", s.rate_hz));
                    row(
                        ui,
                        "period error p99",
                        format!("{:.0} µs", s.period_error_p99_us),
                    );
                    row(ui, "overruns", format!("{}", s.overruns));
                }
                None => row(ui, "servo", "starting".to_owned()),
            }
            row(
                ui,
                "frame (CPU)",
                format!(
                    "{:.1} ms, {} skin vertices",
                    r.frame_ms, r.uploaded_vertices
                ),
            );
        });
    ui.horizontal(|ui| {
        if ui.button("New attempt").clicked() {
            actions.push(PanelAction::NewAttempt);
        }
        let (text, engage) = if r.emergency_stop {
            ("Release stop", false)
        } else {
            ("Emergency stop", true)
        };
        let button = egui::Button::new(RichText::new(text).color(Color32::WHITE))
            .fill(Color32::from_rgb(170, 30, 30));
        if ui.add(button).clicked() {
            actions.push(PanelAction::EmergencyStop(engage));
        }
    });
}

/// The colour a device status is shown in: green when fine, amber for a warning, red when the
/// force is off.
pub fn status_colour(status: &DeviceStatus) -> Color32 {
    match status.severity() {
        0 => Color32::from_rgb(90, 200, 110),
        1 => Color32::from_rgb(240, 180, 50),
        _ => Color32::from_rgb(240, 80, 60),
    }
}

/// The device status in the 3D view (the HUD): "device: ok", "device: stale (no pose for
/// 2.0 s)", "device: tripped: pose jump", "device: emergency stop", on a dark plate with the
/// status's colour.
pub fn device_badge(ui: &mut egui::Ui, status: &DeviceStatus) -> egui::Response {
    egui::Frame::new()
        .fill(Color32::from_black_alpha(170))
        .stroke(egui::Stroke::new(1.5, status_colour(status)))
        .inner_margin(egui::Margin::symmetric(8, 4))
        .corner_radius(4)
        .show(ui, |ui| {
            ui.label(
                RichText::new(format!("device: {status}"))
                    .color(status_colour(status))
                    .strong(),
            )
        })
        .inner
}

/// The forces the readout shows, `(force_n, axial_n, tissue_force_n)` (see [`Readout`]): the
/// magnitude of what the device is commanded (`commanded_n`, from the servo's latest state)
/// and, from the newest row of the force trace, the rendered and the tissue's force along the
/// tool's axis (zero before the first row).
pub fn shown_forces(commanded_n: DVec3, felt: Option<&TraceRow>) -> (f64, f64, f64) {
    (
        commanded_n.length(),
        felt.map_or(0.0, |r| r.rendered_force_n),
        felt.map_or(0.0, |r| r.force_n),
    )
}

/// The HUD's two lines over the 3D view: the tool and its state, the hand's press, the force
/// the device renders (`r.force_n`, after the mapping and the safety: what the trainee feels),
/// the stereo mode and the frame rate; then the controls.
pub fn hud_text(r: &Readout, hand_mm: f64, stereo: &str, fps: f64) -> String {
    let mode = match r.mode {
        ToolMode::Needle => "needle",
        ToolMode::Palpate => "finger (palpation)",
    };
    let state = if r.inserted {
        format!("inserted {:.1} mm", r.depth_mm)
    } else if r.in_contact {
        format!("pressing {:.1} mm", r.depth_mm.max(0.0))
    } else {
        "hovering".to_owned()
    };
    format!(
        "{mode} · {state} · hand {hand_mm:.1} mm · {:.1} N · {stereo} · {fps:.1} fps ({:.0} ms CPU)\n\
         hover: aim · left-drag down / Shift+wheel / Down, Up: press · P: needle/finger · W: withdraw · right-drag / Left, Right: orbit · R: reset view",
        r.force_n, r.frame_ms
    )
}

/// A person's words for an outcome.
pub fn outcome_text(o: Outcome) -> &'static str {
    match o {
        Outcome::Success => "success: vein reached",
        Outcome::ArterialPuncture => "arterial puncture",
        Outcome::Pneumothorax => "pneumothorax",
        Outcome::NoTarget => "in progress",
        Outcome::Aborted => "aborted",
    }
}

/// The outcome banner (green for a success, red for a complication, grey when aborted);
/// nothing while the attempt is in progress. True when "New attempt" was clicked.
pub fn outcome_banner(ui: &mut egui::Ui, m: &Metrics) -> bool {
    let outcome = m.outcome();
    let (fill, title, detail) = match outcome {
        Outcome::Success => (
            Color32::from_rgb(30, 130, 60),
            "Success".to_owned(),
            format!(
                "flashback: the subclavian vein is reached · score {:.0}{}",
                m.score(),
                m.time_to_flashback_s()
                    .map_or(String::new(), |t| format!(" · {t:.1} s"))
            ),
        ),
        Outcome::ArterialPuncture => (
            Color32::from_rgb(170, 30, 30),
            "Complication".to_owned(),
            "arterial puncture: the subclavian artery was entered".to_owned(),
        ),
        Outcome::Pneumothorax => (
            Color32::from_rgb(170, 30, 30),
            "Complication".to_owned(),
            "pneumothorax: the needle entered the pleura".to_owned(),
        ),
        Outcome::Aborted => (
            Color32::from_rgb(90, 90, 90),
            "Stopped".to_owned(),
            "the session was stopped".to_owned(),
        ),
        Outcome::NoTarget => return false,
    };
    let mut clicked = false;
    egui::Frame::new()
        .fill(fill)
        .inner_margin(10)
        .corner_radius(6)
        .show(ui, |ui| {
            ui.horizontal(|ui| {
                ui.label(RichText::new(title).heading().color(Color32::WHITE));
                ui.label(RichText::new(detail).color(Color32::WHITE));
                clicked = ui.button("New attempt").clicked();
            });
        });
    clicked
}

/// The controls, for the panel.
pub fn controls_help(ui: &mut egui::Ui) {
    for (k, v) in [
        ("hover", "the tip follows the skin under the cursor"),
        (
            "left-drag down, Shift+wheel, Down/Up",
            "press in / out along the view ray",
        ),
        ("P", "needle / finger (palpation)"),
        ("W or Esc", "withdraw the needle"),
        ("right-drag, Left/Right", "orbit"),
        ("middle-drag", "pan"),
        ("wheel", "zoom"),
        ("R", "reset the camera"),
        ("N", "new attempt"),
    ] {
        ui.horizontal_wrapped(|ui| {
            ui.label(RichText::new(k).strong());
            ui.label(v);
        });
    }
}

/// The loading screen: what is being built and for how long.
pub fn loading_screen(ui: &mut egui::Ui, what: &str, step: &str, elapsed_s: f64) {
    ui.vertical_centered(|ui| {
        ui.add_space(ui.available_height() * 0.35);
        ui.heading("clem — subclavian puncture trainer");
        ui.add_space(12.0);
        ui.add(egui::Spinner::new().size(24.0));
        ui.add_space(6.0);
        ui.label(RichText::new(what).strong());
        ui.label(format!("{step}  ({elapsed_s:.0} s)"));
    });
}

/// The error screen when the scene could not be loaded.
pub fn failure_screen(ui: &mut egui::Ui, message: &str) {
    ui.vertical_centered(|ui| {
        ui.add_space(ui.available_height() * 0.35);
        ui.heading("The scene could not be loaded");
        ui.colored_label(Color32::from_rgb(230, 80, 60), message);
    });
}
