//! The procedure on the built-in phantom, tick by tick on a simulated 1 kHz clock: the force
//! before the skin puncture, the outcomes of aiming at the vein, the artery and the pleura,
//! bone stopping the needle, palpation of the clavicle, withdrawal and a second attempt; and
//! the three textbook paths on generated patients.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::phantom;
use clem_anatomy::patient::{PatientOptions, Side, generate_patient};
use clem_anatomy::{BUILTIN_SURFACE, patient_scene};
use clem_geom::DVec3;
use clem_haptics::{BUTTON_2, ToolState};
use clem_scene::landmark;
use clem_sim::needle::{NeedleEvent, orientation_for};
use clem_sim::{Outcome, Session, SessionConfig};

fn at(name: &str) -> DVec3 {
    phantom().landmark(name).unwrap()
}

/// Drives the needle along entry → aim at `speed_mm_s` from 15 mm outside to `depth_mm`
/// past the entry, at 1 kHz; returns (depth along the axis, axial force, event) per tick.
fn insert(
    session: &mut Session,
    entry: DVec3,
    aim: DVec3,
    speed_mm_s: f64,
    depth_mm: f64,
    buttons: u32,
) -> Vec<(f64, f64, Option<NeedleEvent>)> {
    let axis = (aim - entry).normalize();
    let q = orientation_for(axis);
    let dt = 1e-3;
    let mut out = Vec::new();
    let mut s = -15.0;
    while s < depth_mm && !session.metrics().finished() {
        s += speed_mm_s * dt;
        let tool = ToolState {
            position_mm: entry + axis * s,
            orientation: q,
            velocity_mm_s: Some(axis * speed_mm_s),
            buttons,
            ..ToolState::default()
        };
        let o = session.tick(&tool, dt);
        out.push((s, o.force_n.dot(axis), o.event));
    }
    out
}

fn events(trace: &[(f64, f64, Option<NeedleEvent>)]) -> Vec<NeedleEvent> {
    trace.iter().filter_map(|t| t.2).collect()
}

#[test]
fn axial_force_rises_before_the_skin_puncture_and_drops_after() {
    let mut session = Session::new(phantom(), SessionConfig::shipped().unwrap()).unwrap();
    let trace = insert(
        &mut session,
        at(landmark::INSERTION_SITE),
        at(landmark::VEIN_TARGET),
        5.0,
        60.0,
        0,
    );
    let puncture = trace
        .iter()
        .position(|t| matches!(t.2, Some(NeedleEvent::SkinPuncture { .. })))
        .expect("the skin is punctured");
    let contact = trace
        .iter()
        .position(|t| matches!(t.2, Some(NeedleEvent::SkinContact { .. })))
        .unwrap();
    assert!(contact < puncture);
    // Tenting: the resisting force (negative along the axis) grows with depth, linearly
    // with the skin model's stiffness.
    let k = SessionConfig::shipped()
        .unwrap()
        .skin
        .needle
        .stiffness_n_per_mm;
    let tent = &trace[contact + 1..puncture];
    assert!(tent.len() > 100, "tenting lasts {} ticks", tent.len());
    for w in tent.windows(2) {
        assert!(w[1].1 < w[0].1, "force must rise with depth: {:?}", w);
    }
    let peak = -trace[puncture].1;
    assert!(
        (peak - 1.2).abs() < 0.01,
        "puncture at {peak} N (threshold 1.2 N)"
    );
    let tent_depth = peak / k;
    let (s0, s1) = (trace[contact].0, trace[puncture].0);
    assert!(
        ((s1 - s0) - tent_depth).abs() < 0.2,
        "{} vs {tent_depth}",
        s1 - s0
    );
    // Right after the puncture the force drops to friction and cutting.
    let after = -trace[puncture + 5].1;
    assert!(
        after < 0.5 * peak,
        "after puncture {after} N vs peak {peak} N"
    );
    assert_eq!(session.metrics().outcome(), Outcome::Success);
    assert_eq!(session.metrics().attempts, 1);
    let entered: Vec<_> = events(&trace)
        .into_iter()
        .filter_map(|e| match e {
            NeedleEvent::Entered { role, .. } => Some(role),
            _ => None,
        })
        .collect();
    assert_eq!(
        entered.last(),
        Some(&clem_scene::TissueRole::Vein),
        "{entered:?}"
    );
    let m = session.metrics();
    assert!(m.time_to_flashback_s().unwrap() > 0.0);
    assert!(m.angle_to_skin_deg.unwrap() > 0.0 && m.angle_to_skin_deg.unwrap() <= 90.0);
    assert!(
        m.max_depth_mm > 10.0 && m.max_depth_mm < 60.0,
        "{}",
        m.max_depth_mm
    );
}

#[test]
fn aiming_at_the_artery_or_the_pleura_is_a_complication() {
    for (target, outcome) in [
        (landmark::ARTERY_TARGET, Outcome::ArterialPuncture),
        (landmark::PLEURA_TARGET, Outcome::Pneumothorax),
    ] {
        let mut session = Session::new(phantom(), SessionConfig::shipped().unwrap()).unwrap();
        let trace = insert(
            &mut session,
            at(landmark::INSERTION_SITE),
            at(target),
            10.0,
            120.0,
            0,
        );
        let m = session.metrics();
        assert_eq!(m.outcome(), outcome, "{target}: {:?}", events(&trace));
        assert_eq!(m.score(), 0.0);
        assert_eq!(m.complications(), vec![outcome.name()]);
        // The structure reached is the closest approach, at 0 mm.
        let closest = match outcome {
            Outcome::ArterialPuncture => m.closest_artery_mm,
            _ => m.closest_pleura_mm,
        };
        assert_eq!(closest, Some(0.0), "{target}");
    }
}

