//! The UDP bridge against the `clem-udp-driver` binary as a second process on loopback: poses
//! in, forces back, and a safe stop (stale → force ramps to zero, no panic) when the peer stops;
//! the bridge's one owner against an intruder and a stale peer, with the servo running; the
//! driver's own force timeout and command line.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::{SocketAddr, UdpSocket};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use clem_haptics::udp::FORCE_FLAG_STALE;
use clem_haptics::udp::{
    ForcePacket, PosePacket, UdpConfig, UdpDevice, decode_force_packet, decode_pose_packet,
    encode_force_packet, encode_pose_packet,
};
use clem_haptics::{SafetyMode, Servo, ServoConfig, ServoState, ToolState};
use glam::{DQuat, DVec3};

const DRIVER: &str = env!("CARGO_BIN_EXE_clem-udp-driver");

/// Pulls a number out of the driver's one-line JSON summary.
fn json_number(line: &str, key: &str) -> f64 {
    let pat = format!("\"{key}\":");
    let start = line
        .find(&pat)
        .unwrap_or_else(|| panic!("{key} missing in {line}"))
        + pat.len();
    let rest = &line[start..];
    let end = rest.find([',', '}']).unwrap();
    rest[..end].parse().unwrap()
}

/// Where the trainer puts the skin at the insertion site in the device frame, mm (protocol doc,
/// "Frame mapping in the trainer"): the driver's trajectories press into it.
const SKIN_Z_MM: f64 = -40.0;

/// A floor at the skin's z rendered at 0.5 N/mm with 2 N·s/m damping.
fn floor(tool: &ToolState, _dt: f64) -> DVec3 {
    let depth = SKIN_Z_MM - tool.position_mm.z;
    if depth > 0.0 {
        let v = tool.velocity_mm_s.unwrap_or_default().z;
        DVec3::new(0.0, 0.0, (0.5 * depth - 2.0 * v * 1e-3).max(0.0))
    } else {
        DVec3::ZERO
    }
}

