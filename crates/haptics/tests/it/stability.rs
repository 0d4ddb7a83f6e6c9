//! Stability of force rendering: the simulated Touch-class handle (45 g) pushed by a hand into a
//! surface rendered at the device's maximum stiffness settles, on a simulated clock.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clem_haptics::{
    Capabilities, ContactPlane, GodObject, HandModel, ServoConfig, ServoCore, SurfaceParams,
    TargetSource, ToolState, VirtualClock, VirtualDevice, VirtualDeviceConfig, VirtualHandle,
};
use glam::DVec3;

/// Geomagic Touch / PHANToM Omni figures (3D Systems' Touch data sheet): apparent mass at the
/// tip about 45 g, stiffness up to 2.31 N/mm (Y axis; X 1.26, Z 1.02), peak force 3.3 N.
const TOUCH_MASS_KG: f64 = 0.045;
const TOUCH_MAX_STIFFNESS_N_PER_MM: f64 = 2.31;
const TOUCH_MAX_FORCE_N: f64 = 3.3;
const DT_S: f64 = 1e-3;

struct Run {
    /// (time s, z mm, total mechanical energy J, commanded force N)
    samples: Vec<(f64, f64, f64, f64)>,
    max_force_n: f64,
    final_z_mm: f64,
    final_speed_mm_s: f64,
}

/// A hand (spring to z = −5 mm) pulls the handle, starting 10 mm above the surface z = 0, into a
/// surface of stiffness `k` with rendering damping `b_render`, device damping `b_device` and hand
/// damping `b_hand`, for `seconds` of simulated time at 1 kHz.
fn press(k: f64, b_render: f64, b_device: f64, b_hand: f64, seconds: f64) -> Run {
    press_with(k, b_render, b_device, b_hand, seconds, true)
}

/// As [`press`]; `report_velocity: false` makes the servo estimate velocity from positions.
fn press_with(
    k: f64,
    b_render: f64,
    b_device: f64,
    b_hand: f64,
    seconds: f64,
    report_velocity: bool,
) -> Run {
    let hand = HandModel {
        stiffness_n_per_mm: 0.3,
        damping_n_s_per_m: b_hand,
    };
    let target = DVec3::new(0.0, 0.0, -5.0);
    let config = VirtualDeviceConfig {
        handle: VirtualHandle {
            mass_kg: TOUCH_MASS_KG,
            damping_n_s_per_m: b_device,
        },
        hand,
        capabilities: Capabilities {
            max_force_n: TOUCH_MAX_FORCE_N,
            max_stiffness_n_per_mm: TOUCH_MAX_STIFFNESS_N_PER_MM,
            ..Capabilities::geomagic_touch()
        },
        initial_position_mm: DVec3::new(0.0, 0.0, 10.0),
        // 100 sub-steps per servo tick: the handle moves continuously while the force is held
        // (zero-order hold), as with real hardware, so sampling effects are modelled.
        max_substep_s: 1e-5,
        clock: VirtualClock::Stepped { dt_s: DT_S },
        report_velocity,
    };
    let mut device = VirtualDevice::new(config, TargetSource::Fixed(target));
    let plane = ContactPlane::new(DVec3::ZERO, DVec3::Z).unwrap();
    let params = SurfaceParams {
        stiffness_n_per_mm: k,
        damping_n_s_per_m: b_render,
        friction: 0.0,
    };
    let mut proxy = GodObject::new();
    let mut field = move |tool: &ToolState, _dt: f64| {
        proxy
            .render(
                &plane,
                &params,
                tool.position_mm,
                tool.velocity_mm_s.unwrap_or_default(),
            )
            .force_n
    };
    let mut core = ServoCore::new(
        &ServoConfig::default(),
        &clem_haptics::HapticDevice::capabilities(&device),
    );
    let mut samples = Vec::new();
    let mut max_force_n: f64 = 0.0;
    let ticks = (seconds / DT_S) as usize;
    for i in 0..ticks {
        let state = core.tick(&mut device, &mut field, i as f64 * DT_S, false);
        max_force_n = max_force_n.max(state.force_n.length());
        let z = device.position_mm().z;
        // Closed-system energy: handle kinetic + hand spring + wall spring (k in N/m, d in m).
        let depth_m = (-z).max(0.0) * 1e-3;
        let wall_j = 0.5 * k * 1e3 * depth_m * depth_m;
        let energy = device.kinetic_energy_j() + device.hand_spring_energy_j() + wall_j;
        samples.push((device.time_s(), z, energy, state.force_n.z));
    }
    Run {
        samples,
        max_force_n,
        final_z_mm: device.position_mm().z,
        final_speed_mm_s: device.velocity_mm_s().length(),
    }
}

