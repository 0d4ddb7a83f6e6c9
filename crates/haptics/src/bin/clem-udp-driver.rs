//! `clem-udp-driver`: plays a simulated haptic device against clem over the UDP protocol of
//! `crates/haptics/docs/udp-protocol.md`. It runs a [`VirtualDevice`] (a Touch-like handle held
//! by a simulated hand following a trajectory), streams its pose to clem at the given rate and
//! applies the forces clem sends back to the handle. It is the second process of the loopback
//! test and a template for real drivers.
//!
//! ```text
//! clem-udp-driver --clem 127.0.0.1:7777 [--bind 127.0.0.1:0] [--duration-s 2]
//!                 [--rate-hz 1000] [--trajectory press|circle|insert|still] [--json]
//! ```
//!
//! It takes force packets only from the `--clem` address, applies the newest one and applies
//! zero force when none has arrived for 50 ms ([`ForceReceiver`]). The trajectories are in the
//! device frame as the trainer maps it (protocol doc, "Frame mapping in the trainer"): the skin
//! at the insertion site is at z = −40 mm.
//!
//! On exit it prints one summary line (JSON with `--json`): poses sent, forces received,
//! the largest force magnitude received, the force applied at the end, the round-trip time
//! percentiles.

use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clem_haptics::udp::{ForceReceiver, PosePacket, decode_force_packet, encode_pose_packet};
use clem_haptics::{HapticDevice, Histogram, VirtualClock, VirtualDevice, VirtualDeviceConfig};
use glam::DVec3;

const USAGE: &str = "\
usage: clem-udp-driver --clem HOST:PORT [options]

Plays a simulated Touch-like device against clem's UDP bridge (--device udp:HOST:PORT).

  --clem HOST:PORT     where clem listens (required); force packets from elsewhere are dropped
  --bind HOST:PORT     this driver's address (default 127.0.0.1:0)
  --duration-s S       how long to run (default 2)
  --rate-hz HZ         pose rate, (0, 20000] (default 1000)
  --trajectory NAME    press | circle | insert | still (default press); in the trainer the
                       skin at the insertion site is at device z = -40 mm:
                         press   from 5 mm above the skin to 10 mm into it over 1 s, held
                         circle  a 20 mm circle at 0.5 Hz, 2 mm into the skin
                         insert  from 5 mm above the skin to 30 mm under it over 3 s, held
                         still   held at the device origin, 40 mm in front of the skin
  --json               print the summary as one line of JSON
  -h, --help           print this and exit";

/// Where the skin at the trainer's `insertion_site` lies along the device's z axis, mm: the
/// trainer places the device origin `REAL_DEVICE_STANDOFF_MM` = 40 mm in front of it, device
/// z pointing anterior (crates/app/src/device.rs, `SceneMappedDevice::front_view`).
const SKIN_Z_MM: f64 = -40.0;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Trajectory {
    /// Down from 5 mm above the skin to 10 mm into it over 1 s, then held.
    Press,
    /// A 20 mm circle in the x-y plane at 0.5 Hz, 2 mm into the skin.
    Circle,
    /// Down from 5 mm above the skin to 30 mm under it over 3 s (11.7 mm/s), then held.
    Insert,
    /// Held at the device origin (40 mm in front of the skin: touches nothing).
    Still,
}

#[derive(Debug)]
struct Args {
    clem: SocketAddr,
    bind: String,
    duration_s: f64,
    rate_hz: f64,
    trajectory: Trajectory,
    json: bool,
}

/// What the command line asks for.
#[derive(Debug)]
enum Command {
    Run(Args),
    Help,
}

