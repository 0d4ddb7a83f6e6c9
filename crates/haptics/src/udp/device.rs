//! [`UdpDevice`], the clem side of the bridge: its configuration, its packet counters, the
//! session's one owner and the stale rule (described in the [module docs](crate::udp)).

use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use glam::DVec3;

use super::codec::{
    FORCE_FLAG_STALE, ForcePacket, PosePacket, decode_pose_packet, encode_force_packet,
};
use crate::device::{Capabilities, DeviceError, HapticDevice, ToolState};

/// Configuration of a [`UdpDevice`].
#[derive(Clone, Debug, PartialEq)]
pub struct UdpConfig {
    /// No accepted pose for this long makes the device stale (50 ms by default): the servo
    /// ramps the force to zero and no more force packets are sent.
    pub timeout: Duration,
    /// The pinned peer: the only source whose datagrams are accepted, and where force packets
    /// go, compared exactly (IP and port, as the socket reports the source). `None`: the
    /// session belongs to the source of the first accepted pose, until it has been silent for
    /// [`owner_timeout`](Self::owner_timeout).
    pub peer: Option<SocketAddr>,
    /// An unpinned owner with no accepted pose for this long may be replaced by another peer
    /// (1 s by default: issue 17, item 4; twenty times the stale `timeout`, so a hiccup in the
    /// owner's stream does not hand the device to someone else, short enough for a driver
    /// restarted on a new port). Ignored with a pinned [`peer`](Self::peer).
    pub owner_timeout: Duration,
    /// What the device reports as its capabilities (the driver's device; the Touch's by
    /// default).
    pub capabilities: Capabilities,
    /// At most this many datagrams are read per tick (a flood cannot stall the servo).
    pub max_packets_per_read: usize,
}

impl Default for UdpConfig {
    fn default() -> Self {
        Self {
            timeout: Duration::from_millis(50),
            peer: None,
            owner_timeout: Duration::from_secs(1),
            capabilities: Capabilities {
                name: "UDP bridge".to_string(),
                ..Capabilities::geomagic_touch()
            },
            max_packets_per_read: 64,
        }
    }
}

#[derive(Debug, Default)]
struct CounterCells {
    received: AtomicU64,
    accepted: AtomicU64,
    out_of_order: AtomicU64,
    malformed: AtomicU64,
    peers_rejected: AtomicU64,
    sent: AtomicU64,
    send_errors: AtomicU64,
}

/// Packet counters of a [`UdpDevice`], readable from any thread while the servo owns the
/// device.
#[derive(Clone, Debug, Default)]
pub struct UdpCounters {
    cells: Arc<CounterCells>,
}

/// A snapshot of [`UdpCounters`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct UdpCounts {
    /// Datagrams received.
    pub received: u64,
    /// Pose packets accepted.
    pub accepted: u64,
    /// Pose packets dropped as duplicates or out of order.
    pub out_of_order: u64,
    /// Datagrams from the session's owner (or from a peer free to take the session) that were
    /// not valid pose packets.
    pub malformed: u64,
    /// Datagrams dropped, undecoded, because they came from a source other than the session's
    /// owner or pinned peer.
    pub peers_rejected: u64,
    /// Force packets sent.
    pub sent: u64,
    /// Force packets the OS refused to send.
    pub send_errors: u64,
}

impl UdpCounters {
    /// Current counts.
    pub fn get(&self) -> UdpCounts {
        let c = &self.cells;
        UdpCounts {
            received: c.received.load(Ordering::Relaxed),
            accepted: c.accepted.load(Ordering::Relaxed),
            out_of_order: c.out_of_order.load(Ordering::Relaxed),
            malformed: c.malformed.load(Ordering::Relaxed),
            peers_rejected: c.peers_rejected.load(Ordering::Relaxed),
            sent: c.sent.load(Ordering::Relaxed),
            send_errors: c.send_errors.load(Ordering::Relaxed),
        }
    }
}

fn bump(c: &AtomicU64) {
    c.fetch_add(1, Ordering::Relaxed);
}

/// The clem side of the UDP bridge (see the [module docs](crate::udp)).
#[derive(Debug)]
pub struct UdpDevice {
    socket: UdpSocket,
    local: SocketAddr,
    config: UdpConfig,
    /// The session's owner: the pinned peer, or the source of the accepted poses.
    owner: Option<SocketAddr>,
    /// Force packets are being sent to the owner: from an accepted pose until the stale
    /// notice has gone out.
    streaming: bool,
    newest: Option<PosePacket>,
    newest_arrival: Option<Instant>,
    epoch: Instant,
    sequence_out: u64,
    counters: UdpCounters,
    buffer: Box<[u8; 2048]>,
}

