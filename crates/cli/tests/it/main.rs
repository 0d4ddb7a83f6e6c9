//! The integration tests of the `clem` command, one binary (one link) with a module per concern.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod arguments_cli;
mod cli;
mod common;
mod defaults;
mod docs_cli;
mod driven_cli;
mod fast_cli;
mod first_hour_cli;
mod fit_cli;
mod help_examples;
mod label_table_cli;
mod mesh_cli;
mod params_cli;
mod phantom_cli;
mod records_cli;
mod render_cli;
mod sim_cli;
mod trace_cli;
mod ultrasound_cli;
mod vessels_auto_cli;
mod window_device;
