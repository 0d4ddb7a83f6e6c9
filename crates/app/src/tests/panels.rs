//! Snapshot tests of the trainer's panels (egui_kittest on a wgpu adapter; Mesa's lavapipe or
//! llvmpipe where there is no GPU), and what clicking their buttons asks for.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::panels::{
    self, ModelChoice, PanelAction, PanelState, Readout, TissueToggle, controls_help, device_badge,
    loading_screen, metrics_section, model_section, outcome_banner, view_section,
};
use crate::plot::ForcePlot;
use crate::status::{DeviceMonitor, DeviceStatus};
use clem_haptics::{
    DeviceErrorKind, SafetyInputs, SafetyMode, SafetyStatus, ServoState, ServoStats,
};
use clem_model::ClemProfile;
use clem_scene::TissueRole;
use clem_sim::{Metrics, Outcome, SessionConfig, ToolMaterial, ToolMode, TraceEvent, TraceRow};
use eframe::egui;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;

fn tissues() -> Vec<TissueToggle> {
    [
        ("skin", TissueRole::Skin),
        ("subcutaneous_fat", TissueRole::Fat),
        ("pectoralis_major", TissueRole::Muscle),
        ("clavicle", TissueRole::Bone),
        ("first_rib", TissueRole::Bone),
        ("subclavian_vein", TissueRole::Vein),
        ("subclavian_artery", TissueRole::Artery),
        ("lung", TissueRole::Lung),
    ]
    .into_iter()
    .map(|(n, r)| TissueToggle {
        name: n.to_owned(),
        role: r,
        visible: r != TissueRole::Lung,
    })
    .collect()
}

/// A needle that has tented and punctured the skin and is in the pectoral muscle.
fn inserted_readout() -> Readout {
    Readout {
        mode: ToolMode::Needle,
        depth_mm: 18.4,
        force_n: 0.61,
        axial_n: 0.58,
        tissue_force_n: 0.58,
        inserted: true,
        in_contact: false,
        tip_tissue: Some(TissueRole::Muscle),
        metrics: Metrics {
            attempts: 1,
            first_contact_s: Some(2.0),
            max_depth_mm: 18.4,
            angle_to_skin_deg: Some(31.0),
            angle_to_notch_deg: Some(12.0),
            time_s: 6.5,
            ..Metrics::default()
        },
        servo: Some(ServoStats {
            ticks: 6500,
            rate_hz: 999.8,
            target_rate_hz: 1000.0,
            period_error_p50_us: 4.0,
            period_error_p99_us: 38.0,
            overruns: 0,
            ..ServoStats::default()
        }),
        emergency_stop: false,
        device: "virtual (mouse)".to_owned(),
        device_status: DeviceStatus::Ok,
        frame_ms: 7.5,
        uploaded_vertices: 1830,
    }
}

fn state() -> PanelState {
    let config = SessionConfig::shipped().unwrap();
    let mut s = PanelState::new(&config.skin, tissues());
    s.readout = inserted_readout();
    s.plot = tenting_plot();
    s
}

/// The servo's record of an insertion at 5 mm/s, one row per 1 kHz tick: the skin tents to
/// its 2 N puncture at about 6 mm, then friction and cutting.
fn tenting_plot() -> ForcePlot {
    let mut p = ForcePlot::new();
    for k in 0..4000u32 {
        let depth = 0.005 * f64::from(k);
        let force = if depth < 5.9 {
            0.34 * depth
        } else {
            0.3 + 0.02 * (depth - 5.9)
        };
        let event = match k {
            0 => Some(TraceEvent::SkinContact),
            1180 => Some(TraceEvent::Puncture(TissueRole::Skin)),
            _ => None,
        };
        p.push(&TraceRow {
            time_s: f64::from(k) * 1e-3,
            tool: Some(ToolMode::Needle),
            depth_mm: depth,
            force_n: force,
            rendered_force_n: force,
            tissue: (depth >= 5.9).then_some(TissueRole::Fat),
            events: [event, None],
        });
    }
    p
}

#[test]
fn side_panel_snapshot() {
    let mut state = state();
    let mut harness = Harness::builder()
        .with_size(egui::vec2(380.0, 1280.0))
        .build_ui(|ui| {
            let _ = panels::side_panel(ui, &mut state);
        });
    harness.run();
    harness.snapshot("side_panel");
}