fn parse_args(mut it: impl Iterator<Item = String>) -> Result<Command, String> {
    let mut clem = None;
    let mut bind = "127.0.0.1:0".to_string();
    let mut duration_s = 2.0;
    let mut rate_hz = 1000.0;
    let mut trajectory = Trajectory::Press;
    let mut json = false;
    while let Some(arg) = it.next() {
        let mut value = |name: &str| it.next().ok_or(format!("{name} needs a value"));
        match arg.as_str() {
            "--clem" => {
                let v = value("--clem")?;
                clem = Some(
                    v.to_socket_addrs()
                        .map_err(|e| format!("--clem {v}: {e}"))?
                        .next()
                        .ok_or(format!("--clem {v}: no address"))?,
                );
            }
            "--bind" => bind = value("--bind")?,
            "--duration-s" => {
                let v = value("--duration-s")?;
                duration_s = v
                    .parse()
                    .ok()
                    .filter(|d: &f64| d.is_finite() && *d >= 0.0)
                    .ok_or(format!("--duration-s {v}: not a non-negative number"))?;
            }
            "--rate-hz" => {
                let v = value("--rate-hz")?;
                rate_hz = v
                    .parse()
                    .ok()
                    .filter(|r: &f64| r.is_finite() && *r > 0.0 && *r <= 20_000.0)
                    .ok_or(format!("--rate-hz {v}: not a rate in (0, 20000]"))?;
            }
            "--trajectory" => {
                let v = value("--trajectory")?;
                trajectory = match v.as_str() {
                    "press" => Trajectory::Press,
                    "circle" => Trajectory::Circle,
                    "insert" => Trajectory::Insert,
                    "still" => Trajectory::Still,
                    _ => {
                        return Err(format!(
                            "--trajectory {v}: expected press, circle, insert or still"
                        ));
                    }
                };
            }
            "--json" => json = true,
            "-h" | "--help" => return Ok(Command::Help),
            other => return Err(format!("unknown argument {other}; see --help")),
        }
    }
    Ok(Command::Run(Args {
        clem: clem.ok_or("--clem is required; see --help")?,
        bind,
        duration_s,
        rate_hz,
        trajectory,
        json,
    }))
}

fn target(trajectory: Trajectory, t: f64) -> DVec3 {
    match trajectory {
        Trajectory::Press => DVec3::new(0.0, 0.0, SKIN_Z_MM + 5.0 - 15.0 * t.min(1.0)),
        Trajectory::Circle => {
            let w = std::f64::consts::PI * t;
            DVec3::new(20.0 * w.cos(), 20.0 * w.sin(), SKIN_Z_MM - 2.0)
        }
        Trajectory::Insert => DVec3::new(0.0, 0.0, SKIN_Z_MM + 5.0 - 35.0 * (t / 3.0).min(1.0)),
        Trajectory::Still => DVec3::ZERO,
    }
}

#[derive(Debug, Default)]
struct Summary {
    poses_sent: u64,
    send_errors: u64,
    forces_received: u64,
    forces_dropped: u64,
    peers_rejected: u64,
    malformed: u64,
    max_force_n: f64,
    /// The force applied on the last tick (zero once clem's packets have stopped for 50 ms).
    last_force_n: DVec3,
    stale_flags: u64,
    /// How often the force stream stopped for the timeout while it had been flowing.
    force_timeouts: u64,
}

fn run(args: &Args) -> Result<(Summary, Histogram, DVec3), String> {
    let socket =
        UdpSocket::bind(&args.bind).map_err(|e| format!("cannot bind {}: {e}", args.bind))?;
    socket
        .set_nonblocking(true)
        .map_err(|e| format!("cannot make the socket non-blocking: {e}"))?;
    let period_s = 1.0 / args.rate_hz;
    let trajectory = args.trajectory;
    let config = VirtualDeviceConfig {
        initial_position_mm: target(trajectory, 0.0),
        clock: VirtualClock::Stepped { dt_s: period_s },
        ..VirtualDeviceConfig::default()
    };
    let mut device = VirtualDevice::scripted(config, move |t| target(trajectory, t));
    let mut summary = Summary::default();
    let mut rtt_us = Histogram::new(1.0, 100_000);
    let mut forces = ForceReceiver::default();
    let mut force_live = false;
    let mut buf = [0u8; 2048];
    let epoch = Instant::now();
    let period = Duration::from_secs_f64(period_s);
    let end = epoch + Duration::from_secs_f64(args.duration_s);
    let mut deadline = epoch;
    let mut sequence = 0u64;
    while Instant::now() < end {
        spin_sleep::sleep_until(deadline);
        deadline += period;
        // Forces first: keep the newest one received from clem.
        loop {
            match socket.recv_from(&mut buf) {
                // Only clem may push the motor: anyone else's packets are dropped unread.
                Ok((_, from)) if from != args.clem => summary.peers_rejected += 1,
                Ok((n, _)) => match decode_force_packet(&buf[..n]) {
                    Ok(f) if forces.receive(f, Instant::now()) => {
                        summary.forces_received += 1;
                        summary.max_force_n = summary.max_force_n.max(f.force_n.length());
                        if f.flags & clem_haptics::udp::FORCE_FLAG_STALE != 0 {
                            summary.stale_flags += 1;
                        }
                        if f.pose_sequence > 0 {
                            let now_ns = epoch.elapsed().as_nanos() as u64;
                            rtt_us
                                .record(now_ns.saturating_sub(f.pose_driver_time_ns) as f64 * 1e-3);
                        }
                    }
                    Ok(_) => summary.forces_dropped += 1,
                    Err(_) => summary.malformed += 1,
                },
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(_) => break, // e.g. ICMP port unreachable from a previous send
            }
        }
        // Then the force for this tick: the newest, or zero when clem has gone quiet.
        let now = Instant::now();
        let timed_out = forces.is_timed_out(now);
        if timed_out && force_live {
            summary.force_timeouts += 1;
        }
        force_live = !timed_out;
        summary.last_force_n = forces.force_at(now);
        let _ = device.command_force(summary.last_force_n);
        let state = device
            .read_state()
            .map_err(|e| format!("virtual device failed: {e}"))?;
        sequence += 1;
        let packet = PosePacket {
            sequence,
            driver_time_ns: epoch.elapsed().as_nanos() as u64,
            position_mm: state.position_mm,
            orientation: state.orientation,
            velocity_mm_s: state.velocity_mm_s,
            buttons: state.buttons,
        };
        match socket.send_to(&encode_pose_packet(&packet), args.clem) {
            Ok(_) => summary.poses_sent += 1,
            Err(_) => summary.send_errors += 1,
        }
    }
    Ok((summary, rtt_us, device.position_mm()))
}

