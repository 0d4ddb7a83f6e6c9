//! The UDP bridge: an external device driver streams pose packets to clem and receives force
//! packets back, at 1 kHz. The byte layout is specified in `docs/udp-protocol.md` (in this
//! crate); the encoders and decoders here are pure functions over fixed-size little-endian
//! packets, safe on any input (they are fuzzed).
//!
//! [`UdpDevice`] is the clem side: a non-blocking socket drained on every servo tick. Packets
//! that are malformed, duplicated or older than the newest one accepted are dropped and
//! counted; with no accepted packet for `timeout` (50 ms by default) the device reports
//! [`DeviceError::Stale`](crate::DeviceError::Stale) and the servo ramps the force to zero. After a stale period any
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
//!
//! The module is split by concern: the wire codec (the constants, [`PosePacket`],
//! [`ForcePacket`], their encoders and decoders), the device ([`UdpDevice`], [`UdpConfig`], the
//! counters) and the driver's receiver ([`ForceReceiver`]); everything is re-exported here.

mod codec;
mod device;
mod receiver;

pub use codec::{
    FORCE_FLAG_STALE, FORCE_PACKET_LEN, ForcePacket, KIND_FORCE, KIND_POSE, MAGIC,
    POSE_FLAG_VELOCITY_VALID, POSE_PACKET_LEN, PROTOCOL_VERSION, PacketError, PosePacket,
    decode_force_packet, decode_pose_packet, encode_force_packet, encode_pose_packet,
};
pub use device::{UdpConfig, UdpCounters, UdpCounts, UdpDevice};
pub use receiver::ForceReceiver;