#[test]
fn bridge_streams_forces_back_and_stops_safely_when_the_peer_goes_away() {
    let device = UdpDevice::bind("127.0.0.1:0", UdpConfig::default()).unwrap();
    let addr = device.local_addr();
    let counters = device.counters();
    let mut handle = Servo::spawn(device, floor, ServoConfig::default()).unwrap();

    let mut child = Command::new(DRIVER)
        .args([
            "--clem",
            &addr.to_string(),
            "--duration-s",
            "1.5",
            "--trajectory",
            "press",
            "--json",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();

    // While the driver runs: fresh states, pressing into the floor, a force pushing back, and
    // the handle at rest where its hand (0.5 N/mm toward 10 mm into the skin) and the 0.5 N/mm
    // floor balance, 5 mm into the skin (without the force it would rest 10 mm in).
    let start = Instant::now();
    let mut saw_contact_force = false;
    let mut saw_rest_on_floor = false;
    let mut max_force: f64 = 0.0;
    while child.try_wait().unwrap().is_none() {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "the driver hangs"
        );
        let s = handle.state();
        if s.device_error.is_none() && s.force_n.z > 0.2 {
            saw_contact_force = true;
        }
        let v = s.tool.velocity_mm_s.unwrap_or_default().z;
        if s.device_error.is_none()
            && (s.tool.position_mm.z - (SKIN_Z_MM - 5.0)).abs() < 0.5
            && v.abs() < 2.0
        {
            saw_rest_on_floor = true;
        }
        max_force = max_force.max(s.force_n.length());
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(
        saw_contact_force,
        "no force while the driver pressed: {:?}",
        handle.state()
    );

    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "driver failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = String::from_utf8(out.stdout).unwrap();
    let line = line.trim();
    let received = json_number(line, "forces_received");
    let sent = json_number(line, "poses_sent");
    let driver_max = json_number(line, "max_force_n");
    eprintln!("driver: {line}");
    assert!(sent > 500.0, "{line}");
    assert!(received > 100.0, "forces came back: {line}");
    assert!(driver_max > 0.2 && driver_max <= 3.3 + 1e-9, "{line}");
    // The driver's handle was held up by the force. Seen by clem, not in the driver's final
    // pose: on a loaded machine a stall near the end stops the forces and the driver, rightly,
    // lets go.
    assert!(saw_rest_on_floor, "the floor held the handle up: {line}");

    // The peer is gone: the device goes stale and the force ramps to zero.
    let stopped_at = Instant::now();
    let stale: ServoState = loop {
        let s = handle.state();
        if s.safety.mode == SafetyMode::Stopped && s.force_n == DVec3::ZERO {
            break s;
        }
        assert!(
            stopped_at.elapsed() < Duration::from_secs(3),
            "no safe stop: {s:?}"
        );
        std::thread::sleep(Duration::from_millis(2));
    };
    assert_eq!(
        stale.device_error,
        Some(clem_haptics::DeviceErrorKind::Stale)
    );
    assert!(stale.safety.inputs.device_stale);
    assert!(handle.is_running(), "the servo keeps running, safely");

    let report = handle.stop().unwrap();
    assert!(report.stats.watchdog_trips >= 1);
    assert!(report.stats.device_errors > 0);
    assert!(report.stats.ticks > 1000);
    let c = counters.get();
    assert!(c.accepted > 500 && c.sent > 500, "{c:?}");
    assert!(max_force <= 3.3);
}

#[test]
fn driver_refuses_bad_arguments_with_one_line() {
    let out = Command::new(DRIVER)
        .args(["--rate-hz", "-5"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("--rate-hz"), "{err}");
    let out = Command::new(DRIVER).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--clem is required"));
}

/// A constant 1 N push along the device's +z: every force packet of a fresh stream carries it.
fn push(_tool: &ToolState, _dt: f64) -> DVec3 {
    DVec3::new(0.0, 0.0, 1.0)
}

fn pose(sequence: u64) -> [u8; clem_haptics::udp::POSE_PACKET_LEN] {
    encode_pose_packet(&PosePacket {
        sequence,
        driver_time_ns: sequence.wrapping_mul(1_000_000),
        position_mm: DVec3::new(0.0, 0.0, SKIN_Z_MM + 5.0),
        orientation: DQuat::IDENTITY,
        velocity_mm_s: None,
        buttons: 0,
    })
}

/// A non-blocking driver-side socket on loopback.
fn peer_socket() -> UdpSocket {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    s.set_nonblocking(true).unwrap();
    s
}

/// Every force packet waiting at `socket`, with when it was read.
fn drain_forces(socket: &UdpSocket, into: &mut Vec<(Instant, ForcePacket)>) {
    let mut buf = [0u8; 256];
    while let Ok((n, _)) = socket.recv_from(&mut buf) {
        into.push((Instant::now(), decode_force_packet(&buf[..n]).unwrap()));
    }
}

#[test]
fn an_intruder_with_sequence_max_cannot_take_the_force_stream_from_the_owner() {
    let device = UdpDevice::bind("127.0.0.1:0", UdpConfig::default()).unwrap();
    let to = device.local_addr();
    let counters = device.counters();
    let handle = Servo::spawn(device, push, ServoConfig::default()).unwrap();
    let (owner, intruder) = (peer_socket(), peer_socket());
    let (mut to_owner, mut to_intruder) = (Vec::new(), Vec::new());
    let (mut owner_sent, mut intruder_sent) = (0u64, 0u64);
    // The owner's stream first, until its forces come back (a loaded machine may start the
    // servo thread late).
    let established = Instant::now();
    while to_owner.is_empty() {
        assert!(
            established.elapsed() < Duration::from_secs(5),
            "no force came back"
        );
        owner_sent += 1;
        owner.send_to(&pose(owner_sent), to).unwrap();
        std::thread::sleep(Duration::from_millis(1));
        drain_forces(&owner, &mut to_owner);
    }
    let (sent_before, got_before) = (owner_sent, to_owner.len());
    // The outside tester's attack for 1 s: the owner streams at about 1 kHz, the intruder
    // resends a pose with sequence 2^64 − 1 every 20 ms.
    let start = Instant::now();
    let mut next_intrusion = start + Duration::from_millis(50);
    while start.elapsed() < Duration::from_secs(1) {
        owner_sent += 1;
        owner.send_to(&pose(owner_sent), to).unwrap();
        if Instant::now() >= next_intrusion {
            intruder.send_to(&pose(u64::MAX), to).unwrap();
            intruder_sent += 1;
            next_intrusion += Duration::from_millis(20);
        }
        drain_forces(&owner, &mut to_owner);
        drain_forces(&intruder, &mut to_intruder);
        std::thread::sleep(Duration::from_millis(1));
    }
    let (sent_during, got_during) = (owner_sent - sent_before, to_owner.len() - got_before);
    // The owner has stopped: its stale notice, then nothing; the intruder still gets nothing.
    std::thread::sleep(Duration::from_millis(300));
    drain_forces(&owner, &mut to_owner);
    drain_forces(&intruder, &mut to_intruder);
    let report = handle.stop().unwrap();
    let c = counters.get();
    eprintln!(
        "owner sent {owner_sent}, got {}; intruder sent {intruder_sent}; {c:?}; {} ticks",
        to_owner.len(),
        report.stats.ticks
    );

    assert!(to_intruder.is_empty(), "forces reached the intruder");
    assert!(intruder_sent >= 30, "the attack ran: {intruder_sent}");
    // The intruder's poses were rejected as a foreign peer, never decoded into the sequence
    // state: not one of the owner's poses became "out of order".
    assert_eq!(c.out_of_order, 0, "{c:?}");
    assert_eq!(
        c.received,
        c.accepted + c.peers_rejected + c.malformed,
        "{c:?}"
    );
    assert!(
        c.accepted <= owner_sent && c.peers_rejected <= intruder_sent,
        "{c:?}"
    );
    let lost = (owner_sent + intruder_sent).saturating_sub(c.received);
    assert!(
        c.peers_rejected + lost >= intruder_sent,
        "every intruder datagram that arrived was counted: {c:?}, lost {lost}"
    );
    // The owner's forces kept flowing (the tester's driver got 316 of about 2000 under this
    // attack): during the attack at least half as many as it sent poses; overall nearly all
    // that clem sent.
    assert!(
        got_during as u64 * 2 >= sent_during,
        "{got_during} forces for {sent_during} poses"
    );
    assert!(
        to_owner.len() as u64 * 10 >= c.sent * 9,
        "{} of {}",
        to_owner.len(),
        c.sent
    );
    assert!(
        to_owner.iter().all(|(_, f)| f.pose_sequence <= owner_sent),
        "a force echoed the intruder's pose"
    );
}

#[test]
fn a_peer_that_stops_gets_one_stale_notice_and_then_no_more_forces() {
    let config = UdpConfig::default();
    let timeout = config.timeout;
    let device = UdpDevice::bind("127.0.0.1:0", config).unwrap();
    let to = device.local_addr();
    let counters = device.counters();
    let handle = Servo::spawn(device, push, ServoConfig::default()).unwrap();
    let owner = peer_socket();
    let mut streaming = Vec::new();
    // Stream until 200 forces have come back (a loaded machine may start the servo late).
    let start = Instant::now();
    let mut seq = 0;
    while streaming.len() < 200 {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "forces: {}",
            streaming.len()
        );
        drain_forces(&owner, &mut streaming);
        seq += 1;
        owner.send_to(&pose(seq), to).unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    drain_forces(&owner, &mut streaming);
    let last_pose_at = Instant::now();
    seq += 1;
    owner.send_to(&pose(seq), to).unwrap();

    // Listen until 300 ms after the stale notice (or give up 3 s after the last pose).
    let mut after = Vec::new();
    let mut notice_at = None;
    let mut sent_at_notice = 0;
    loop {
        drain_forces(&owner, &mut after);
        if notice_at.is_none()
            && let Some((t, _)) = after.iter().find(|(_, f)| f.flags & FORCE_FLAG_STALE != 0)
        {
            notice_at = Some(*t);
            sent_at_notice = counters.get().sent;
        }
        match notice_at {
            Some(t) if t.elapsed() > Duration::from_millis(300) => break,
            None if last_pose_at.elapsed() > Duration::from_secs(3) => break,
            _ => std::thread::sleep(Duration::from_millis(1)),
        }
    }
    let sent_at_end = counters.get().sent;
    handle.stop().unwrap();
    eprintln!(
        "{} forces while streaming, {} after the last pose",
        streaming.len(),
        after.len()
    );

    assert!(streaming.iter().all(|(_, f)| f.flags == 0));
    let fresh = streaming.last().unwrap().1.force_n.z;
    assert!(
        fresh > 0.5,
        "a fresh stream carries the field's 1 N (faded in): {fresh}"
    );
    let notice_at = notice_at.expect("no stale notice");
    let (last_at, last) = *after.last().unwrap();
    assert_eq!(
        last.flags, FORCE_FLAG_STALE,
        "the stale notice is the last packet"
    );
    assert_eq!(last.force_n, DVec3::ZERO);
    assert_eq!(last_at, notice_at);
    assert_eq!(
        sent_at_end, sent_at_notice,
        "clem sent nothing after the notice"
    );
    assert_eq!(
        after
            .iter()
            .filter(|(_, f)| f.flags & FORCE_FLAG_STALE != 0)
            .count(),
        1
    );
    // The notice waited for the timeout; what came before it is at most one packet per 1 ms
    // servo tick of that wait (the old bridge sent 1 kHz forever: 300 more in this window).
    let waited = notice_at - last_pose_at;
    assert!(waited >= timeout, "stale after {waited:?}");
    let ticks_waited = (waited.as_secs_f64() * 1e3).ceil() as usize;
    assert!(
        after.len() <= ticks_waited + 3,
        "{} packets in {waited:?}",
        after.len()
    );
    assert!(after[..after.len() - 1].iter().all(|(_, f)| f.flags == 0));
}

#[test]
fn driver_help_exits_zero_with_usage_on_stdout() {
    for flag in ["--help", "-h"] {
        let out = Command::new(DRIVER).arg(flag).output().unwrap();
        assert_eq!(out.status.code(), Some(0), "{flag}");
        let usage = String::from_utf8(out.stdout).unwrap();
        assert!(usage.starts_with("usage: clem-udp-driver"), "{usage}");
        for option in ["--clem", "--trajectory", "insert", "-40 mm"] {
            assert!(usage.contains(option), "{option} in {usage}");
        }
        assert!(out.stderr.is_empty());
    }
}

#[test]
fn driver_zeroes_its_force_when_clem_stops_and_takes_forces_only_from_clem() {
    let clem = UdpSocket::bind("127.0.0.1:0").unwrap();
    clem.set_read_timeout(Some(Duration::from_millis(5)))
        .unwrap();
    let intruder = UdpSocket::bind("127.0.0.1:0").unwrap();
    let child = Command::new(DRIVER)
        .args([
            "--clem",
            &clem.local_addr().unwrap().to_string(),
            "--duration-s",
            "1",
            "--trajectory",
            "still",
            "--json",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Play clem for 400 ms: a 1 N force back for every pose; now and then a foreign 3 N force
    // packet with the largest sequence there is. Then silence.
    let mut buf = [0u8; 256];
    let mut driver: Option<SocketAddr> = None;
    let (mut sequence, mut intruder_sent) = (0u64, 0u64);
    let start = Instant::now();
    while start.elapsed() < Duration::from_millis(400) || driver.is_none() {
        assert!(start.elapsed() < Duration::from_secs(5), "no pose came");
        let Ok((n, from)) = clem.recv_from(&mut buf) else {
            continue;
        };
        let p = decode_pose_packet(&buf[..n]).unwrap();
        driver = Some(from);
        sequence += 1;
        let force = |sequence, z| ForcePacket {
            sequence,
            clem_time_ns: 0,
            pose_sequence: p.sequence,
            pose_driver_time_ns: p.driver_time_ns,
            force_n: DVec3::new(0.0, 0.0, z),
            flags: 0,
        };
        clem.send_to(&encode_force_packet(&force(sequence, 1.0)), from)
            .unwrap();
        if sequence.is_multiple_of(50) {
            intruder
                .send_to(&encode_force_packet(&force(u64::MAX, 3.0)), from)
                .unwrap();
            intruder_sent += 1;
        }
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = String::from_utf8(out.stdout).unwrap();
    let line = line.trim();
    eprintln!("driver: {line}; intruder sent {intruder_sent}");
    assert!(json_number(line, "forces_received") >= 50.0, "{line}");
    assert_eq!(
        json_number(line, "max_force_n"),
        1.0,
        "only clem's force: {line}"
    );
    let rejected = json_number(line, "peers_rejected");
    assert!(intruder_sent >= 2, "{intruder_sent}");
    assert!(
        rejected >= 1.0 && rejected <= intruder_sent as f64,
        "{line}"
    );
    // Clem went quiet 600 ms before the driver's end: the force it applies is zero.
    assert!(json_number(line, "force_timeouts") >= 1.0, "{line}");
    let last = line
        .split("\"last_force_n\":[")
        .nth(1)
        .and_then(|r| r.split(']').next())
        .unwrap();
    assert_eq!(last, "0,0,0", "{line}");
}
