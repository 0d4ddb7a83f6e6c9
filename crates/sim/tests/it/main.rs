//! The integration tests of clem-sim, one binary (one link) with a module per concern.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
mod contact_restart;
mod device_feel;
mod live;
mod needle_feel;
mod no_alloc;
mod playback;
mod procedure;
mod recording;
mod skin_memory;
mod trace_run;
