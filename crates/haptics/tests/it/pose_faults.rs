//! Faults in the poses a device reports (issue 17): absurd poses over the UDP bridge, the
//! fade-in after the clamp, a jump split into steps, the contact reset on a trip, and the
//! recovery time whatever the fault. The servo core runs on a simulated clock (1 ms ticks);
//! the UDP tests send the exact pose packets on loopback before each tick (Linux delivers a
//! loopback datagram into the receiver's queue during `send`, so each tick reads the pose sent
//! before it).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::UdpSocket;

use clem_haptics::udp::{PosePacket, UdpConfig, UdpDevice, encode_pose_packet};
use clem_haptics::{
    Capabilities, DeviceError, ForceField, HapticDevice, PoseFault, SafetyMode, ServoConfig,
    ServoCore, ServoState, ToolState,
};
use glam::{DQuat, DVec3};

const DT_S: f64 = 1e-3;

/// A field that pulls the tool back to the origin with a spring and damps its velocity, and
/// remembers the largest coordinate and speed it was ever given and how often it was told to
/// restart its contact.
#[derive(Default)]
struct Spring {
    largest_mm: f64,
    fastest_mm_s: f64,
    restarts: u32,
    constant_n: Option<DVec3>,
}

impl ForceField for Spring {
    fn force(&mut self, tool: &ToolState, _dt_s: f64) -> DVec3 {
        let v = tool.velocity_mm_s.unwrap_or(DVec3::ZERO);
        self.largest_mm = self.largest_mm.max(tool.position_mm.abs().max_element());
        self.fastest_mm_s = self.fastest_mm_s.max(v.length());
        self.constant_n
            .unwrap_or(-0.05 * tool.position_mm - 0.002 * v + DVec3::new(0.0, 0.0, 2.0))
    }
    fn restart_contact(&mut self) {
        self.restarts += 1;
    }
}

/// A driver on loopback feeding a [`UdpDevice`].
struct Driver {
    socket: UdpSocket,
    sequence: u64,
}

impl Driver {
    fn send(&mut self, position_mm: DVec3) {
        self.sequence += 1;
        let packet = PosePacket {
            sequence: self.sequence,
            driver_time_ns: self.sequence * 1_000_000,
            position_mm,
            orientation: DQuat::IDENTITY,
            velocity_mm_s: None,
            buttons: 0,
        };
        self.socket.send(&encode_pose_packet(&packet)).unwrap();
    }
}

fn udp_pair() -> (UdpDevice, Driver) {
    let device = UdpDevice::bind("127.0.0.1:0", UdpConfig::default()).unwrap();
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    socket.connect(device.local_addr()).unwrap();
    (
        device,
        Driver {
            socket,
            sequence: 0,
        },
    )
}

/// Ticks `core` once with the driver sending `position_mm` first.
fn tick_with(
    core: &mut ServoCore,
    device: &mut UdpDevice,
    driver: &mut Driver,
    field: &mut Spring,
    k: &mut u64,
    position_mm: DVec3,
) -> ServoState {
    driver.send(position_mm);
    // Loopback delivery is normally done when `send` returns, but a loaded kernel may defer
    // it; the device keeps only the newest datagram per tick, so a late one could be
    // overtaken by the next. A servo period's fraction of waiting makes each tick see its own.
    std::thread::sleep(std::time::Duration::from_micros(200));
    let s = core.tick(device, field, *k as f64 * DT_S, false);
    *k += 1;
    s
}

/// Time from `from` to the first state whose force is within 1e-9 N of `full`, s.
fn time_to_full(states: &[ServoState], from: usize, full: DVec3) -> Option<f64> {
    states[from..]
        .iter()
        .find(|s| (s.force_n - full).length() < 1e-9)
        .map(|s| s.time_s - states[from].time_s)
}

