//! Helpers shared by the clem-model integration tests.

use std::path::PathBuf;

/// `../shared/data/<rel>`, or `None` (with the reason printed) when the data is absent.
pub fn data(rel: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data")
        .join(rel);
    if p.exists() {
        Some(p)
    } else {
        println!(
            "skipping: {} not found (the shared data folder is absent)",
            p.display()
        );
        None
    }
}