#[test]
fn metrics_section_snapshot_and_buttons() {
    let readout = inserted_readout();
    let mut actions = Vec::new();
    let mut harness = Harness::builder()
        .with_size(egui::vec2(360.0, 450.0))
        .build_ui(|ui| metrics_section(ui, &readout, &mut actions));
    harness.run();
    harness.snapshot("metrics_section");
    harness.get_by_label("New attempt").click();
    harness.run();
    harness.get_by_label("Emergency stop").click();
    harness.run();
    drop(harness);
    assert!(actions.contains(&PanelAction::NewAttempt), "{actions:?}");
    assert!(
        actions.contains(&PanelAction::EmergencyStop(true)),
        "{actions:?}"
    );
}

#[test]
fn model_section_snapshot() {
    let mut state = state();
    let mut actions = Vec::new();
    let mut harness = Harness::builder()
        .with_size(egui::vec2(380.0, 220.0))
        .build_ui(|ui| model_section(ui, &mut state, &mut actions));
    harness.run();
    harness.snapshot("model_section");
    // Apply is offered only once a parameter differs from the one in use.
    harness.get_by_label("Apply").click();
    harness.run();
    drop(harness);
    assert!(actions.is_empty(), "{actions:?}");
}

#[test]
fn model_section_changed_snapshot_and_apply() {
    let mut state = state();
    // A C-LEM set from a parameter file on offer beside the shipped ones: choosing it for the
    // needle changes both the dent's model and the force per depth.
    let clem = ToolMaterial::new(
        "needle-clem",
        "params.toml (a C-LEM fit)",
        ClemProfile::new(0.0198, 0.136, -0.712, 15.0)
            .unwrap()
            .into(),
        0.3,
    )
    .unwrap();
    let shipped = state.model.to_mechanics().unwrap();
    state.model = ModelChoice::new(&shipped, std::slice::from_ref(&clem));
    state.model.mapping =
        "on Geomagic Touch (nominal): needle forces × 1.00, finger × 0.46 of the tissue's"
            .to_owned();
    state.applied = state.model.clone();
    state.model.needle = 2;
    let mut actions = Vec::new();
    {
        let mut harness = Harness::builder()
            .with_size(egui::vec2(380.0, 260.0))
            .build_ui(|ui| model_section(ui, &mut state, &mut actions));
        harness.run();
        harness.snapshot("model_section_changed");
        harness.get_by_label("Apply").click();
        harness.run();
    }
    assert_eq!(actions, vec![PanelAction::ApplyModel]);
    let chosen = state.model.to_mechanics().unwrap();
    assert_eq!(chosen.needle, clem);
    assert_eq!(chosen.finger, shipped.finger);
    // A choice outside the sets on offer is refused with a reason.
    state.model.needle = 7;
    assert!(state.model.to_mechanics().is_err());
}

#[test]
fn view_section_snapshot_and_opacity() {
    let mut state = state();
    state.skin_opacity = 0.3;
    state.stereo.mode = clem_render::StereoMode::Anaglyph;
    let mut actions = Vec::new();
    {
        let mut harness = Harness::builder()
            .with_size(egui::vec2(380.0, 300.0))
            .build_ui(|ui| view_section(ui, &mut state, &mut actions));
        harness.run();
        harness.snapshot("view_section");
        harness.get_by_label("Reset camera (R)").click();
        harness.run();
        harness.get_by_label("lung").click();
        harness.run();
    }
    assert_eq!(actions, vec![PanelAction::ResetCamera]);
    let lung = state.tissues.iter().find(|t| t.name == "lung").unwrap();
    assert!(lung.visible, "the lung checkbox toggles its visibility");
}

fn banner_test(name: &str, metrics: Metrics) {
    let mut clicked = false;
    {
        let mut harness = Harness::builder()
            .with_size(egui::vec2(640.0, 60.0))
            .build_ui(|ui| clicked |= outcome_banner(ui, &metrics));
        harness.run();
        harness.snapshot(name);
        harness.get_by_label("New attempt").click();
        harness.run();
    }
    assert!(clicked, "{name}: New attempt starts a new session");
}

#[test]
fn banner_success() {
    banner_test(
        "banner_success",
        Metrics {
            attempts: 1,
            first_contact_s: Some(2.0),
            flashback_s: Some(9.5),
            angle_to_skin_deg: Some(30.0),
            angle_to_notch_deg: Some(10.0),
            ..Metrics::default()
        },
    );
}

#[test]
fn banner_arterial_puncture() {
    banner_test(
        "banner_arterial_puncture",
        Metrics {
            attempts: 1,
            arterial_puncture: true,
            first_complication: Some(Outcome::ArterialPuncture),
            ..Metrics::default()
        },
    );
}

