//! Shared by the anatomy crate's integration tests.

use std::path::PathBuf;

/// `rel` under `../shared/data`, or `None` (saying it skips) when it is absent.
pub fn data(rel: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data")
        .join(rel);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipping: {} is absent", p.display());
        None
    }
}
