//! The integration tests of clem-render, one binary (one link) with a module per concern.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
mod pixels;
mod stereo;
