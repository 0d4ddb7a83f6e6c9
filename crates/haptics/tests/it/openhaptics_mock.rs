//! The OpenHaptics device against a stand-in libHD (tests/support/mock_libhd.c, compiled here
//! with the system C compiler): loading at run time, capabilities, the scheduler callback's
//! frames, state and force plumbing, errors. Skips with a printed reason when no C compiler.
#![cfg(feature = "openhaptics")]
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use clem_haptics::{DeviceError, HapticDevice, OpenHapticsDevice};
use glam::{DQuat, DVec3};

fn build_mock() -> Option<PathBuf> {
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/support/mock_libhd.c");
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("libHD_mock.so");
    let status = Command::new("cc")
        .args(["-shared", "-fPIC", "-O1", "-o"])
        .arg(&out)
        .arg(&src)
        .arg("-lpthread")
        .status();
    match status {
        Ok(s) if s.success() => Some(out),
        other => {
            eprintln!("skipping: could not compile the mock libHD with cc ({other:?})");
            None
        }
    }
}

#[test]
fn device_runs_against_a_stand_in_libhd() {
    if !cfg!(target_os = "linux") {
        eprintln!("skipping: the mock libHD is built for Linux");
        return;
    }
    let Some(lib) = build_mock() else { return };
    let path = lib.to_str().unwrap();
    let mut dev = OpenHapticsDevice::open_with_library_names(&["/nonexistent/libHD.so", path])
        .expect("opens through the second name");
    let caps = dev.capabilities();
    assert_eq!(caps.name, "OpenHaptics MockTouch");
    assert_eq!(caps.max_force_n, 3.3);
    assert_eq!(caps.max_continuous_force_n, Some(0.88));
    assert_eq!(caps.max_stiffness_n_per_mm, 0.9);
    assert_eq!(caps.workspace_max_mm, DVec3::new(80.0, 60.0, 35.0));

    std::thread::sleep(Duration::from_millis(30));
    assert!(dev.frames() > 5, "the scheduler runs the callback");
    let s = dev.read_state().unwrap();
    assert_eq!(s.position_mm, DVec3::new(1.0, 2.0, 3.0));
    assert_eq!(s.buttons, 1);
    assert!(
        s.orientation
            .angle_between(DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2))
            < 1e-9
    );
    assert_eq!(s.velocity_mm_s, Some(DVec3::ZERO));

    // A force moves the mock stylus (10 mm/s per N): it reached the device through frames.
    dev.command_force(DVec3::new(0.0, 0.0, 1.0)).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let s2 = dev.read_state().unwrap();
    let dz = s2.position_mm.z - 3.0;
    assert!(dz > 0.3 && dz < 3.0, "moved {dz} mm");
    assert_eq!(s2.velocity_mm_s, Some(DVec3::new(0.0, 0.0, 10.0)));
    assert_eq!(dev.last_error_code(), 0);

    // A force the device refuses raises an HD force error, reported but not fatal.
    dev.command_force(DVec3::new(0.0, 0.0, 100.0)).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    assert_eq!(dev.last_error_code(), 0x0201);
    assert!(dev.read_state().is_ok());
    dev.command_force(DVec3::ZERO).unwrap();

    // Stale once the frames stop being fresh (timeout shorter than a frame is impossible to
    // meet).
    dev.set_timeout(Duration::ZERO);
    std::thread::sleep(Duration::from_millis(5));
    assert!(matches!(dev.read_state(), Err(DeviceError::Stale { .. })));
    drop(dev); // stops the scheduler, unschedules, disables: no crash
}