fn main() -> ExitCode {
    let args = match parse_args(std::env::args().skip(1)) {
        Ok(Command::Run(a)) => a,
        Ok(Command::Help) => {
            println!("{USAGE}");
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            eprintln!("clem-udp-driver: {e}");
            return ExitCode::from(2);
        }
    };
    match run(&args) {
        Ok((s, rtt, position)) => {
            if args.json {
                println!(
                    "{{\"poses_sent\":{},\"send_errors\":{},\"forces_received\":{},\
                     \"forces_dropped\":{},\"peers_rejected\":{},\"malformed\":{},\
                     \"stale_flags\":{},\"force_timeouts\":{},\
                     \"max_force_n\":{},\"last_force_n\":[{},{},{}],\
                     \"final_position_mm\":[{},{},{}],\"rtt_p50_us\":{},\"rtt_p99_us\":{}}}",
                    s.poses_sent,
                    s.send_errors,
                    s.forces_received,
                    s.forces_dropped,
                    s.peers_rejected,
                    s.malformed,
                    s.stale_flags,
                    s.force_timeouts,
                    s.max_force_n,
                    s.last_force_n.x,
                    s.last_force_n.y,
                    s.last_force_n.z,
                    position.x,
                    position.y,
                    position.z,
                    rtt.quantile(0.5),
                    rtt.quantile(0.99),
                );
            } else {
                println!(
                    "clem-udp-driver: sent {} poses, received {} forces (max {:.3} N, last \
                     [{:.3}, {:.3}, {:.3}] N), round trip p50 {:.0} µs p99 {:.0} µs",
                    s.poses_sent,
                    s.forces_received,
                    s.max_force_n,
                    s.last_force_n.x,
                    s.last_force_n.y,
                    s.last_force_n.z,
                    rtt.quantile(0.5),
                    rtt.quantile(0.99),
                );
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("clem-udp-driver: {e}");
            ExitCode::from(1)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deepest_z(trajectory: Trajectory) -> f64 {
        (0..=5000)
            .map(|i| target(trajectory, f64::from(i) * 1e-3).z)
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn trajectories_start_in_front_of_the_skin_and_reach_it_in_the_trainers_mapping() {
        for t in [Trajectory::Press, Trajectory::Insert] {
            assert_eq!(target(t, 0.0).z, SKIN_Z_MM + 5.0, "{t:?} starts 5 mm out");
        }
        assert_eq!(deepest_z(Trajectory::Press), SKIN_Z_MM - 10.0);
        assert_eq!(deepest_z(Trajectory::Circle), SKIN_Z_MM - 2.0);
        assert_eq!(deepest_z(Trajectory::Insert), SKIN_Z_MM - 30.0);
        assert_eq!(
            deepest_z(Trajectory::Still),
            0.0,
            "the origin, off the skin"
        );
    }

    #[test]
    fn help_is_a_request_not_an_error() {
        let args = |a: &[&str]| parse_args(a.iter().map(|s| s.to_string()));
        assert!(matches!(args(&["--help"]), Ok(Command::Help)));
        assert!(matches!(
            args(&["--clem", "127.0.0.1:1", "-h"]),
            Ok(Command::Help)
        ));
        assert!(matches!(
            args(&["--clem", "127.0.0.1:1", "--trajectory", "insert"]),
            Ok(Command::Run(Args {
                trajectory: Trajectory::Insert,
                ..
            }))
        ));
        assert!(args(&["--trajectory", "dive"]).is_err());
    }
}
