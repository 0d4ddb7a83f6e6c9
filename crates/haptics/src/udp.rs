//! The UDP bridge: an external device driver streams pose packets to clem and receives force
//! packets back, at 1 kHz. The byte layout is specified in `docs/udp-protocol.md` (in this
//! crate); the encoders and decoders here are pure functions over fixed-size little-endian
//! packets, safe on any input (they are fuzzed).
//!
//! [`UdpDevice`] is the clem side: a non-blocking socket drained on every servo tick. Packets
//! that are malformed, duplicated or older than the newest one accepted are dropped and
//! counted; with no accepted packet for `timeout` (50 ms by default) the device reports
//! [`DeviceError::Stale`] and the servo ramps the force to zero. After a stale period any
//! sequence number is accepted again (a restarted driver).
//!
//! The bridge has one owner: the source address of the first accepted pose (or the pinned
//! [`UdpConfig::peer`]). Datagrams from any other source are counted
//! ([`UdpCounts::peers_rejected`]) and dropped before they are decoded, so they never touch the
//! sequence state; an unpinned owner that has sent no accepted pose for
//! [`UdpConfig::owner_timeout`] (1 s by default) loses the session to the next peer. Force
//! packets go only to the owner and only while its stream is fresh: when it goes stale, one
//! last packet with zero force and [`FORCE_FLAG_STALE`] is sent, then nothing until it sends
//! a pose again. There is no authentication: bind to `127.0.0.1` (see the protocol doc).
//!
//! [`ForceReceiver`] is the driver side's rule for the force stream (newest packet wins, zero
//! force when packets stop for 50 ms), used by the `clem-udp-driver` binary.

use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use glam::{DQuat, DVec3};

use crate::device::{Capabilities, DeviceError, HapticDevice, ToolState};

/// The four bytes every packet starts with: ASCII `CLEM`.
pub const MAGIC: [u8; 4] = *b"CLEM";
/// The protocol version this crate speaks.
pub const PROTOCOL_VERSION: u16 = 1;
/// Packet kind of a pose packet (driver → clem).
pub const KIND_POSE: u16 = 1;
/// Packet kind of a force packet (clem → driver).
pub const KIND_FORCE: u16 = 2;
/// Length of a pose packet, bytes.
pub const POSE_PACKET_LEN: usize = 112;
/// Length of a force packet, bytes.
pub const FORCE_PACKET_LEN: usize = 72;
/// Pose flag bit: the velocity field is valid.
pub const POSE_FLAG_VELOCITY_VALID: u32 = 1 << 0;
/// Force flag bit: clem considers the pose stream stale. It marks the last force packet clem
/// sends to a peer whose poses stopped (its force is zero); no more follow until a pose is
/// accepted again.
pub const FORCE_FLAG_STALE: u32 = 1 << 0;

/// A pose packet (driver → clem), decoded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PosePacket {
    /// Driver's sequence number, strictly increasing within a session.
    pub sequence: u64,
    /// Driver's monotonic clock when the pose was sampled, ns.
    pub driver_time_ns: u64,
    /// Tool-tip position, mm, device frame.
    pub position_mm: DVec3,
    /// Stylus orientation (unit quaternion; decoding normalises it).
    pub orientation: DQuat,
    /// Tip velocity, mm/s, when the driver measures it.
    pub velocity_mm_s: Option<DVec3>,
    /// Buttons bitmask.
    pub buttons: u32,
}

/// A force packet (clem → driver), decoded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForcePacket {
    /// clem's sequence number, strictly increasing.
    pub sequence: u64,
    /// clem's monotonic clock when it sent the packet, ns.
    pub clem_time_ns: u64,
    /// The sequence of the newest pose clem had accepted (0: none yet).
    pub pose_sequence: u64,
    /// That pose's `driver_time_ns`, echoed (the driver's round-trip measure).
    pub pose_driver_time_ns: u64,
    /// Force to apply to the tool, N, device frame.
    pub force_n: DVec3,
    /// Flags ([`FORCE_FLAG_STALE`]).
    pub flags: u32,
}