impl UdpDevice {
    /// Binds a non-blocking socket on `address` (e.g. `"127.0.0.1:7777"`, or port 0 for any;
    /// binding beyond loopback lets anyone who can reach the port drive the device).
    pub fn bind(address: impl ToSocketAddrs, config: UdpConfig) -> Result<Self, DeviceError> {
        let socket_error = |address: String, e: std::io::Error| DeviceError::Socket {
            address,
            source: Arc::new(e),
        };
        let socket = UdpSocket::bind(address).map_err(|e| socket_error("bind".into(), e))?;
        let local = socket
            .local_addr()
            .map_err(|e| socket_error("bind".into(), e))?;
        socket
            .set_nonblocking(true)
            .map_err(|e| socket_error(local.to_string(), e))?;
        Ok(Self {
            socket,
            local,
            owner: config.peer,
            config,
            streaming: false,
            newest: None,
            newest_arrival: None,
            epoch: Instant::now(),
            sequence_out: 0,
            counters: UdpCounters::default(),
            buffer: Box::new([0u8; 2048]),
        })
    }

    /// The address the socket is bound to (drivers send poses here).
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// The packet counters (clone before moving the device into the servo).
    pub fn counters(&self) -> UdpCounters {
        self.counters.clone()
    }

    /// The newest accepted pose.
    pub fn newest_pose(&self) -> Option<&PosePacket> {
        self.newest.as_ref()
    }

    /// The session's owner: the pinned peer, or the source of the accepted poses (`None`
    /// before the first one).
    pub fn owner(&self) -> Option<SocketAddr> {
        self.owner
    }

    fn age(&self, now: Instant) -> Option<Duration> {
        self.newest_arrival
            .map(|t| now.saturating_duration_since(t))
    }

    fn is_stale_at(&self, now: Instant) -> bool {
        self.age(now).is_none_or(|a| a > self.config.timeout)
    }

    /// Whether a datagram from `from` may be looked at: it comes from the owner, or there is
    /// no owner yet, or the (unpinned) owner has been silent for `owner_timeout`.
    fn admits(&self, from: SocketAddr, now: Instant) -> bool {
        match self.owner {
            None => true,
            Some(owner) if owner == from => true,
            Some(_) if self.config.peer.is_some() => false,
            Some(_) => self.age(now).is_none_or(|a| a >= self.config.owner_timeout),
        }
    }

    /// Reads every pending datagram (up to `max_packets_per_read`), keeping the newest valid
    /// pose of the session's owner.
    fn drain(&mut self) {
        let c = &self.counters.cells;
        for _ in 0..self.config.max_packets_per_read.max(1) {
            let (len, from) = match self.socket.recv_from(&mut self.buffer[..]) {
                Ok(r) => r,
                Err(e) => match e.kind() {
                    // A previous send hit a closed port (ICMP): not a receive problem.
                    std::io::ErrorKind::ConnectionRefused | std::io::ErrorKind::ConnectionReset => {
                        continue;
                    }
                    _ => break, // WouldBlock: nothing more this tick.
                },
            };
            bump(&c.received);
            let now = Instant::now();
            if !self.admits(from, now) {
                bump(&c.peers_rejected);
                continue;
            }
            let packet = match decode_pose_packet(&self.buffer[..len]) {
                Ok(p) => p,
                Err(_) => {
                    bump(&c.malformed);
                    continue;
                }
            };
            // A new owner, or the owner back after a stale period: a new session, any
            // sequence goes.
            let fresh_session = self.owner != Some(from) || self.is_stale_at(now);
            let in_order = self.newest.is_none_or(|n| packet.sequence > n.sequence);
            if !(in_order || fresh_session) {
                bump(&c.out_of_order);
                continue;
            }
            bump(&c.accepted);
            self.newest = Some(packet);
            self.newest_arrival = Some(now);
            self.owner = Some(from);
            self.streaming = true;
        }
    }
}

