//! The integration tests of clem-ultrasound, one binary (one link) with a module per concern.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod acceptance;
