//! The side panel: deformation model, view (skin opacity, stereo, tissues), procedure metrics,
//! the force plot; the outcome banner and the loading screen.
//!
//! Everything here draws into a `&mut egui::Ui` from plain data ([`PanelState`]) and reports
//! what the user asked for as [`PanelAction`]s, so it renders without a window (the
//! `egui_kittest` snapshot tests in `tests/panels.rs`).

use crate::plot::ForcePlot;
use crate::status::DeviceStatus;
use clem_anatomy::TissueRole;
use clem_haptics::ServoStats;
use clem_render::{Camera, StereoMode, StereoRig};
use clem_sim::{Metrics, Outcome, SkinMechanics, ToolMode};
use eframe::egui;
use egui::{Color32, RichText};

/// The deformation model's parameters as edited in the panel: the continuum (K0) profile of
/// the needle and of the fingertip (λ, contact radius a, cut-off radius R, mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelParams {
    /// Needle: decay length λ, mm.
    pub needle_lambda_mm: f64,
    /// Needle: contact radius a, mm.
    pub needle_contact_radius_mm: f64,
    /// Needle: cut-off radius R, mm.
    pub needle_radius_mm: f64,
    /// Finger: decay length λ, mm.
    pub finger_lambda_mm: f64,
    /// Finger: contact radius a, mm.
    pub finger_contact_radius_mm: f64,
    /// Finger: cut-off radius R, mm.
    pub finger_radius_mm: f64,
    /// The foundation stiffness E/L0, N/mm³ (not edited; shown for the stiffness).
    pub foundation_n_per_mm3: f64,
}

impl ModelParams {
    /// The parameters of these mechanics.
    pub fn from_mechanics(m: &SkinMechanics) -> Self {
        use clem_model::Profile as _;
        Self {
            needle_lambda_mm: m.needle.lambda_mm(),
            needle_contact_radius_mm: m.needle.contact_radius_mm(),
            needle_radius_mm: m.needle.radius_mm(),
            finger_lambda_mm: m.finger.lambda_mm(),
            finger_contact_radius_mm: m.finger.contact_radius_mm(),
            finger_radius_mm: m.finger.radius_mm(),
            foundation_n_per_mm3: m.foundation_n_per_mm3,
        }
    }

    /// The mechanics these parameters describe, or why they are not valid.
    pub fn to_mechanics(&self) -> Result<SkinMechanics, String> {
        let needle = clem_model::ContinuumProfile::new(
            self.needle_lambda_mm,
            self.needle_contact_radius_mm,
            self.needle_radius_mm,
        )
        .map_err(|e| format!("needle profile: {e}"))?;
        let finger = clem_model::ContinuumProfile::new(
            self.finger_lambda_mm,
            self.finger_contact_radius_mm,
            self.finger_radius_mm,
        )
        .map_err(|e| format!("finger profile: {e}"))?;
        Ok(SkinMechanics {
            needle,
            finger,
            foundation_n_per_mm3: self.foundation_n_per_mm3,
        })
    }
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

/// What the procedure panel shows, taken from one servo snapshot and the servo's statistics.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Readout {
    /// Needle or finger.
    pub mode: ToolMode,
    /// Depth of the tip past the skin, mm.
    pub depth_mm: f64,
    /// |force| on the tool, N.
    pub force_n: f64,
    /// The axial force on the needle (negative resists), or the finger's normal force, N.
    pub axial_n: f64,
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
    /// The model parameters being edited.
    pub model: ModelParams,
    /// The parameters in use.
    pub applied: ModelParams,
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
}

impl PanelState {
    /// The panel for these mechanics and tissues, with everything at its default.
    pub fn new(mechanics: &SkinMechanics, tissues: Vec<TissueToggle>) -> Self {
        let model = ModelParams::from_mechanics(mechanics);
        Self {
            model,
            applied: model,
            model_error: None,
            skin_opacity: 1.0,
            stereo: StereoSettings::default(),
            tissues,
            readout: Readout::default(),
            plot: ForcePlot::default(),
        }
    }
}

/// What the user asked for in the panels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PanelAction {
    /// Use the edited model parameters (rebuilds the skin's deformer and the session).
    ApplyModel,
    /// Start a new attempt (a new session; the needle is withdrawn).
    NewAttempt,
    /// Back to the starting view.
    ResetCamera,
    /// Engage (`true`) or release the servo's emergency stop.
    EmergencyStop(bool),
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

/// The deformation model and its parameters, with Apply and Revert.
pub fn model_section(ui: &mut egui::Ui, state: &mut PanelState, actions: &mut Vec<PanelAction>) {
    ui.label("Continuum (K0) profile: w(r) = K0(max(r,a)/λ) / K0(a/λ) for r ≤ R");
    let m = &mut state.model;
    egui::Grid::new("model_grid")
        .num_columns(3)
        .spacing([8.0, 4.0])
        .show(ui, |ui| {
            ui.label("");
            ui.label(RichText::new("needle").strong());
            ui.label(RichText::new("finger").strong());
            ui.end_row();
            let row = |ui: &mut egui::Ui, name: &str, a: &mut f64, b: &mut f64, lo: f64| {
                ui.label(name);
                ui.add(mm_value(a, lo, 100.0));
                ui.add(mm_value(b, lo, 100.0));
                ui.end_row();
            };
            row(
                ui,
                "λ decay length",
                &mut m.needle_lambda_mm,
                &mut m.finger_lambda_mm,
                0.1,
            );
            row(
                ui,
                "a contact radius",
                &mut m.needle_contact_radius_mm,
                &mut m.finger_contact_radius_mm,
                0.01,
            );
            row(
                ui,
                "R cut-off radius",
                &mut m.needle_radius_mm,
                &mut m.finger_radius_mm,
                1.0,
            );
        });
    match state.model.to_mechanics() {
        Ok(mech) => {
            let k = mech.needle_stiffness_n_per_mm();
            ui.label(format!(
                "skin stiffness: needle {:.3} N/mm, finger {:.3} N/mm (E/L0 = {} N/mm³)",
                k,
                mech.finger_stiffness_n_per_mm(),
                state.model.foundation_n_per_mm3
            ));
        }
        Err(e) => {
            ui.colored_label(Color32::from_rgb(230, 80, 60), e);
        }
    }
    let changed = state.model != state.applied;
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
            state.model = state.applied;
            state.model_error = None;
        }
        if changed {
            ui.label("not applied yet");
        }
    });
    if let Some(e) = &state.model_error {
        ui.colored_label(Color32::from_rgb(230, 80, 60), e);
    }
    ui.small("Apply restarts the session: the needle's stiffness and the drawn dent come from the same profile.");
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
                "force",
                format!("{:.2} N (axial {:+.2} N)", r.force_n, r.axial_n),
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