/// Why bytes are not a valid packet.
#[derive(Debug, thiserror::Error, Clone, Copy, PartialEq, Eq)]
pub enum PacketError {
    /// The datagram has the wrong size for its kind.
    #[error("packet is {got} bytes, expected {expected}")]
    WrongLength {
        /// The size this kind must have.
        expected: usize,
        /// The size received.
        got: usize,
    },
    /// The first four bytes are not `CLEM`.
    #[error("packet does not start with the magic bytes \"CLEM\"")]
    BadMagic,
    /// The version is not one this crate speaks.
    #[error("unsupported protocol version {0} (this build speaks version 1)")]
    UnsupportedVersion(u16),
    /// The kind field does not match the packet expected.
    #[error("packet kind {got}, expected {expected}")]
    WrongKind {
        /// The kind expected.
        expected: u16,
        /// The kind received.
        got: u16,
    },
    /// A number is NaN or infinite.
    #[error("packet field {0} is not finite")]
    NonFinite(&'static str),
    /// The orientation quaternion has (almost) zero length.
    #[error("packet orientation quaternion has zero length")]
    BadQuaternion,
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    let mut a = [0u8; 2];
    a.copy_from_slice(&b[at..at + 2]);
    u16::from_le_bytes(a)
}
fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut a = [0u8; 4];
    a.copy_from_slice(&b[at..at + 4]);
    u32::from_le_bytes(a)
}
fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}
fn f64_at(b: &[u8], at: usize) -> f64 {
    f64::from_bits(u64_at(b, at))
}
fn vec3_at(b: &[u8], at: usize, name: &'static str) -> Result<DVec3, PacketError> {
    let v = DVec3::new(f64_at(b, at), f64_at(b, at + 8), f64_at(b, at + 16));
    if v.is_finite() {
        Ok(v)
    } else {
        Err(PacketError::NonFinite(name))
    }
}
fn put(b: &mut [u8], at: usize, bytes: &[u8]) {
    b[at..at + bytes.len()].copy_from_slice(bytes);
}
fn put_vec3(b: &mut [u8], at: usize, v: DVec3) {
    put(b, at, &v.x.to_le_bytes());
    put(b, at + 8, &v.y.to_le_bytes());
    put(b, at + 16, &v.z.to_le_bytes());
}

/// Checks length, magic, version and kind (the common header).
fn check_header(bytes: &[u8], expected_len: usize, kind: u16) -> Result<(), PacketError> {
    if bytes.len() != expected_len {
        // Report the magic first when there is one to look at: a stray datagram is better
        // described as "not ours" than as "the wrong size".
        if bytes.len() >= 4 && bytes[0..4] != MAGIC {
            return Err(PacketError::BadMagic);
        }
        return Err(PacketError::WrongLength {
            expected: expected_len,
            got: bytes.len(),
        });
    }
    if bytes[0..4] != MAGIC {
        return Err(PacketError::BadMagic);
    }
    let version = u16_at(bytes, 4);
    if version != PROTOCOL_VERSION {
        return Err(PacketError::UnsupportedVersion(version));
    }
    let got = u16_at(bytes, 6);
    if got != kind {
        return Err(PacketError::WrongKind {
            expected: kind,
            got,
        });
    }
    Ok(())
}

/// Decodes a pose packet. Never panics; refuses wrong sizes, magic, version, kind,
/// non-finite numbers and zero quaternions.
pub fn decode_pose_packet(bytes: &[u8]) -> Result<PosePacket, PacketError> {
    check_header(bytes, POSE_PACKET_LEN, KIND_POSE)?;
    let position_mm = vec3_at(bytes, 24, "position_mm")?;
    let q = DQuat::from_xyzw(
        f64_at(bytes, 48),
        f64_at(bytes, 56),
        f64_at(bytes, 64),
        f64_at(bytes, 72),
    );
    if !q.is_finite() {
        return Err(PacketError::NonFinite("orientation"));
    }
    let len = q.length();
    if len.is_nan() || len <= 1e-9 || !len.is_finite() {
        return Err(PacketError::BadQuaternion);
    }
    let orientation = q / len;
    let flags = u32_at(bytes, 108);
    let velocity_mm_s = if flags & POSE_FLAG_VELOCITY_VALID != 0 {
        Some(vec3_at(bytes, 80, "velocity_mm_s")?)
    } else {
        None
    };
    Ok(PosePacket {
        sequence: u64_at(bytes, 8),
        driver_time_ns: u64_at(bytes, 16),
        position_mm,
        orientation,
        velocity_mm_s,
        buttons: u32_at(bytes, 104),
    })
}

