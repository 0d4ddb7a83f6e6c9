//! clem-app's tests beside its unit tests (one test binary): the panels rendered by
//! egui_kittest, the frame path on the built-in phantom, loading, recording and the scene cache.
//! They reach the crate's internals, which are not its public API (that is what the `clem`
//! command needs).

mod agreement;
mod common;
mod frame_cost;
mod loading;
mod no_display;
mod panels;
mod recording;
mod scene_cache;