impl HapticDevice for UdpDevice {
    fn read_state(&mut self) -> Result<ToolState, DeviceError> {
        self.drain();
        let now = Instant::now();
        match (self.newest, self.age(now)) {
            (Some(p), Some(age)) if age <= self.config.timeout => Ok(ToolState {
                position_mm: p.position_mm,
                orientation: p.orientation,
                velocity_mm_s: p.velocity_mm_s,
                buttons: p.buttons,
                timestamp_s: p.driver_time_ns as f64 * 1e-9,
            }),
            (_, age) => Err(DeviceError::Stale {
                age_ms: age.map_or(f64::INFINITY, |a| a.as_secs_f64() * 1e3),
            }),
        }
    }

    /// Sends `force_n` to the owner while its pose stream is fresh; the first call after it
    /// went stale sends zero force flagged [`FORCE_FLAG_STALE`], later ones send nothing.
    fn command_force(&mut self, force_n: DVec3) -> Result<(), DeviceError> {
        let (Some(peer), true) = (self.owner, self.streaming) else {
            return Ok(()); // Nobody to send to, or the stale notice has gone out.
        };
        let now = Instant::now();
        let stale = self.is_stale_at(now);
        if stale {
            self.streaming = false;
        }
        self.sequence_out += 1;
        let (pose_sequence, pose_driver_time_ns) = self
            .newest
            .map_or((0, 0), |p| (p.sequence, p.driver_time_ns));
        let packet = ForcePacket {
            sequence: self.sequence_out,
            clem_time_ns: u64::try_from(now.duration_since(self.epoch).as_nanos())
                .unwrap_or(u64::MAX),
            pose_sequence,
            pose_driver_time_ns,
            force_n: if force_n.is_finite() && !stale {
                force_n
            } else {
                DVec3::ZERO
            },
            flags: if stale { FORCE_FLAG_STALE } else { 0 },
        };
        let bytes = encode_force_packet(&packet);
        match self.socket.send_to(&bytes, peer) {
            Ok(_) => bump(&self.counters.cells.sent),
            // Non-blocking: a full buffer or an unreachable peer loses this packet only; the
            // driver's own timeout handles a dead link.
            Err(_) => bump(&self.counters.cells.send_errors),
        }
        Ok(())
    }

