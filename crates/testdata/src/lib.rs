//! Where clem's tests find the real data recorded by other people (CT series, masks, meshes;
//! `../shared/data/README.md` lists them and their licences): `$CLEM_DATA` when it is set, as
//! `clem bench` reads it, else `../shared/data` beside the checkout. A test that needs a file
//! asks [`shared`] for it and, when the data is absent, returns early: the suite passes on a
//! machine without the data and says on its output what it skipped.
//!
//! ```
//! // Present beside the checkout, absent elsewhere: either way the caller is told.
//! if let Some(ct) = clem_testdata::shared("ct/popi-thorax-00") {
//!     assert!(ct.is_dir());
//! }
//! assert!(clem_testdata::shared("no/such/file").is_none());
//! ```

use std::path::PathBuf;

/// The shared data folder: `$CLEM_DATA`, else `../shared/data` beside the checkout.
pub fn folder() -> PathBuf {
    match std::env::var_os("CLEM_DATA") {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        // This crate lies at crates/testdata in the checkout.
        _ => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
    }
}

/// `rel` inside the shared data folder, or `None` when it is absent (saying on standard output
/// that the caller skips).
pub fn shared(rel: &str) -> Option<PathBuf> {
    let p = folder().join(rel);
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