/// Peak |z − z_final| in consecutive windows of `window_s`, from `from_s` on.
fn amplitudes(run: &Run, from_s: f64, window_s: f64) -> Vec<f64> {
    let z_eq = run.final_z_mm;
    let mut out = Vec::new();
    let mut start = from_s;
    let end = run.samples.last().unwrap().0;
    while start + window_s <= end + 1e-12 {
        let peak = run
            .samples
            .iter()
            .filter(|s| s.0 >= start && s.0 < start + window_s)
            .map(|s| (s.1 - z_eq).abs())
            .fold(0.0, f64::max);
        out.push(peak);
        start += window_s;
    }
    out
}

fn max_energy_between(run: &Run, a: f64, b: f64) -> f64 {
    run.samples
        .iter()
        .filter(|s| s.0 >= a && s.0 < b)
        .map(|s| s.2)
        .fold(0.0, f64::max)
}

/// Time of first contact (z < 0).
fn contact_time(run: &Run) -> f64 {
    run.samples.iter().find(|s| s.1 < 0.0).unwrap().0
}

#[test]
fn touch_handle_settles_on_a_surface_at_max_stiffness() {
    // Rendering damping 3 N·s/m, the Touch's small mechanism damping, a light grip (hand
    // damping 0.5 N·s/m).
    let run = press(TOUCH_MAX_STIFFNESS_N_PER_MM, 3.0, 0.1, 0.5, 3.0);
    let t0 = contact_time(&run);
    // Equilibrium: 2.31 d = 0.3 (5 − d) → d = 0.5747 mm.
    let d_eq = 0.3 * 5.0 / (TOUCH_MAX_STIFFNESS_N_PER_MM + 0.3);
    assert!(
        (run.final_z_mm + d_eq).abs() < 1e-3,
        "settles at the static equilibrium: z = {} mm, expected {}",
        run.final_z_mm,
        -d_eq
    );
    assert!(
        run.final_speed_mm_s < 1e-3,
        "at rest: {} mm/s",
        run.final_speed_mm_s
    );
    assert!(run.max_force_n <= TOUCH_MAX_FORCE_N + 1e-12);

    // Oscillation amplitude decays window over window after contact.
    let amps = amplitudes(&run, t0, 0.1);
    eprintln!("amplitudes per 100 ms after contact (mm): {amps:.3?}");
    for w in amps.windows(2) {
        assert!(w[1] <= w[0] * 1.0001 + 1e-9, "amplitude grew: {amps:?}");
    }
    assert!(amps[amps.len() - 1] < 1e-3 * amps[0].max(1e-9) + 1e-6);

    // Energy never grows: the peak energy in each later 100 ms window is below the previous.
    let mut last = max_energy_between(&run, t0, t0 + 0.1);
    let mut t = t0 + 0.1;
    while t + 0.1 <= 3.0 {
        let e = max_energy_between(&run, t, t + 0.1);
        assert!(
            e <= last * (1.0 + 1e-9) + 1e-12,
            "energy grew at {t:.1} s: {e} > {last}"
        );
        last = e;
        t += 0.1;
    }
}

#[test]
fn surface_stiffness_range_is_stable() {
    // Every stiffness up to the device maximum, with the same rendering damping.
    for k in [0.2, 0.5, 1.02, 1.26, 2.31] {
        let run = press(k, 3.0, 0.1, 0.5, 2.0);
        let t0 = contact_time(&run);
        let amps = amplitudes(&run, t0, 0.1);
        assert!(
            amps.last().unwrap() < &(0.01 * amps[0] + 1e-6),
            "k = {k}: {amps:?}"
        );
    }
}

