//! The integration tests of clem-model, one binary (one link) with a module per concern.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod deformer_reference;
mod lem_reference;
mod scan_profile;
