//! The one runtime (`LiveSession`, issue 11 item 7): attempts restarted and parameter sets
//! applied over and over on the real 1 kHz servo thread keep the servo running, the skin's
//! reported moved vertices exact (a copy updated only at the reported indices equals the
//! drawn skin after every frame) and the felt force the applied set's; on the simulated clock
//! every log ends with its summary (the recorder race of issue 15 item 5), run in a loop.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common::phantom;
use clem_geom::DVec3;
use clem_haptics::{
    BUTTON_2, DeviceModel, HapticDevice, TargetSetter, VirtualClock, VirtualDevice,
    VirtualDeviceConfig, VirtualTarget,
};
use clem_model::ContinuumProfile;
use clem_scene::Scene;
use clem_scene::landmark;
use clem_sim::needle::orientation_for;
use clem_sim::{
    LiveClock, LiveOptions, LiveSession, LogTarget, SessionConfig, SkinMechanics, ToolMaterial,
    read_log,
};
use std::time::{Duration, Instant};

/// Where the finger presses: the clavicle point, along the line to the vein target.
fn press_line(scene: &Scene) -> (DVec3, DVec3) {
    let point = scene.landmark(landmark::INSERTION_SITE).unwrap();
    let aim = scene.landmark(landmark::VEIN_TARGET).unwrap();
    (point, (aim - point).normalize())
}

/// A virtual device (real clock) hovering 5 mm out along the press line, with its setter;
/// an ideal one (no force or stiffness limit), so that the mapping renders the tissue's own
/// stiffness (on a Touch it scales every finger set into the device's range).
fn device(scene: &Scene) -> (Box<dyn HapticDevice>, TargetSetter) {
    let (point, into) = press_line(scene);
    let (device, setter) = VirtualDevice::shared(VirtualDeviceConfig {
        initial_position_mm: point - 5.0 * into,
        ..VirtualDeviceConfig::for_model(DeviceModel::Ideal)
    });
    (Box::new(device), setter)
}

/// Presses the finger `depth_mm` past the skin and waits (at most 5 s) for the contact to
/// settle; returns the commanded force's magnitude then (N) and how deep the finger went
/// (mm).
fn press(
    live: &mut LiveSession,
    setter: &mut TargetSetter,
    scene: &Scene,
    depth_mm: f64,
) -> (f64, f64) {
    let (point, into) = press_line(scene);
    let target = |d: f64| VirtualTarget {
        position_mm: point + d * into,
        orientation: orientation_for(into),
        buttons: BUTTON_2,
    };
    setter.set(target(-3.0));
    std::thread::sleep(Duration::from_millis(150));
    setter.set(target(depth_mm));
    let start = Instant::now();
    let mut last = live.snapshot();
    loop {
        std::thread::sleep(Duration::from_millis(50));
        let s = live.snapshot();
        let settled = s.skin_contact.is_some() && (s.tip_mm - last.tip_mm).length() < 0.005;
        last = s;
        if settled || start.elapsed() > Duration::from_secs(5) {
            break;
        }
    }
    assert!(last.skin_contact.is_some(), "the finger touches the skin");
    (live.state().force_n.length(), last.depth_mm)
}

/// One frame; `shown` (what a renderer holds) is updated at the reported vertices only and
/// must then equal the drawn skin. Returns how many moved.
fn frame(live: &mut LiveSession, shown: &mut [DVec3]) -> usize {
    let f = live.frame().unwrap();
    for &v in f.moved {
        shown[v as usize] = f.positions[v as usize];
    }
    let wrong = shown
        .iter()
        .zip(f.positions)
        .filter(|(a, b)| a != b)
        .count();
    assert_eq!(wrong, 0, "{wrong} vertices moved unreported");
    f.moved.len()
}

/// The shipped mechanics with the finger's stiffness scaled by `scale`.
fn stiffer_finger(scale: f64) -> SkinMechanics {
    let shipped = SkinMechanics::shipped().unwrap();
    let profile = ContinuumProfile::new(6.52, 4.92, 20.0).unwrap();
    SkinMechanics {
        finger: ToolMaterial::new(
            "finger-stiff",
            "test",
            profile.into(),
            scale * shipped.finger.stiffness_n_per_mm,
        )
        .unwrap(),
        ..shipped
    }
}