    fn capabilities(&self) -> Capabilities {
        self.config.capabilities.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::udp::codec::tests::pose;
    use crate::udp::{decode_force_packet, encode_pose_packet};

    #[test]
    fn device_drops_duplicates_and_old_packets_and_goes_stale() {
        let mut dev = UdpDevice::bind(
            "127.0.0.1:0",
            UdpConfig {
                timeout: Duration::from_millis(50),
                ..UdpConfig::default()
            },
        )
        .unwrap();
        let counters = dev.counters();
        assert!(matches!(
            dev.read_state(),
            Err(DeviceError::Stale { age_ms }) if age_ms.is_infinite()
        ));
        let driver = UdpSocket::bind("127.0.0.1:0").unwrap();
        let to = dev.local_addr();
        for seq in [1, 2, 2, 1, 5, 3] {
            driver.send_to(&encode_pose_packet(&pose(seq)), to).unwrap();
        }
        driver.send_to(b"hello", to).unwrap();
        std::thread::sleep(Duration::from_millis(10));
        let s = dev.read_state().unwrap();
        assert_eq!(s.position_mm, DVec3::new(1.0, -2.0, 3.5));
        assert_eq!(dev.newest_pose().unwrap().sequence, 5);
        let c = counters.get();
        assert_eq!(c.received, 7);
        assert_eq!(c.accepted, 3);
        assert_eq!(c.out_of_order, 3);
        assert_eq!(c.malformed, 1);
        // A force goes back to the sender, echoing the pose.
        dev.command_force(DVec3::new(0.0, 0.0, 1.0)).unwrap();
        let mut buf = [0u8; 256];
        driver
            .set_read_timeout(Some(Duration::from_secs(1)))
            .unwrap();
        let (n, _) = driver.recv_from(&mut buf).unwrap();
        let f = decode_force_packet(&buf[..n]).unwrap();
        assert_eq!(f.pose_sequence, 5);
        assert_eq!(f.force_n.z, 1.0);
        assert_eq!(f.flags, 0);
        // Silence: stale after the timeout.
        std::thread::sleep(Duration::from_millis(70));
        assert!(matches!(dev.read_state(), Err(DeviceError::Stale { age_ms }) if age_ms > 50.0));
        // A restarted driver (sequence back to 1) is accepted after the stale period.
        driver.send_to(&encode_pose_packet(&pose(1)), to).unwrap();
        std::thread::sleep(Duration::from_millis(10));
        assert!(dev.read_state().is_ok());
        assert_eq!(dev.newest_pose().unwrap().sequence, 1);
    }

    /// A driver-side socket on loopback.
    fn peer_socket() -> UdpSocket {
        UdpSocket::bind("127.0.0.1:0").unwrap()
    }

    /// The force packets that reach `socket` within `wait` (each read waits up to `wait`).
    fn forces_within(socket: &UdpSocket, wait: Duration) -> Vec<ForcePacket> {
        socket.set_read_timeout(Some(wait)).unwrap();
        let mut buf = [0u8; 256];
        let mut got = Vec::new();
        while let Ok((n, _)) = socket.recv_from(&mut buf) {
            got.push(decode_force_packet(&buf[..n]).unwrap());
        }
        got
    }

    /// One servo tick's worth of device calls, after letting loopback deliver what was sent.
    fn tick(dev: &mut UdpDevice, force_n: DVec3) -> Result<ToolState, DeviceError> {
        std::thread::sleep(Duration::from_millis(5));
        let s = dev.read_state();
        dev.command_force(force_n).unwrap();
        s
    }

    #[test]
    fn a_second_peer_is_rejected_before_decoding_and_never_touches_the_sequence() {
        let mut dev = UdpDevice::bind("127.0.0.1:0", UdpConfig::default()).unwrap();
        let counters = dev.counters();
        let to = dev.local_addr();
        let (owner, intruder) = (peer_socket(), peer_socket());
        owner.send_to(&encode_pose_packet(&pose(1)), to).unwrap();
        tick(&mut dev, DVec3::Z).unwrap();
        assert_eq!(dev.owner(), Some(owner.local_addr().unwrap()));
        // The intruder: the sequence that would lock the owner out, and garbage.
        let takeover = PosePacket {
            position_mm: DVec3::splat(99.0),
            ..pose(u64::MAX)
        };
        intruder
            .send_to(&encode_pose_packet(&takeover), to)
            .unwrap();
        intruder.send_to(b"hello", to).unwrap();
        owner.send_to(&encode_pose_packet(&pose(2)), to).unwrap();
        let s = tick(&mut dev, DVec3::Z).unwrap();
        assert_eq!(s.position_mm, pose(2).position_mm);
        assert_eq!(dev.newest_pose().unwrap().sequence, 2);
        let c = counters.get();
        assert_eq!(
            (
                c.received,
                c.accepted,
                c.peers_rejected,
                c.malformed,
                c.out_of_order
            ),
            (4, 2, 2, 0, 0),
            "{c:?}"
        );
        let to_owner = forces_within(&owner, Duration::from_millis(200));
        assert_eq!(
            to_owner.iter().map(|f| f.pose_sequence).collect::<Vec<_>>(),
            [1, 2]
        );
        assert!(forces_within(&intruder, Duration::from_millis(100)).is_empty());
    }

    #[test]
    fn a_stale_owner_gets_one_zero_force_stale_notice_then_nothing() {
        let mut dev = UdpDevice::bind("127.0.0.1:0", UdpConfig::default()).unwrap();
        let counters = dev.counters();
        let owner = peer_socket();
        owner
            .send_to(&encode_pose_packet(&pose(1)), dev.local_addr())
            .unwrap();
        tick(&mut dev, DVec3::new(0.0, 0.0, 2.0)).unwrap();
        std::thread::sleep(Duration::from_millis(60));
        for _ in 0..5 {
            assert!(tick(&mut dev, DVec3::new(0.0, 0.0, 1.5)).is_err());
        }
        let got = forces_within(&owner, Duration::from_millis(200));
        assert_eq!(got.len(), 2, "{got:?}");
        assert_eq!((got[0].flags, got[0].force_n.z), (0, 2.0));
        assert_eq!(
            (got[1].flags, got[1].force_n),
            (FORCE_FLAG_STALE, DVec3::ZERO)
        );
        assert_eq!(counters.get().sent, 2);
        // A pose again: the stream resumes.
        owner
            .send_to(&encode_pose_packet(&pose(2)), dev.local_addr())
            .unwrap();
        tick(&mut dev, DVec3::Z).unwrap();
        let got = forces_within(&owner, Duration::from_millis(200));
        assert_eq!(got.len(), 1);
        assert_eq!((got[0].flags, got[0].pose_sequence), (0, 2));
    }

    #[test]
    fn a_silent_owner_loses_the_session_after_one_second_and_only_then() {
        let mut dev = UdpDevice::bind("127.0.0.1:0", UdpConfig::default()).unwrap();
        let counters = dev.counters();
        let to = dev.local_addr();
        let (owner, newcomer) = (peer_socket(), peer_socket());
        owner.send_to(&encode_pose_packet(&pose(1000)), to).unwrap();
        tick(&mut dev, DVec3::Z).unwrap();
        let owner_last = Instant::now();
        // Stale (silent for more than 50 ms) but not gone: the session stays the owner's.
        std::thread::sleep(Duration::from_millis(300));
        newcomer.send_to(&encode_pose_packet(&pose(1)), to).unwrap();
        assert!(tick(&mut dev, DVec3::Z).is_err());
        assert_eq!(counters.get().peers_rejected, 1);
        assert_eq!(dev.owner(), Some(owner.local_addr().unwrap()));
        // Silent for more than 1 s: the next peer takes over, starting from any sequence.
        let wait = Duration::from_millis(1100).saturating_sub(owner_last.elapsed());
        std::thread::sleep(wait);
        newcomer.send_to(&encode_pose_packet(&pose(1)), to).unwrap();
        assert!(tick(&mut dev, DVec3::Z).is_ok());
        assert_eq!(dev.owner(), Some(newcomer.local_addr().unwrap()));
        assert_eq!(dev.newest_pose().unwrap().sequence, 1);
        // The old owner is now the intruder.
        owner.send_to(&encode_pose_packet(&pose(1001)), to).unwrap();
        let _ = tick(&mut dev, DVec3::Z); // Fresh or, after a long stall here, stale.
        let c = counters.get();
        assert_eq!((c.accepted, c.peers_rejected), (2, 2), "{c:?}");
        let to_newcomer = forces_within(&newcomer, Duration::from_millis(200));
        assert_eq!(
            to_newcomer
                .iter()
                .map(|f| f.pose_sequence)
                .collect::<Vec<_>>(),
            [1, 1]
        );
        // The old owner had its one force and its stale notice, nothing since.
        let to_owner = forces_within(&owner, Duration::from_millis(100));
        assert_eq!(
            to_owner.iter().map(|f| f.flags).collect::<Vec<_>>(),
            [0, FORCE_FLAG_STALE]
        );
    }

    #[test]
    fn a_pinned_peer_is_the_only_accepted_source() {
        let (pinned, other) = (peer_socket(), peer_socket());
        let config = UdpConfig {
            peer: Some(pinned.local_addr().unwrap()),
            owner_timeout: Duration::from_millis(100),
            ..UdpConfig::default()
        };
        let mut dev = UdpDevice::bind("127.0.0.1:0", config).unwrap();
        let counters = dev.counters();
        let to = dev.local_addr();
        // Nobody has sent yet: still only the pinned peer gets in, and nothing is sent.
        other.send_to(&encode_pose_packet(&pose(1)), to).unwrap();
        assert!(tick(&mut dev, DVec3::Z).is_err());
        pinned.send_to(&encode_pose_packet(&pose(1)), to).unwrap();
        assert!(tick(&mut dev, DVec3::Z).is_ok());
        // However long the pinned peer is silent, nobody else takes over.
        std::thread::sleep(Duration::from_millis(250));
        other.send_to(&encode_pose_packet(&pose(2)), to).unwrap();
        assert!(tick(&mut dev, DVec3::Z).is_err());
        let c = counters.get();
        assert_eq!((c.accepted, c.peers_rejected), (1, 2), "{c:?}");
        assert!(forces_within(&other, Duration::from_millis(100)).is_empty());
        let to_pinned = forces_within(&pinned, Duration::from_millis(200));
        assert_eq!(
            to_pinned.iter().map(|f| f.flags).collect::<Vec<_>>(),
            [0, FORCE_FLAG_STALE]
        );
    }

    #[test]
    fn bind_errors_are_typed() {
        let e = UdpDevice::bind("256.0.0.1:0", UdpConfig::default()).unwrap_err();
        assert!(matches!(e, DeviceError::Socket { .. }), "{e}");
        // The OS's reason is kept as the source, and named in the one-line message.
        let source = std::error::Error::source(&e).expect("the io error is the source");
        assert!(e.to_string().ends_with(&source.to_string()), "{e}");
        assert!(!e.to_string().contains('\n'), "{e}");
    }
}