#[test]
fn banner_pneumothorax() {
    banner_test(
        "banner_pneumothorax",
        Metrics {
            attempts: 2,
            pneumothorax: true,
            first_complication: Some(Outcome::Pneumothorax),
            ..Metrics::default()
        },
    );
}

#[test]
fn no_banner_while_in_progress() {
    let mut harness = Harness::new_ui(|ui| {
        assert!(!outcome_banner(ui, &Metrics::default()));
    });
    harness.run();
    assert!(harness.query_by_label("New attempt").is_none());
}

#[test]
fn force_plot_snapshot() {
    let mut plot = tenting_plot();
    {
        let mut harness = Harness::builder()
            .with_size(egui::vec2(360.0, 200.0))
            .build_ui(|ui| plot.show(ui, 160.0));
        harness.run();
        harness.snapshot("force_plot");
        // The toggle shows the tissue's force instead of the rendered one.
        harness
            .get_by_label("tissue force (before the device's limits)")
            .click();
        harness.run();
    }
    assert!(plot.show_tissue);
}

/// The HUD's first line for a readout.
fn hud_line(r: &Readout) -> String {
    panels::hud_text(r, 4.0, "mono", 60.0)
        .lines()
        .next()
        .unwrap()
        .to_owned()
}

#[test]
fn the_hud_shows_the_force_the_device_renders() {
    use clem_haptics::{
        BUTTON_2, HapticDevice as _, ServoConfig, ServoCore, TargetSource, VirtualClock,
        VirtualDevice, VirtualDeviceConfig, VirtualTarget,
    };
    use clem_scene::landmark;
    // The fingertip pressed 25 mm into the skin at the insertion site, on the virtual Touch
    // through the servo: the skin asks for more than the device renders (its clamp, the
    // haptic mapping).
    let scene = crate::tests::common::phantom();
    let site = scene.landmark(landmark::INSERTION_SITE).unwrap();
    let aim = scene.landmark(landmark::VEIN_TARGET).unwrap();
    let into = (aim - site).normalize();
    let session = clem_sim::Session::new(scene, SessionConfig::shipped().unwrap()).unwrap();
    let (mut field, mut view) = clem_sim::session_field(session, None);
    let (facts, mut tracer) = clem_sim::trace_channel();
    field.trace_to(facts);
    let start = site - 5.0 * into;
    let mut device = VirtualDevice::new(
        VirtualDeviceConfig {
            clock: VirtualClock::Stepped { dt_s: 1e-3 },
            initial_position_mm: start,
            ..VirtualDeviceConfig::default()
        },
        TargetSource::ScriptedPoses(Box::new(move |t| VirtualTarget {
            position_mm: start + into * (30.0 * t.min(1.0)),
            orientation: clem_sim::needle::orientation_for(into),
            buttons: BUTTON_2,
        })),
    );
    let mut core = ServoCore::new(&ServoConfig::default(), &device.capabilities());
    let mut plot = ForcePlot::new();
    let mut state = ServoState::default();
    for k in 0..1500u32 {
        state = core.tick(&mut device, &mut field, f64::from(k) * 1e-3, false);
        plot.push(&tracer.row(&state));
    }
    let row = *plot.latest().unwrap();
    assert_eq!(row.tool, Some(ToolMode::Palpate));
    assert!(
        row.force_n > row.rendered_force_n + 0.5,
        "tissue {} N, rendered {} N",
        row.force_n,
        row.rendered_force_n
    );
    let (force_n, axial_n, tissue_force_n) = panels::shown_forces(state.force_n, Some(&row));
    let snapshot = view.latest();
    let readout = Readout {
        mode: snapshot.mode,
        depth_mm: snapshot.depth_mm,
        in_contact: snapshot.skin_contact.is_some(),
        force_n,
        axial_n,
        tissue_force_n,
        ..Readout::default()
    };
    let line = hud_line(&readout);
    let rendered = format!("{:.1} N", state.force_n.length());
    let tissue = format!("{:.1} N", snapshot.force_n.length());
    assert_ne!(rendered, tissue);
    assert!(line.contains(&rendered), "{line}");
    assert!(!line.contains(&tissue), "{line}");
    assert!(line.starts_with("finger (palpation) · pressing"), "{line}");
    assert!((axial_n - row.rendered_force_n).abs() < 1e-12);
    assert!((tissue_force_n - row.force_n).abs() < 1e-12);
}