#[test]
fn an_absurd_pose_over_udp_ramps_down_and_the_force_comes_back_within_250_ms() {
    for absurd in [1e308, 1e155, -1e12, 1e4] {
        let (mut device, mut driver) = udp_pair();
        let mut core = ServoCore::new(&ServoConfig::default(), &device.capabilities());
        let mut field = Spring::default();
        let mut k = 0;
        let mut states = Vec::new();
        for _ in 0..400 {
            states.push(tick_with(
                &mut core,
                &mut device,
                &mut driver,
                &mut field,
                &mut k,
                DVec3::ZERO,
            ));
        }
        let full = states.last().unwrap().force_n;
        assert!((full - DVec3::new(0.0, 0.0, 2.0)).length() < 1e-9, "{full}");
        let bad = tick_with(
            &mut core,
            &mut device,
            &mut driver,
            &mut field,
            &mut k,
            DVec3::new(absurd, 0.0, 0.0),
        );
        assert_eq!(
            bad.pose_fault,
            Some(PoseFault::OutsideWorkspace),
            "{absurd}"
        );
        assert_eq!(bad.safety.mode, SafetyMode::RampingDown);
        assert_eq!(
            bad.tool.position_mm,
            DVec3::ZERO,
            "the published tool is the last good one"
        );
        states.push(bad);
        let first_good = states.len();
        for _ in 0..400 {
            states.push(tick_with(
                &mut core,
                &mut device,
                &mut driver,
                &mut field,
                &mut k,
                DVec3::ZERO,
            ));
        }
        // Never NaN, never above the force before the fault (no spike to the clamp).
        for s in &states {
            assert!(s.force_n.is_finite(), "{absurd}: {s:?}");
            assert!(s.force_n.length() <= 2.0 + 1e-9, "{absurd}: {s:?}");
        }
        // The field and the velocity estimate never saw the absurd pose.
        assert_eq!(field.largest_mm, 0.0, "{absurd}");
        assert_eq!(field.fastest_mm_s, 0.0, "{absurd}");
        assert_eq!(field.restarts, 1, "{absurd}");
        let t = time_to_full(&states, first_good, full).expect("force back");
        assert!(
            t <= 0.25 + 1e-9,
            "{absurd}: full force {t} s after good poses resumed"
        );
        assert!(t >= 0.2, "{absurd}: it fades in ({t} s)");
        assert_eq!(core.safety().counters().watchdog_trips, 1);
    }
}

#[test]
fn after_a_trip_the_output_fades_in_linearly_even_when_the_field_asks_for_more_than_the_clamp() {
    let (mut device, mut driver) = udp_pair();
    let mut core = ServoCore::new(&ServoConfig::default(), &device.capabilities());
    // Deep contact: the field asks for 30 N, ten times the Touch's 3.3 N.
    let mut field = Spring {
        constant_n: Some(DVec3::new(0.0, 0.0, 30.0)),
        ..Spring::default()
    };
    let mut k = 0;
    for _ in 0..400 {
        tick_with(
            &mut core,
            &mut device,
            &mut driver,
            &mut field,
            &mut k,
            DVec3::ZERO,
        );
    }
    assert!((core.safety().last_output_n().z - 3.3).abs() < 1e-12);
    tick_with(
        &mut core,
        &mut device,
        &mut driver,
        &mut field,
        &mut k,
        DVec3::splat(1e308),
    );
    let states: Vec<_> = (0..400)
        .map(|_| {
            tick_with(
                &mut core,
                &mut device,
                &mut driver,
                &mut field,
                &mut k,
                DVec3::ZERO,
            )
        })
        .collect();
    let fade = states
        .iter()
        .position(|s| s.safety.mode == SafetyMode::FadingIn)
        .unwrap();
    let t0 = states[fade].time_s;
    for s in &states[fade..] {
        let want = 3.3 * ((s.time_s - t0) / 0.2).min(1.0);
        // Within the first 3.3 ms the rate limit (1 N/ms) also holds the unfaded force back:
        // a few hundredths of a newton at most.
        assert!(
            (s.force_n.z - want).abs() < 0.06,
            "{:.0} ms into the fade: {} N, want {want} N",
            (s.time_s - t0) * 1e3,
            s.force_n.z
        );
    }
    let at = |ms: f64| states[fade + ms as usize].force_n.z;
    assert!((at(10.0) - 0.165).abs() < 0.01, "10 ms: {}", at(10.0));
    assert!((at(100.0) - 1.65).abs() < 0.01, "100 ms: {}", at(100.0));
    assert!((at(199.0) - 3.2835).abs() < 0.01, "199 ms: {}", at(199.0));
}

