//! The integration tests of clem-haptics, one binary (one link) with a module per concern.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod openhaptics_mock;
mod pose_faults;
mod safety_servo;
mod stability;
mod udp_loopback;
