//! The trainer window's device is opened before the window: a UDP address that is in use or
//! is not an address is one line on stderr naming it and a non-zero exit (not a window left
//! waiting under "The scene could not be loaded"). Run without a display, so that a device
//! that does open reaches the no-display refusal instead of a window.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::UdpSocket;
use std::process::Command;

/// Runs `clem ARGS` without a display; returns the exit code and the stderr lines.
fn clem_without_display(args: &[&str]) -> (Option<i32>, Vec<String>) {
    let out = Command::new(env!("CARGO_BIN_EXE_clem"))
        .args(args)
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
    (
        out.status.code(),
        stderr.lines().map(str::to_owned).collect(),
    )
}

/// The one error line of a refused start.
fn refused(args: &[&str]) -> String {
    let (code, lines) = clem_without_display(args);
    assert!(
        code.is_some_and(|c| c != 0),
        "{args:?} should fail: {code:?}"
    );
    assert_eq!(lines.len(), 1, "{args:?}: expected one line: {lines:?}");
    lines[0].clone()
}

#[test]
fn a_udp_port_in_use_is_refused_before_the_window() {
    let taken = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let device = format!("udp:{addr}");
    for args in [
        vec!["sim", "--device", device.as_str()],
        vec!["sim", "--device", device.as_str(), "--stereo", "anaglyph"],
    ] {
        let line = refused(&args);
        assert!(line.starts_with("clem: error: "), "{line}");
        assert!(
            line.contains(&format!("UDP haptic bridge on {addr}")),
            "{line}"
        );
        assert!(line.contains("in use"), "{line}");
        assert!(!line.contains("no display"), "{line}");
    }
    drop(taken);
}

#[test]
fn a_udp_device_that_is_not_an_address_is_refused_before_the_window() {
    for addr in ["not-an-address", "127.0.0.1:99999"] {
        let device = format!("udp:{addr}");
        let line = refused(&["sim", "--device", &device]);
        assert!(
            line.contains(&format!("UDP haptic bridge on {addr}")),
            "{line}"
        );
        assert!(!line.contains("no display"), "{line}");
    }
}

#[test]
fn a_udp_device_that_opens_gets_as_far_as_the_display() {
    // The same command with a free port: the device opens, and the start stops only for want
    // of a display (so the refusals above are the device's own).
    let line = refused(&["sim", "--device", "udp:127.0.0.1:0"]);
    assert!(line.contains("no display"), "{line}");
    assert!(!line.contains("UDP"), "{line}");
}