/// Encodes a pose packet (what a driver sends).
pub fn encode_pose_packet(p: &PosePacket) -> [u8; POSE_PACKET_LEN] {
    let mut b = [0u8; POSE_PACKET_LEN];
    put(&mut b, 0, &MAGIC);
    put(&mut b, 4, &PROTOCOL_VERSION.to_le_bytes());
    put(&mut b, 6, &KIND_POSE.to_le_bytes());
    put(&mut b, 8, &p.sequence.to_le_bytes());
    put(&mut b, 16, &p.driver_time_ns.to_le_bytes());
    put_vec3(&mut b, 24, p.position_mm);
    put(&mut b, 48, &p.orientation.x.to_le_bytes());
    put(&mut b, 56, &p.orientation.y.to_le_bytes());
    put(&mut b, 64, &p.orientation.z.to_le_bytes());
    put(&mut b, 72, &p.orientation.w.to_le_bytes());
    put_vec3(&mut b, 80, p.velocity_mm_s.unwrap_or(DVec3::ZERO));
    put(&mut b, 104, &p.buttons.to_le_bytes());
    let flags = if p.velocity_mm_s.is_some() {
        POSE_FLAG_VELOCITY_VALID
    } else {
        0
    };
    put(&mut b, 108, &flags.to_le_bytes());
    b
}

/// Decodes a force packet (what a driver receives). Never panics.
pub fn decode_force_packet(bytes: &[u8]) -> Result<ForcePacket, PacketError> {
    check_header(bytes, FORCE_PACKET_LEN, KIND_FORCE)?;
    Ok(ForcePacket {
        sequence: u64_at(bytes, 8),
        clem_time_ns: u64_at(bytes, 16),
        pose_sequence: u64_at(bytes, 24),
        pose_driver_time_ns: u64_at(bytes, 32),
        force_n: vec3_at(bytes, 40, "force_n")?,
        flags: u32_at(bytes, 64),
    })
}

/// Encodes a force packet (what clem sends).
pub fn encode_force_packet(p: &ForcePacket) -> [u8; FORCE_PACKET_LEN] {
    let mut b = [0u8; FORCE_PACKET_LEN];
    put(&mut b, 0, &MAGIC);
    put(&mut b, 4, &PROTOCOL_VERSION.to_le_bytes());
    put(&mut b, 6, &KIND_FORCE.to_le_bytes());
    put(&mut b, 8, &p.sequence.to_le_bytes());
    put(&mut b, 16, &p.clem_time_ns.to_le_bytes());
    put(&mut b, 24, &p.pose_sequence.to_le_bytes());
    put(&mut b, 32, &p.pose_driver_time_ns.to_le_bytes());
    put_vec3(&mut b, 40, p.force_n);
    put(&mut b, 64, &p.flags.to_le_bytes());
    // 68..72 reserved, zero.
    b
}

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

/// The clem side of the UDP bridge (see the [module docs](self)).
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
            message: e.to_string(),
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

/// The driver side of the force stream (protocol doc, "The driver"): applies the force packet
/// with the largest `sequence`, drops older ones, and commands zero force when no packet has
/// arrived for `timeout`. After a timeout any `sequence` is accepted again (a restarted clem
/// counts from 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForceReceiver {
    timeout: Duration,
    newest: Option<(ForcePacket, Instant)>,
}

impl ForceReceiver {
    /// The protocol doc's driver timeout, 50 ms: the same as clem's pose timeout
    /// ([`UdpConfig::timeout`]'s default), so each side stops within 50 ms of the other.
    pub const DEFAULT_TIMEOUT: Duration = Duration::from_millis(50);

    /// A receiver that has seen no packet (its force is zero).
    pub fn new(timeout: Duration) -> Self {
        Self {
            timeout,
            newest: None,
        }
    }

    /// Offers a force packet received at `now`; returns whether it is now the newest (`false`:
    /// a duplicate or a late packet, dropped).
    pub fn receive(&mut self, packet: ForcePacket, now: Instant) -> bool {
        let newer = match self.newest {
            None => true,
            Some((n, _)) => packet.sequence > n.sequence || self.is_timed_out(now),
        };
        if newer {
            self.newest = Some((packet, now));
        }
        newer
    }

