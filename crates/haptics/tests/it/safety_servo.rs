//! The servo's safety end to end: stale device, stale force-field inputs, pose jumps, the
//! emergency stop and the force clamp, on a simulated clock and on the real-time thread.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::{Duration, Instant};

use clem_haptics::{
    Capabilities, ContactPlane, DeviceError, HapticDevice, LocalContact, SafetyMode, Servo,
    ServoConfig, ServoCore, ServoState, SurfaceField, SurfaceFieldConfig, TargetSource, ToolState,
    VirtualClock, VirtualDevice, VirtualDeviceConfig,
};
use glam::DVec3;

const DT_S: f64 = 1e-3;

fn stepped_device(target: DVec3) -> VirtualDevice {
    VirtualDevice::new(
        VirtualDeviceConfig {
            clock: VirtualClock::Stepped { dt_s: DT_S },
            initial_position_mm: target,
            ..VirtualDeviceConfig::default()
        },
        TargetSource::Fixed(target),
    )
}

/// A wrapper that can make a device go silent or jump.
struct Faulty {
    inner: VirtualDevice,
    silent: bool,
    offset_mm: DVec3,
}

impl HapticDevice for Faulty {
    fn read_state(&mut self) -> Result<ToolState, DeviceError> {
        let mut s = self.inner.read_state()?;
        if self.silent {
            return Err(DeviceError::Stale { age_ms: 60.0 });
        }
        s.position_mm += self.offset_mm;
        Ok(s)
    }
    fn command_force(&mut self, force_n: DVec3) -> Result<(), DeviceError> {
        self.inner.command_force(force_n)
    }
    fn capabilities(&self) -> Capabilities {
        self.inner.capabilities()
    }
}

fn constant(f: DVec3) -> impl FnMut(&ToolState, f64) -> DVec3 + Send {
    move |_: &ToolState, _: f64| f
}

/// Runs `n` ticks from tick `from`, calling `before` ahead of each.
fn run(
    core: &mut ServoCore,
    dev: &mut Faulty,
    field: &mut impl clem_haptics::ForceField,
    from: usize,
    n: usize,
) -> Vec<ServoState> {
    (from..from + n)
        .map(|i| core.tick(dev, field, i as f64 * DT_S, false))
        .collect()
}

/// Checks a linear ramp from `f0` to zero over 50 ms starting at `states[0]`.
fn assert_linear_ramp(states: &[ServoState], f0: f64) {
    let t0 = states[0].time_s;
    for s in states {
        let want = (f0 * (1.0 - (s.time_s - t0) / 0.05)).max(0.0);
        assert!(
            (s.force_n.length() - want).abs() < 1e-6,
            "t = {:.3}: {} N, want {want} N",
            s.time_s - t0,
            s.force_n.length()
        );
    }
    // Zero from 50 ms on (to within a tick's rounding of the ramp's end).
    let last = states.last().unwrap();
    assert!(last.time_s - t0 >= 0.05);
    assert!(last.force_n.length() < 1e-9, "{:?}", last.force_n);
}

#[test]
fn watchdog_ramps_to_zero_when_the_device_goes_stale() {
    let mut dev = Faulty {
        inner: stepped_device(DVec3::ZERO),
        silent: false,
        offset_mm: DVec3::ZERO,
    };
    let mut core = ServoCore::new(&ServoConfig::default(), &dev.capabilities());
    let mut field = constant(DVec3::new(0.0, 1.5, 0.0));
    let warm = run(&mut core, &mut dev, &mut field, 0, 300);
    assert_eq!(warm.last().unwrap().force_n.y, 1.5, "faded in after 200 ms");
    dev.silent = true;
    let stale = run(&mut core, &mut dev, &mut field, 300, 100);
    assert!(stale.iter().all(|s| s.safety.inputs.device_stale));
    assert_linear_ramp(&stale, 1.5);
    assert_eq!(stale.last().unwrap().safety.mode, SafetyMode::Stopped);
    // Back: fades in again, no jump.
    dev.silent = false;
    let back = run(&mut core, &mut dev, &mut field, 400, 300);
    assert_eq!(back[0].safety.mode, SafetyMode::FadingIn);
    for w in back.windows(2) {
        assert!((w[1].force_n - w[0].force_n).length() <= 1.0 + 1e-12);
    }
    assert_eq!(back.last().unwrap().force_n.y, 1.5);
}

#[test]
fn watchdog_ramps_to_zero_when_the_field_inputs_go_stale() {
    let mut dev = Faulty {
        inner: stepped_device(DVec3::new(0.0, 0.0, -4.0)),
        silent: false,
        offset_mm: DVec3::ZERO,
    };
    let (mut field, mut publisher) = SurfaceField::new(SurfaceFieldConfig::default());
    let contact = LocalContact {
        plane: ContactPlane::new(DVec3::ZERO, DVec3::Z),
        layer: None,
    };
    let mut core = ServoCore::new(&ServoConfig::default(), &dev.capabilities());
    let mut states = Vec::new();
    for i in 0..400 {
        if i % 16 == 0 {
            publisher.publish(contact);
        }
        states.push(core.tick(&mut dev, &mut field, i as f64 * DT_S, false));
    }
    let pressing = states.last().unwrap().force_n.length();
    assert!(pressing > 0.5, "{pressing}");
    // The frame thread stops publishing: stale after 100 ms, then a 50 ms ramp.
    let mut later = Vec::new();
    for i in 400..700 {
        later.push(core.tick(&mut dev, &mut field, i as f64 * DT_S, false));
    }
    let first_stale = later
        .iter()
        .position(|s| s.safety.inputs.inputs_stale)
        .unwrap();
    assert!(
        (first_stale as f64 * DT_S - 0.1).abs() < 0.02,
        "{first_stale}"
    );
    let f0 = later[first_stale - 1].force_n.length();
    assert_linear_ramp(&later[first_stale..], f0);
    assert_eq!(later.last().unwrap().force_n, DVec3::ZERO);
}