#[test]
fn stable_with_velocity_estimated_by_the_servo() {
    // A device that reports positions only: the servo's low-passed velocity estimate feeds the
    // damping, with its lag; still settles at the maximum stiffness.
    let run = press_with(TOUCH_MAX_STIFFNESS_N_PER_MM, 3.0, 0.1, 0.5, 3.0, false);
    let t0 = contact_time(&run);
    let amps = amplitudes(&run, t0, 0.1);
    eprintln!("estimated-velocity amplitudes (mm): {amps:.3?}");
    assert!(amps.last().unwrap() < &(1e-3 * amps[0] + 1e-6), "{amps:?}");
    assert!(run.final_speed_mm_s < 1e-3);
}

#[test]
fn without_damping_the_same_contact_does_not_settle() {
    // The control: no rendering, device or hand damping. A spring sampled at 1 kHz with a
    // zero-order hold injects energy (Colgate & Schenkel's passivity bound b > K T / 2 is
    // violated), so the oscillation does not decay. This shows the test above measures
    // something: it is the damping that makes the contact settle.
    let run = press(TOUCH_MAX_STIFFNESS_N_PER_MM, 0.0, 0.0, 0.0, 3.0);
    let t0 = contact_time(&run);
    let amps = amplitudes(&run, t0, 0.1);
    eprintln!("undamped amplitudes (mm): {amps:.3?}");
    let e_first = max_energy_between(&run, t0, t0 + 0.1);
    let e_last = max_energy_between(&run, 2.9, 3.0);
    assert!(
        e_last > e_first,
        "undamped sampled contact gains energy: {e_first} J then {e_last} J"
    );
}

#[test]
fn palpating_down_to_the_bone_layer_settles_on_the_knee() {
    use clem_haptics::{
        ContactPublisher, LocalContact, StiffLayer, SurfaceField, SurfaceFieldConfig,
    };
    // Skin 0.2 N/mm with the clavicle 5 mm under it adding 2.0 N/mm (2.2 N/mm in all, under
    // the device maximum); the hand pushes toward 15 mm under the skin with 0.3 N/mm.
    let config = VirtualDeviceConfig {
        handle: VirtualHandle::touch(),
        hand: HandModel {
            stiffness_n_per_mm: 0.3,
            damping_n_s_per_m: 0.5,
        },
        initial_position_mm: DVec3::new(0.0, 0.0, 5.0),
        max_substep_s: 1e-5,
        clock: VirtualClock::Stepped { dt_s: DT_S },
        ..VirtualDeviceConfig::default()
    };
    let mut device = VirtualDevice::new(config, TargetSource::Fixed(DVec3::new(0.0, 0.0, -15.0)));
    let (mut field, mut publisher): (SurfaceField, ContactPublisher) =
        SurfaceField::new(SurfaceFieldConfig {
            skin: SurfaceParams {
                stiffness_n_per_mm: 0.2,
                damping_n_s_per_m: 3.0,
                friction: 0.3,
            },
            ..SurfaceFieldConfig::default()
        });
    let contact = LocalContact {
        plane: ContactPlane::new(DVec3::ZERO, DVec3::Z),
        layer: Some(StiffLayer {
            depth_mm: 5.0,
            stiffness_n_per_mm: 2.0,
            damping_n_s_per_m: 0.0,
        }),
    };
    let mut core = ServoCore::new(
        &ServoConfig::default(),
        &clem_haptics::HapticDevice::capabilities(&device),
    );
    let mut last = None;
    for i in 0..4000 {
        // The frame thread publishes at 60 Hz.
        if i % 16 == 0 {
            publisher.publish(contact);
        }
        last = Some(core.tick(&mut device, &mut field, i as f64 * DT_S, false));
    }
    let last = last.unwrap();
    // Equilibrium: 0.2 d + 2.0 (d − 5) = 0.3 (15 − d)  →  d = 14.5 / 2.5 = 5.8 mm.
    let depth = -device.position_mm().z;
    assert!((depth - 5.8).abs() < 1e-3, "depth {depth} mm");
    assert!(
        (last.force_n.z - 0.3 * (15.0 - 5.8)).abs() < 1e-3,
        "{}",
        last.force_n
    );
    assert!(device.velocity_mm_s().length() < 1e-3);
    assert!(last.safety.is_normal(), "{:?}", last.safety);
}
