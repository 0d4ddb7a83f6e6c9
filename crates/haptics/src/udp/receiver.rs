//! [`ForceReceiver`], the driver side's rule for the force stream (newest packet wins, zero
//! force when packets stop), used by the `clem-udp-driver` binary.

use std::time::{Duration, Instant};

use glam::DVec3;

use super::codec::ForcePacket;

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
    /// ([`UdpConfig::timeout`](crate::udp::UdpConfig::timeout)'s default), so each side stops within 50 ms of the other.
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
}