#[test]
fn watchdog_ramps_to_zero_on_a_pose_jump() {
    let mut dev = Faulty {
        inner: stepped_device(DVec3::ZERO),
        silent: false,
        offset_mm: DVec3::ZERO,
    };
    let mut core = ServoCore::new(&ServoConfig::default(), &dev.capabilities());
    // A field that would push hard once the pose jumps (a spring to the origin).
    let mut field = |t: &ToolState, _: f64| DVec3::new(0.0, 0.0, 1.0) - 0.5 * t.position_mm;
    let before = run(&mut core, &mut dev, &mut field, 0, 300);
    let f0 = before.last().unwrap().force_n.length();
    assert!(f0 > 0.1);
    dev.offset_mm = DVec3::new(0.0, 0.0, 30.0); // a 30 mm jump in one tick (tracking glitch)
    let after = run(&mut core, &mut dev, &mut field, 300, 100);
    assert!(after[0].safety.inputs.pose_jump);
    // The jumped pose is refused: the field is not asked, the published tool is the last good.
    assert_eq!(after[0].tool, before.last().unwrap().tool);
    assert_eq!(after[0].field_force_n, before.last().unwrap().field_force_n);
    // 20 ms later the new pose is accepted and the field asks for about 14 N; the output
    // only ramps down from where it was.
    assert!(after[30].field_force_n.length() > 10.0);
    assert_linear_ramp(&after[..51], f0);
    // The jump is over: the force fades back in (toward the field's value, rate limited).
    assert_eq!(after[99].safety.mode, SafetyMode::FadingIn);
    assert!(after[99].force_n.length() > 0.0);
}

#[test]
fn emergency_stop_zeroes_force_at_once_and_latches_on_the_real_time_servo() {
    let device = VirtualDevice::new(
        VirtualDeviceConfig::default(),
        TargetSource::Fixed(DVec3::ZERO),
    );
    let field = |_: &ToolState, _: f64| DVec3::new(0.0, 0.0, 2.0);
    let mut handle = Servo::spawn(device, field, ServoConfig::default()).unwrap();
    let wait_for = |handle: &mut clem_haptics::ServoHandle, what: &dyn Fn(&ServoState) -> bool| {
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            let s = handle.state();
            if what(&s) {
                return s;
            }
            assert!(Instant::now() < deadline, "timed out; last state {s:?}");
            std::thread::sleep(Duration::from_millis(1));
        }
    };
    wait_for(&mut handle, &|s| s.force_n.z == 2.0);
    let switch = handle.emergency_stop_switch();
    switch.engage();
    let stopped = wait_for(&mut handle, &|s| s.safety.mode == SafetyMode::EmergencyStop);
    assert_eq!(stopped.force_n, DVec3::ZERO);
    // Latched: stays zero while engaged.
    std::thread::sleep(Duration::from_millis(50));
    let s = handle.state();
    assert_eq!(s.force_n, DVec3::ZERO);
    assert_eq!(s.safety.mode, SafetyMode::EmergencyStop);
    handle.reset_emergency_stop();
    wait_for(&mut handle, &|s| s.safety.mode != SafetyMode::EmergencyStop);
    wait_for(&mut handle, &|s| s.force_n.z == 2.0);
    let report = handle.stop().unwrap();
    assert_eq!(
        report.device.capabilities().max_force_n,
        3.3,
        "the device comes back"
    );
}

#[test]
fn recorded_forces_never_exceed_the_clamp() {
    let device = VirtualDevice::new(
        VirtualDeviceConfig::default(),
        TargetSource::Fixed(DVec3::ZERO),
    );
    let mut k = 0u64;
    // An absurd field: up to 1000 N in changing directions, NaN now and then.
    let field = move |_: &ToolState, _: f64| {
        k += 1;
        if k.is_multiple_of(101) {
            return DVec3::splat(f64::NAN);
        }
        let a = k as f64 * 0.37;
        DVec3::new(a.cos(), a.sin(), (a * 0.3).cos()) * 1000.0
    };
    let config = ServoConfig {
        record_capacity: 4096,
        ..ServoConfig::default()
    };
    let mut handle = Servo::spawn(device, field, config).unwrap();
    let records = handle.take_records().unwrap();
    let recorder = std::thread::spawn(move || {
        let mut n = 0;
        let mut max: f64 = 0.0;
        for r in records.iter() {
            n += 1;
            max = max.max(r.force_n.length());
        }
        (n, max)
    });
    std::thread::sleep(Duration::from_millis(400));
    let report = handle.stop().unwrap();
    let (n, max) = recorder.join().unwrap();
    assert!(n > 0);
    assert!(max <= 3.3 * (1.0 + 1e-12), "{max}");
    assert!(report.stats.clamped_ticks > 0 || report.stats.rate_limited_ticks > 0);
    assert!(report.stats.non_finite_forces > 0);
}
