//! The integration tests of clem-anatomy, one binary (one link) with a module per concern.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
mod ct_vessels_popi;
mod marching_cubes;
mod patient;
mod scene;
mod skin;