    /// Whether no packet has arrived for longer than the timeout at `now` (or none ever).
    pub fn is_timed_out(&self, now: Instant) -> bool {
        self.newest
            .is_none_or(|(_, at)| now.saturating_duration_since(at) > self.timeout)
    }

    /// The force to apply at `now`, N, device frame: the newest packet's, zero after the
    /// timeout.
    pub fn force_at(&self, now: Instant) -> DVec3 {
        match self.newest {
            Some((p, _)) if !self.is_timed_out(now) => p.force_n,
            _ => DVec3::ZERO,
        }
    }

    /// The newest packet accepted.
    pub fn newest(&self) -> Option<&ForcePacket> {
        self.newest.as_ref().map(|(p, _)| p)
    }
}

impl Default for ForceReceiver {
    fn default() -> Self {
        Self::new(Self::DEFAULT_TIMEOUT)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(seq: u64) -> PosePacket {
        PosePacket {
            sequence: seq,
            driver_time_ns: seq.wrapping_mul(1_000_000),
            position_mm: DVec3::new(1.0, -2.0, 3.5),
            orientation: DQuat::from_rotation_z(0.3),
            velocity_mm_s: Some(DVec3::new(0.1, 0.2, 0.3)),
            buttons: 0b10,
        }
    }

    #[test]
    fn pose_round_trip_and_layout() {
        let p = pose(42);
        let b = encode_pose_packet(&p);
        assert_eq!(&b[0..4], b"CLEM");
        assert_eq!(u16_at(&b, 4), 1);
        assert_eq!(u16_at(&b, 6), KIND_POSE);
        assert_eq!(u64_at(&b, 8), 42);
        assert_eq!(f64_at(&b, 24), 1.0);
        assert_eq!(u32_at(&b, 104), 0b10);
        assert_eq!(u32_at(&b, 108), POSE_FLAG_VELOCITY_VALID);
        let q = decode_pose_packet(&b).unwrap();
        assert_eq!(q.sequence, 42);
        assert_eq!(q.position_mm, p.position_mm);
        assert!((q.orientation.dot(p.orientation) - 1.0).abs() < 1e-12);
        assert_eq!(q.velocity_mm_s, p.velocity_mm_s);
        let no_v = PosePacket {
            velocity_mm_s: None,
            ..p
        };
        assert_eq!(
            decode_pose_packet(&encode_pose_packet(&no_v))
                .unwrap()
                .velocity_mm_s,
            None
        );
    }

    #[test]
    fn example_bytes_of_the_protocol_doc() {
        let p = PosePacket {
            sequence: 1,
            driver_time_ns: 0,
            position_mm: DVec3::new(1.0, 2.0, 3.0),
            orientation: DQuat::IDENTITY,
            velocity_mm_s: None,
            buttons: 0,
        };
        let b = encode_pose_packet(&p);
        let hex: Vec<String> = b.iter().map(|x| format!("{x:02X}")).collect();
        let doc = include_str!("../docs/udp-protocol.md");
        let block = doc.split("## Example bytes").nth(1).unwrap();
        let want: Vec<&str> = block
            .lines()
            .filter(|l| {
                let b = l.as_bytes();
                b.len() > 3 && b[0].is_ascii_hexdigit() && b[1].is_ascii_hexdigit() && b[2] == b' '
            })
            .flat_map(|l| l.split("   ").next().unwrap().split_whitespace())
            .collect();
        assert_eq!(hex, want);
    }

    #[test]
    fn force_round_trip() {
        let f = ForcePacket {
            sequence: 7,
            clem_time_ns: 123,
            pose_sequence: 6,
            pose_driver_time_ns: 99,
            force_n: DVec3::new(0.5, -1.0, 2.0),
            flags: FORCE_FLAG_STALE,
        };
        let b = encode_force_packet(&f);
        assert_eq!(b.len(), FORCE_PACKET_LEN);
        assert_eq!(decode_force_packet(&b).unwrap(), f);
        assert_eq!(
            decode_pose_packet(&b),
            Err(PacketError::WrongLength {
                expected: POSE_PACKET_LEN,
                got: FORCE_PACKET_LEN
            })
        );
    }

    #[test]
    fn decoders_refuse_bad_packets() {
        let good = encode_pose_packet(&pose(1));
        assert!(matches!(
            decode_pose_packet(&[]),
            Err(PacketError::WrongLength { got: 0, .. })
        ));
        assert!(matches!(
            decode_pose_packet(&good[..111]),
            Err(PacketError::WrongLength { got: 111, .. })
        ));
        let mut b = good;
        b[0] = b'X';
        assert_eq!(decode_pose_packet(&b), Err(PacketError::BadMagic));
        assert_eq!(decode_pose_packet(&[0u8; 200]), Err(PacketError::BadMagic));
        let mut b = good;
        b[4] = 9;
        assert_eq!(
            decode_pose_packet(&b),
            Err(PacketError::UnsupportedVersion(9))
        );
        let mut b = good;
        b[6] = 2;
        assert_eq!(
            decode_pose_packet(&b),
            Err(PacketError::WrongKind {
                expected: 1,
                got: 2
            })
        );
        let mut b = good;
        b[24..32].copy_from_slice(&f64::NAN.to_le_bytes());
        assert_eq!(
            decode_pose_packet(&b),
            Err(PacketError::NonFinite("position_mm"))
        );
        let mut b = good;
        for at in [48, 56, 64, 72] {
            b[at..at + 8].copy_from_slice(&0f64.to_le_bytes());
        }
        assert_eq!(decode_pose_packet(&b), Err(PacketError::BadQuaternion));
        let mut b = encode_force_packet(&ForcePacket {
            sequence: 1,
            clem_time_ns: 0,
            pose_sequence: 0,
            pose_driver_time_ns: 0,
            force_n: DVec3::ZERO,
            flags: 0,
        });
        b[48..56].copy_from_slice(&f64::INFINITY.to_le_bytes());
        assert_eq!(
            decode_force_packet(&b),
            Err(PacketError::NonFinite("force_n"))
        );
        // Garbage of every length up to 300 bytes never panics.
        let mut x = 0x1234_5678_9abc_def0u64;
        for len in 0..300 {
            let mut g = vec![0u8; len];
            for byte in &mut g {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                *byte = x as u8;
            }
            if len >= 4 && len.is_multiple_of(3) {
                g[0..4].copy_from_slice(b"CLEM");
            }
            let _ = decode_pose_packet(&g);
            let _ = decode_force_packet(&g);
        }
    }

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

    fn force(seq: u64, z: f64) -> ForcePacket {
        ForcePacket {
            sequence: seq,
            clem_time_ns: 0,
            pose_sequence: 0,
            pose_driver_time_ns: 0,
            force_n: DVec3::new(0.0, 0.0, z),
            flags: 0,
        }
    }

    #[test]
    fn force_receiver_keeps_the_newest_and_zeroes_after_its_timeout() {
        let t0 = Instant::now();
        let ms = |m: u64| t0 + Duration::from_millis(m);
        let mut r = ForceReceiver::default();
        assert_eq!(r.force_at(t0), DVec3::ZERO, "nothing received yet");
        assert!(r.is_timed_out(t0));
        assert!(r.receive(force(5, 1.0), t0));
        assert!(!r.receive(force(5, 9.0), ms(1)), "duplicate");
        assert!(!r.receive(force(4, 9.0), ms(1)), "late");
        assert!(r.receive(force(6, 2.0), ms(10)));
        assert_eq!(r.newest().unwrap().sequence, 6);
        assert_eq!(r.force_at(ms(60)).z, 2.0, "50 ms after the newest packet");
        assert!(!r.is_timed_out(ms(60)));
        assert_eq!(r.force_at(ms(61)), DVec3::ZERO, "more than 50 ms: zero");
        assert!(r.is_timed_out(ms(61)));
        // After the timeout a restarted clem's sequence 1 is taken.
        assert!(r.receive(force(1, 3.0), ms(100)));
        assert_eq!(r.force_at(ms(100)).z, 3.0);
    }

    #[test]
    fn bind_errors_are_typed() {
        let e = UdpDevice::bind("256.0.0.1:0", UdpConfig::default()).unwrap_err();
        assert!(matches!(e, DeviceError::Socket { .. }), "{e}");
    }
}