#[test]
fn a_100_mm_jump_split_into_five_20_mm_steps_trips_the_watchdog() {
    let (mut device, mut driver) = udp_pair();
    let mut core = ServoCore::new(&ServoConfig::default(), &device.capabilities());
    let mut field = Spring::default();
    let mut k = 0;
    for _ in 0..400 {
        tick_with(
            &mut core,
            &mut device,
            &mut driver,
            &mut field,
            &mut k,
            DVec3::ZERO,
        );
    }
    let steps: Vec<_> = (1..=5)
        .map(|i| {
            tick_with(
                &mut core,
                &mut device,
                &mut driver,
                &mut field,
                &mut k,
                DVec3::new(20.0 * f64::from(i), 0.0, 0.0),
            )
        })
        .collect();
    assert_eq!(steps[0].pose_fault, Some(PoseFault::TooFast));
    assert!(steps[0].safety.inputs.pose_jump);
    assert_eq!(steps[0].safety.mode, SafetyMode::RampingDown);
    assert_eq!(core.safety().counters().watchdog_trips, 1);
    // The ramp runs linearly to zero over 50 ms from the first step: no step of the jump, nor
    // the tool resting at 100 mm, brings the force back meanwhile.
    let f0 = steps[0].force_n.length();
    let t0 = steps[0].time_s;
    let rest: Vec<_> = (0..60)
        .map(|_| {
            tick_with(
                &mut core,
                &mut device,
                &mut driver,
                &mut field,
                &mut k,
                DVec3::new(100.0, 0.0, 0.0),
            )
        })
        .collect();
    for s in steps.iter().chain(&rest).take(51) {
        let want = f0 * (1.0 - (s.time_s - t0) / 0.05).max(0.0);
        assert!((s.force_n.length() - want).abs() < 1e-9, "{s:?}");
    }
}

/// A scripted device: the pose each tick comes from a function of the tick number (`None`:
/// the device reports itself stale).
struct Scripted<F: FnMut(u64) -> Option<DVec3>> {
    pose: F,
    k: u64,
}

impl<F: FnMut(u64) -> Option<DVec3> + Send> HapticDevice for Scripted<F> {
    fn read_state(&mut self) -> Result<ToolState, DeviceError> {
        let p = (self.pose)(self.k);
        self.k += 1;
        match p {
            Some(position_mm) => Ok(ToolState {
                position_mm,
                timestamp_s: self.k as f64 * DT_S,
                ..ToolState::default()
            }),
            None => Err(DeviceError::Stale { age_ms: 60.0 }),
        }
    }
    fn command_force(&mut self, _force_n: DVec3) -> Result<(), DeviceError> {
        Ok(())
    }
    fn capabilities(&self) -> Capabilities {
        Capabilities::geomagic_touch()
    }
}

#[test]
fn whatever_the_fault_full_force_is_back_within_250_ms_of_good_poses() {
    // (name, the fault's pose on ticks 400..405: None = stale)
    let faults: [(&str, Option<DVec3>); 5] = [
        ("nan", Some(DVec3::new(f64::NAN, 0.0, 0.0))),
        ("infinite", Some(DVec3::new(0.0, f64::INFINITY, 0.0))),
        ("outside", Some(DVec3::new(0.0, 0.0, 500.0))),
        ("too fast", Some(DVec3::new(30.0, 0.0, 0.0))),
        ("stale", None),
    ];
    for (name, bad) in faults {
        let device = Scripted {
            pose: move |k| {
                if (400..405).contains(&k) {
                    bad
                } else {
                    Some(DVec3::ZERO)
                }
            },
            k: 0,
        };
        let mut device = device;
        let mut core = ServoCore::new(&ServoConfig::default(), &device.capabilities());
        let mut field = Spring::default();
        let states: Vec<_> = (0..1000)
            .map(|k| core.tick(&mut device, &mut field, k as f64 * DT_S, false))
            .collect();
        let full = states[399].force_n;
        assert!((full.z - 2.0).abs() < 1e-9, "{name}");
        assert!(states.iter().all(|s| s.force_n.is_finite()), "{name}");
        assert_eq!(states[400].safety.mode, SafetyMode::RampingDown, "{name}");
        let t = time_to_full(&states, 405, full).unwrap();
        assert!(t <= 0.25 + 1e-9, "{name}: {t} s");
        assert_eq!(field.restarts, 1, "{name}");
        assert_eq!(field.largest_mm, 0.0, "{name}: the field saw the bad pose");
    }
}

#[test]
fn the_emergency_stop_restarts_the_contact_too() {
    let mut device = Scripted {
        pose: |_| Some(DVec3::ZERO),
        k: 0,
    };
    let mut core = ServoCore::new(&ServoConfig::default(), &device.capabilities());
    let mut field = Spring::default();
    for k in 0..300 {
        core.tick(&mut device, &mut field, k as f64 * DT_S, false);
    }
    let s = core.tick(&mut device, &mut field, 0.3, true);
    assert_eq!(s.force_n, DVec3::ZERO);
    assert_eq!(field.restarts, 1);
    // Held: no further restarts while it stays engaged.
    for k in 301..400 {
        core.tick(&mut device, &mut field, k as f64 * DT_S, true);
    }
    assert_eq!(field.restarts, 1);
}
