//! What a device renders (issue 11, item 3), through the servo core on a simulated 1 kHz clock
//! with the virtual handle (the Touch's 45 g) and the force trace's rendered force: on a
//! Touch, palpation at the clavicle point has a knee (the bone met at most at 60 % of the peak
//! force, the slope past it at least twice the skin's) and 30 mm below the insertion site none;
//! every shipped configuration (each device model, the finger on bone and the needle in
//! tissue, held by the simulated hand) is stable: the handle's energy does not grow over 10 s.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::phantom;
use clem_geom::DVec3;
use clem_haptics::{
    BUTTON_2, DeviceModel, HandModel, HapticDevice, ServoConfig, ServoCore, TargetSource,
    VirtualClock, VirtualDevice, VirtualDeviceConfig, VirtualTarget,
};
use clem_scene::landmark;
use clem_sim::needle::orientation_for;
use clem_sim::palpation::bone_layer_depth_mm;
use clem_sim::{Session, SessionConfig, TraceRow, session_field, trace_channel};

const DT_S: f64 = 1e-3;

/// A hand that holds the stylus on its path (a position-controlled rig: 50 N/mm, critically
/// damped with the 45 g handle), so the depth is the path's and the curve is the tissue's.
fn rig() -> HandModel {
    HandModel {
        stiffness_n_per_mm: 50.0,
        damping_n_s_per_m: 95.0,
    }
}

/// A press or an insertion: the tool from 5 mm outside `skin_mm` along `into` to `depth_mm`
/// at `speed_mm_s`, then held for `hold_s`.
struct Motion {
    skin_mm: DVec3,
    into: DVec3,
    depth_mm: f64,
    speed_mm_s: f64,
    hold_s: f64,
    finger: bool,
}

/// The trace of every tick (and the handle's velocity, mm/s) for `motion` with `hand` on a
/// virtual device of `model`.
fn run(model: DeviceModel, hand: HandModel, motion: &Motion) -> (Vec<TraceRow>, Vec<DVec3>) {
    let scene = phantom();
    let config = SessionConfig {
        device: VirtualDeviceConfig::for_model(model).capabilities,
        ..SessionConfig::shipped().unwrap()
    };
    let session = Session::new(scene, config).unwrap();
    let (mut field, _view) = session_field(session, None);
    let (facts, mut tracer) = trace_channel();
    field.trace_to(facts);
    let start = motion.skin_mm - motion.into * 5.0;
    let travel_s = (motion.depth_mm + 5.0) / motion.speed_mm_s;
    let (into, speed) = (motion.into, motion.speed_mm_s);
    let q = orientation_for(into);
    let buttons = if motion.finger { BUTTON_2 } else { 0 };
    let mut device = VirtualDevice::new(
        VirtualDeviceConfig {
            clock: VirtualClock::Stepped { dt_s: DT_S },
            initial_position_mm: start,
            hand,
            ..VirtualDeviceConfig::for_model(model)
        },
        TargetSource::ScriptedPoses(Box::new(move |t| {
            // Half a second into the hold the hand jolts 1 mm deeper for 20 ms: the loop is
            // excited, and must then lose the energy, not gain it.
            let jolt = if (travel_s + 0.5..travel_s + 0.52).contains(&t) {
                1.0
            } else {
                0.0
            };
            VirtualTarget {
                position_mm: start + into * (speed * t.min(travel_s) + jolt),
                orientation: q,
                buttons,
            }
        })),
    );
    let mut core = ServoCore::new(&ServoConfig::default(), &device.capabilities());
    let ticks = ((travel_s + motion.hold_s) / DT_S) as u64;
    let mut rows = Vec::new();
    let mut velocities = Vec::new();
    for k in 0..ticks {
        let s = core.tick(&mut device, &mut field, k as f64 * DT_S, false);
        rows.push(tracer.row(&s));
        velocities.push(s.tool.velocity_mm_s.unwrap_or(DVec3::ZERO));
    }
    assert_eq!(tracer.missing_facts(), 0);
    (rows, velocities)
}

/// The skin point nearest `point` and its inward normal.
fn skin_at(point: DVec3) -> (DVec3, DVec3) {
    let session = Session::new(phantom(), SessionConfig::shipped().unwrap()).unwrap();
    let near = session.index().skin().nearest_point(point, 40.0).unwrap();
    (near.point, -near.normal)
}

/// A press at `skin_mm` to 9 mm at 2 mm/s by the rig, on a Touch.
fn press(skin_mm: DVec3, into: DVec3) -> Vec<(f64, f64)> {
    let motion = Motion {
        skin_mm,
        into,
        depth_mm: 9.0,
        speed_mm_s: 2.0,
        hold_s: 0.0,
        finger: true,
    };
    let (rows, _) = run(DeviceModel::Touch, rig(), &motion);
    rows.iter()
        .filter(|r| r.depth_mm > 0.0)
        .map(|r| (r.depth_mm, r.rendered_force_n))
        .collect()
}

/// The least-squares slope of the curve's points with depth in `[a, b]`, N/mm.
fn slope(curve: &[(f64, f64)], a: f64, b: f64) -> f64 {
    let pts: Vec<&(f64, f64)> = curve.iter().filter(|p| p.0 >= a && p.0 <= b).collect();
    assert!(pts.len() > 50, "{} points in [{a}, {b}] mm", pts.len());
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    sxy / sxx
}

/// The rendered force where the curve first reaches `depth_mm`, N.
fn force_at(curve: &[(f64, f64)], depth_mm: f64) -> f64 {
    curve.iter().find(|p| p.0 >= depth_mm).unwrap().1
}

