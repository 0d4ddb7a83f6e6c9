//! The integration tests of clem-io, one binary (one link) with a module per concern.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod fuzz_regressions;
mod fuzz_seeds;
mod real_ct;
mod real_meshes;
mod scene_dir;