#[test]
fn restarts_and_parameter_sets_in_a_loop_keep_the_servo_and_the_moved_vertices_exact() {
    let scene = phantom().clone();
    let (dev, mut setter) = device(&scene);
    let mut live = LiveSession::start(
        &scene,
        dev,
        SessionConfig::shipped().unwrap(),
        LiveOptions::default(),
    )
    .unwrap();
    let rest = live.skin().positions().to_vec();
    let mut shown = rest.clone();
    let mut forces = Vec::new();
    for round in 0..6 {
        let force = press(&mut live, &mut setter, &scene, 2.0);
        let moved = frame(&mut live, &mut shown);
        assert!(
            moved > 10,
            "round {round}: {moved} vertices moved under the finger"
        );
        frame(&mut live, &mut shown);
        let ticks = live.servo_stats().map_or(0, |s| s.ticks);
        assert!(ticks > 100, "round {round}: the servo ran {ticks} ticks");
        forces.push(force);
        // Alternately a new attempt and a new parameter set (shipped, then a stiffer finger),
        // each on a fresh virtual device as the window does.
        let (dev, s) = device(&scene);
        setter = s;
        match round % 3 {
            0 => live.restart(&scene, Some(dev)).unwrap(),
            1 => live.apply(&scene, stiffer_finger(2.0), Some(dev)).unwrap(),
            _ => live
                .apply(&scene, SkinMechanics::shipped().unwrap(), Some(dev))
                .unwrap(),
        }
        // Back at rest (the new session has no contact yet), every vertex reported.
        frame(&mut live, &mut shown);
        assert_eq!(shown, rest, "round {round}: the skin is back at rest");
    }
    println!("finger (force N, depth mm) at 2 mm of hand travel: {forces:.3?}");
    // Rounds 2 and 5 felt the stiffer finger set (applied in rounds 1 and 4): the (soft)
    // virtual hand pushes with about the same force, which sinks the finger half as deep.
    for (stiff, soft) in [(2, 1), (5, 4)] {
        let ((f_stiff, d_stiff), (f_soft, d_soft)) = (forces[stiff], forces[soft]);
        let (k_stiff, k_soft) = (f_stiff / d_stiff, f_soft / d_soft);
        assert!(
            (k_stiff / k_soft - 2.0).abs() < 0.3,
            "the stiffer set is felt: {k_stiff:.3} N/mm vs {k_soft:.3} N/mm"
        );
    }
    live.finish(|_, _| {}).unwrap();
}

#[test]
fn simulated_live_sessions_keep_every_log_and_its_summary() {
    let scene = phantom().clone();
    let (point, into) = press_line(&scene);
    let dir = tempfile::tempdir().unwrap();
    for run in 0..10 {
        let device = VirtualDevice::scripted_poses(
            VirtualDeviceConfig {
                initial_position_mm: point - 5.0 * into,
                clock: VirtualClock::Stepped { dt_s: 1e-3 },
                ..VirtualDeviceConfig::default()
            },
            move |t| VirtualTarget {
                position_mm: point + (-5.0 + 10.0 * t.min(0.8)) * into,
                orientation: orientation_for(into),
                buttons: 0,
            },
        );
        let path = dir.path().join(format!("run{run}.jsonl"));
        let mut live = LiveSession::start(
            &scene,
            Box::new(device),
            SessionConfig::shipped().unwrap(),
            LiveOptions {
                clock: LiveClock::Simulated,
                log: Some(LogTarget {
                    path: path.clone(),
                    scene_label: "builtin".to_owned(),
                }),
                ..LiveOptions::default()
            },
        )
        .unwrap();
        let mut ticks_seen = 0u64;
        for f in 1..=60 {
            live.advance_to(f as f64 / 60.0);
            live.drain_ticks(|_, _| ticks_seen += 1);
            live.frame().unwrap();
        }
        let end = live.finish(|_, _| ticks_seen += 1).unwrap();
        assert_eq!(
            ticks_seen, end.servo.ticks,
            "every tick's state drained once"
        );
        let log = read_log(&path).unwrap();
        assert_eq!(
            log.ticks.len() as u64,
            end.servo.ticks,
            "run {run}: every tick logged"
        );
        let summary = log.summary.expect("the summary is kept");
        assert_eq!(
            summary["outcome"],
            serde_json::json!(end.metrics.outcome().name()),
            "run {run}"
        );
    }
}