#[test]
fn controls_help_snapshot() {
    let mut harness = Harness::builder()
        .with_size(egui::vec2(380.0, 250.0))
        .build_ui(controls_help);
    harness.run();
    harness.snapshot("controls_help");
}

#[test]
fn loading_screen_snapshot() {
    let mut harness = Harness::builder()
        .with_size(egui::vec2(640.0, 300.0))
        .build_ui(|ui| {
            loading_screen(
                ui,
                "building the built-in phantom (first start: a few seconds; cached after)",
                "phantom: CT, label map, surfaces",
                3.0,
            );
        });
    harness.run_steps(2);
    harness.snapshot("loading_screen");
}

/// A servo state at `tick` (1 kHz) in safety `mode` with these `inputs`.
fn servo_state(tick: u64, mode: SafetyMode, inputs: SafetyInputs) -> ServoState {
    ServoState {
        tick,
        time_s: tick as f64 * 1e-3,
        safety: SafetyStatus {
            mode,
            inputs,
            ..SafetyStatus::default()
        },
        ..ServoState::default()
    }
}

/// What the HUD's device badge says after the monitor has seen `states`.
fn badge_after(states: &[ServoState]) -> (DeviceStatus, String) {
    let mut monitor = DeviceMonitor::new();
    for s in states {
        monitor.observe(s);
    }
    let status = monitor.status();
    (status, format!("device: {status}"))
}

/// The HUD's device badge after the monitor has seen `states` says `text` (and matches the
/// snapshot `snapshot`, if named).
fn hud_case(states: &[ServoState], text: &str, snapshot: Option<&str>) {
    let (status, label) = badge_after(states);
    assert_eq!(label, text);
    let mut harness = Harness::builder()
        .with_size(egui::vec2(360.0, 40.0))
        .build_ui(|ui| {
            device_badge(ui, &status);
        });
    harness.run();
    // The badge's own text, as the trainee sees it over the 3D view.
    assert!(harness.query_by_label(text).is_some(), "{text}");
    if let Some(name) = snapshot {
        harness.snapshot(name);
    }
}

#[test]
fn the_hud_says_the_device_is_ok() {
    let clear = SafetyInputs::default();
    hud_case(
        &[servo_state(500, SafetyMode::Normal, clear)],
        "device: ok",
        None,
    );
}

#[test]
fn the_hud_says_how_long_a_stale_device_sent_no_pose() {
    let stale = SafetyInputs {
        device_stale: true,
        ..SafetyInputs::default()
    };
    let mut no_pose = servo_state(2600, SafetyMode::Stopped, stale);
    no_pose.device_error = Some(DeviceErrorKind::Stale);
    hud_case(
        &[
            servo_state(600, SafetyMode::Normal, SafetyInputs::default()),
            no_pose,
        ],
        "device: stale (no pose for 2.0 s)",
        Some("device_badge_stale"),
    );
}

#[test]
fn the_hud_says_why_the_watchdog_tripped() {
    let clear = SafetyInputs::default();
    let jump = SafetyInputs {
        pose_jump: true,
        ..SafetyInputs::default()
    };
    // The jump shows on one tick; the ramp after it keeps the cause.
    hud_case(
        &[
            servo_state(1000, SafetyMode::Normal, clear),
            servo_state(1001, SafetyMode::RampingDown, jump),
            servo_state(1040, SafetyMode::RampingDown, clear),
        ],
        "device: tripped: pose jump",
        Some("device_badge_tripped"),
    );
}

#[test]
fn the_hud_says_the_emergency_stop_is_engaged() {
    let estop = SafetyInputs {
        emergency_stop: true,
        ..SafetyInputs::default()
    };
    hud_case(
        &[servo_state(700, SafetyMode::EmergencyStop, estop)],
        "device: emergency stop",
        None,
    );
}

#[test]
fn the_procedure_panel_shows_the_device_state() {
    let mut readout = inserted_readout();
    readout.device = "UDP bridge on 127.0.0.1:47000".to_owned();
    readout.device_status = DeviceStatus::Stale { for_s: None };
    let mut actions = Vec::new();
    let mut harness = Harness::builder()
        .with_size(egui::vec2(360.0, 440.0))
        .build_ui(|ui| metrics_section(ui, &readout, &mut actions));
    harness.run();
    assert!(harness.query_by_label("device state").is_some());
    assert!(harness.query_by_label("stale (no pose yet)").is_some());
    assert!(harness.query_by_label("ok").is_none());
}
