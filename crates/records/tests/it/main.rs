//! The integration tests of clem-records, one binary (one link) with a module per concern.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;
mod records;
mod report_page;