#[test]
fn on_a_touch_the_clavicle_is_felt_as_a_knee_and_the_chest_below_has_none() {
    let touch = DeviceModel::Touch.capabilities();
    let (skin, into) = skin_at(phantom().landmark(landmark::CLAVICLE_POINT).unwrap());
    // Where the stiff layer starts, from the scene's own bone under that point.
    let session = Session::new(phantom(), SessionConfig::shipped().unwrap()).unwrap();
    let padding = SessionConfig::shipped().unwrap().palpation.bone_padding_mm;
    let knee = bone_layer_depth_mm(session.index(), padding, skin).unwrap();
    assert!((2.0..8.0).contains(&knee), "knee at {knee} mm");
    let curve = press(skin, into);
    let at_knee = force_at(&curve, knee);
    let soft = slope(&curve, 0.5, knee - 0.5);
    // Past the knee, up to where the Touch's clamp flattens the curve.
    let clamp_at = curve
        .iter()
        .find(|p| p.1 >= 0.98 * touch.max_force_n)
        .map_or(9.0, |p| p.0);
    let hard = slope(&curve, knee + 0.2, clamp_at - 0.1);
    println!(
        "clavicle point: knee at {knee:.2} mm, {at_knee:.2} N rendered; skin {soft:.3} N/mm, \
         past the knee {hard:.3} N/mm; clamp from {clamp_at:.2} mm"
    );
    assert!(
        at_knee <= 0.6 * touch.max_force_n,
        "the bone is met at {at_knee:.2} N, above 60 % of {} N",
        touch.max_force_n
    );
    assert!(
        at_knee > 0.25 * touch.max_force_n,
        "{at_knee:.2} N: too faint"
    );
    assert!(
        hard >= 2.0 * soft,
        "past the knee {hard} N/mm, skin {soft} N/mm"
    );
    assert!(hard <= touch.max_stiffness_n_per_mm * 1.05, "{hard} N/mm");

    // 30 mm below (caudal of) the insertion site: no bone within reach, the same slope all
    // the way down.
    let site = phantom().landmark(landmark::INSERTION_SITE).unwrap();
    let (skin, into) = skin_at(site - DVec3::Z * 30.0);
    assert!(bone_layer_depth_mm(session.index(), padding, skin).is_none_or(|d| d > 9.0));
    let curve = press(skin, into);
    let (early, late) = (slope(&curve, 1.0, 4.0), slope(&curve, 5.0, 8.5));
    println!("30 mm below the insertion site: {early:.3} then {late:.3} N/mm");
    assert!(early > 0.1, "{early} N/mm");
    assert!(
        (late - early).abs() < 0.25 * early,
        "a knee where there is no bone: {early} then {late} N/mm"
    );
}

/// The mean kinetic energy of the 45 g handle over `ticks`, J.
fn kinetic_energy_j(velocities: &[DVec3]) -> f64 {
    let mass_kg = 0.045;
    velocities
        .iter()
        .map(|v| 0.5 * mass_kg * (v.length() * 1e-3).powi(2))
        .sum::<f64>()
        / velocities.len() as f64
}

/// A light grip on the stylus (1 N/mm, 1 N·s/m): little damping of its own, so the loop's
/// stability rests on the rendering; aimed past the bone, it holds the finger in the bone layer.
fn light_grip() -> HandModel {
    HandModel {
        stiffness_n_per_mm: 1.0,
        damping_n_s_per_m: 1.0,
    }
}

#[test]
fn every_shipped_configuration_is_stable_with_the_simulated_hand() {
    let scene = phantom();
    let (clavicle, into_clavicle) = skin_at(scene.landmark(landmark::CLAVICLE_POINT).unwrap());
    let entry = scene.landmark(landmark::INSERTION_SITE).unwrap();
    let aim = scene.landmark(landmark::VEIN_TARGET).unwrap();
    let motions = [
        // The fingertip pushed into the bone layer and held.
        (
            "finger on the clavicle",
            Motion {
                skin_mm: clavicle,
                into: into_clavicle,
                depth_mm: 15.0,
                speed_mm_s: 20.0,
                hold_s: 10.0,
                finger: true,
            },
        ),
        // The needle inserted into muscle on the vein path and held.
        (
            "needle in muscle",
            Motion {
                skin_mm: entry,
                into: (aim - entry).normalize(),
                depth_mm: 28.0,
                speed_mm_s: 10.0,
                hold_s: 10.0,
                finger: false,
            },
        ),
    ];
    for model in DeviceModel::ALL {
        for (what, motion) in &motions {
            let (rows, v) = run(model, light_grip(), motion);
            // The hold starts 10 s before the end; the jolt comes 0.5 s into it.
            let held_from = v.len() - 10_000;
            let jolted = kinetic_energy_j(&v[held_from + 500..held_from + 600]);
            let settled = kinetic_energy_j(&v[held_from + 1000..held_from + 2000]);
            let last = kinetic_energy_j(&v[v.len() - 1000..]);
            assert!(
                jolted > 1e-7,
                "{} / {what}: the jolt moved nothing",
                model.name()
            );
            let force = rows.last().unwrap().rendered_force_n;
            println!(
                "{} / {what}: energy {jolted:.2e} J at the jolt, {settled:.2e} J after 1 s, \
                 {last:.2e} J after 10 s; {force:.2} N",
                model.name()
            );
            // A passive loop loses the jolt's energy (a limit cycle would keep it: with the
            // mapping's damping removed and a 60 N/mm bone on the ideal device, 0.13 J stays
            // in the handle for the whole 10 s).
            assert!(
                settled < jolted && last <= settled.max(1e-3 * jolted),
                "{} / {what}: the handle's energy went from {jolted:.3e} J at the jolt to \
                 {settled:.3e} J after 1 s and {last:.3e} J after 10 s",
                model.name()
            );
            assert!(force.is_finite() && force > 0.0, "{force} N");
        }
    }
}