#[test]
fn withdrawal_and_a_second_attempt_are_counted() {
    let mut session = Session::new(phantom(), SessionConfig::shipped().unwrap()).unwrap();
    let entry = at(landmark::INSERTION_SITE);
    // A first pass aimed far too low stops short (10 mm), is withdrawn, then the vein.
    let low = entry + DVec3::new(0.0, 30.0, -60.0);
    insert(&mut session, entry, low, 10.0, 10.0, 0);
    assert_eq!(session.metrics().attempts, 1);
    let axis = (low - entry).normalize();
    let q = orientation_for(axis);
    let mut withdrawn = false;
    for i in 0..3000 {
        let s = 10.0 - 0.01 * f64::from(i);
        let tool = ToolState {
            position_mm: entry + axis * s,
            orientation: q,
            velocity_mm_s: Some(-axis * 10.0),
            ..ToolState::default()
        };
        if session.tick(&tool, 1e-3).event == Some(NeedleEvent::Withdrawn) {
            withdrawn = true;
            break;
        }
    }
    assert!(withdrawn);
    insert(
        &mut session,
        entry,
        at(landmark::VEIN_TARGET),
        10.0,
        60.0,
        0,
    );
    let m = session.metrics();
    assert_eq!(m.attempts, 2);
    assert_eq!(m.outcome(), Outcome::Success);
    assert_eq!(
        m.score(),
        85.0 - if m.angle_to_notch_deg.unwrap() > 30.0 {
            10.0
        } else {
            0.0
        }
    );
}

#[test]
fn palpation_feels_the_clavicle_as_a_stiffer_layer() {
    let mut session = Session::new(phantom(), SessionConfig::shipped().unwrap()).unwrap();
    // At the clavicle point (the bone's centre 13–17 mm under the skin): press straight in.
    let site = at(landmark::CLAVICLE_POINT);
    let skin = session.index().skin().nearest_point(site, 30.0).unwrap();
    assert!(
        skin.distance_mm < 1.0,
        "{} mm off the skin",
        skin.distance_mm
    );
    let normal = skin.normal;
    let q = orientation_for(-normal);
    let mut curve = Vec::new();
    for i in 0..=2500 {
        let d = -5.0 + 0.01 * f64::from(i);
        let tool = ToolState {
            position_mm: skin.point - normal * d,
            orientation: q,
            velocity_mm_s: Some(-normal * 10.0),
            buttons: BUTTON_2,
            ..ToolState::default()
        };
        let f = session.tick(&tool, 1e-3).force_n.dot(normal);
        curve.push((d, f));
    }
    let slope = |a: f64, b: f64| {
        let fa = curve.iter().find(|c| c.0 >= a).unwrap().1;
        let fb = curve.iter().find(|c| c.0 >= b).unwrap().1;
        (fb - fa) / (b - a)
    };
    let soft = slope(1.0, 3.0);
    let hard = slope(17.0, 19.0);
    assert!(soft > 0.0, "skin pushes back: {soft} N/mm");
    // The haptic mapping (crates/sim/src/mapping.rs) makes the bone layer the stiffest the
    // Touch renders (1.02 N/mm) and the slope past the knee at least twice the skin's.
    assert!(
        hard >= 2.0 * soft,
        "bone layer {hard} N/mm vs skin {soft} N/mm"
    );
    // Never pulls in.
    assert!(curve.iter().all(|c| c.1 >= -1e-9));
}

#[test]
fn on_generated_patients_the_vein_path_succeeds_and_the_others_are_complications() {
    for (seed, side) in [(1, Side::Right), (2, Side::Left), (5, Side::Right)] {
        let patient = generate_patient(&PatientOptions {
            seed,
            bmi: None,
            side,
        })
        .unwrap();
        let scene = patient_scene(&patient, 1.0, &BUILTIN_SURFACE).unwrap();
        let at = |n: &str| scene.landmark(n).unwrap();
        for (target, outcome) in [
            (landmark::VEIN_TARGET, Outcome::Success),
            (landmark::ARTERY_TARGET, Outcome::ArterialPuncture),
            (landmark::PLEURA_TARGET, Outcome::Pneumothorax),
        ] {
            let mut session = Session::new(&scene, SessionConfig::shipped().unwrap()).unwrap();
            let trace = insert(
                &mut session,
                at(landmark::INSERTION_SITE),
                at(target),
                10.0,
                120.0,
                0,
            );
            let m = session.metrics();
            assert_eq!(
                m.outcome(),
                outcome,
                "patient {seed} {side:?}, {target}: {:?}",
                events(&trace)
            );
            if outcome == Outcome::Success {
                // The textbook line loses nothing: within 45° of the skin and 30° of the notch
                // along it (docs/scoring.md).
                assert_eq!(
                    m.score(),
                    100.0,
                    "patient {seed}: score {}, {:?}° to the skin, {:?}° off the notch",
                    m.score(),
                    m.angle_to_skin_deg,
                    m.angle_to_notch_deg
                );
                assert_eq!(m.attempts, 1);
            }
        }
    }
}
