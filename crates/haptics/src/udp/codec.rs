//! The wire codec of the UDP bridge: the protocol's constants, the pose and force packets of
//! `docs/udp-protocol.md` and their encoders and decoders.

use glam::{DQuat, DVec3};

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

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// A pose with every field set (velocity valid, a button, a rotation), numbered `seq`.
    pub(in crate::udp) fn pose(seq: u64) -> PosePacket {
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
        let doc = include_str!("../../docs/udp-protocol.md");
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
}
