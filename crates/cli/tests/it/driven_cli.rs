//! `clem sim --headless --device udp:ADDR --duration-s S`: the servo on the UDP bridge with a
//! driver (this test) moving the tool, faults sent as the exact packets (issue 17, item 5): an
//! absurd pose, a second peer with a spoofed sequence, the driver falling silent; the JSON's
//! `safety` reports each.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use clem_haptics::udp::{PosePacket, encode_pose_packet};
use common::{fails, json};
use glam::{DQuat, DVec3};
use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn pose(sequence: u64, position_mm: DVec3) -> [u8; 112] {
    encode_pose_packet(&PosePacket {
        sequence,
        driver_time_ns: sequence.wrapping_mul(1_000_000),
        position_mm,
        orientation: DQuat::IDENTITY,
        velocity_mm_s: None,
        buttons: 0,
    })
}

#[test]
fn a_driven_run_reports_the_absurd_pose_the_intruder_and_the_silence() {
    // A free port for clem (bound and released; the OS does not hand it out again at once).
    let port = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let address = format!("127.0.0.1:{port}");
    let mut child = Command::new(env!("CARGO_BIN_EXE_clem"))
        .args([
            "sim",
            "--headless",
            "--device",
            &format!("udp:{address}"),
            "--duration-s",
            "3",
            "--json",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until clem listens.
    let mut stderr = BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    stderr.read_line(&mut line).unwrap();
    assert!(line.contains("listening for a driver"), "{line}");
    let driver = UdpSocket::bind("127.0.0.1:0").unwrap();
    driver.connect(&address).unwrap();
    let intruder = UdpSocket::bind("127.0.0.1:0").unwrap();
    intruder.connect(&address).unwrap();
    driver.set_nonblocking(true).unwrap();
    // The stylus held 5 mm in front of the skin (device z = −35 mm: the skin is at −40 mm),
    // one pose per ms. Once clem's servo answers (its first force packet), 0.5 s later one
    // poses at x = 1e308 for 30 ms, at 0.7 s the intruder, and at 1.5 s the driver falls
    // silent. The absurd pose lasts 30 ms because clem keeps only the newest datagram per
    // tick: on a loaded machine a single one can be overtaken before the servo reads it.
    let start = Instant::now();
    let mut seq = 0u64;
    let mut answered_at = None;
    let mut buf = [0u8; 128];
    loop {
        seq += 1;
        if answered_at.is_none() && driver.recv(&mut buf).is_ok() {
            answered_at = Some(seq);
        }
        let since = answered_at.map_or(0, |a| seq - a);
        if since >= 1500 || start.elapsed() > Duration::from_secs(20) {
            break;
        }
        let x = if (500..530).contains(&since) {
            1e308
        } else {
            0.0
        };
        driver.send(&pose(seq, DVec3::new(x, 0.0, -35.0))).unwrap();
        if since == 700 {
            intruder
                .send(&pose(u64::MAX, DVec3::new(0.0, 0.0, -60.0)))
                .unwrap();
        }
        std::thread::sleep(
            Duration::from_secs_f64(seq as f64 * 1e-3).saturating_sub(start.elapsed()),
        );
    }
    assert!(answered_at.is_some(), "clem's servo never answered");
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json(&common::Run {
        code: 0,
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::new(),
    });
    let safety = &v["safety"];
    eprintln!("safety: {safety}");
    let causes: Vec<&str> = safety["trips"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["cause"].as_str().unwrap())
        .collect();
    assert!(causes.contains(&"pose_outside_workspace"), "{safety}");
    // The driver falls silent 1.5 s after the first answer, before the 3 s run ends: a stale period.
    assert!(causes.contains(&"device_stale"), "{safety}");
    assert!(safety["stale_periods"].as_u64().unwrap() >= 1, "{safety}");
    assert!(safety["peers_rejected"].as_u64().unwrap() >= 1, "{safety}");
    assert_eq!(safety["non_finite_forces"], 0, "{safety}");
    // The stylus stays 5 mm in front of the skin and the absurd pose is refused: the device
    // is never pushed.
    assert_eq!(safety["max_rendered_force_n"], 0.0, "{safety}");
}

#[test]
fn driven_runs_refuse_what_cannot_apply() {
    fails(
        &["sim", "--headless", "--device", "udp:127.0.0.1:0"],
        &["--duration-s"],
    );
    fails(&["sim", "--headless", "--duration-s", "2"], &["--script"]);
    fails(
        &[
            "sim",
            "--headless",
            "--device",
            "udp:127.0.0.1:0",
            "--duration-s",
            "0",
        ],
        &["--duration-s 0"],
    );
    fails(
        &[
            "sim",
            "--headless",
            "--device",
            "udp:not-an-address",
            "--duration-s",
            "1",
        ],
        &["not-an-address"],
    );
}
