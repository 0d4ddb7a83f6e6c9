//! The loader thread builds a scene from a real CT (`--ct`), reporting its steps, and the
//! result is ready for a session; a bad path fails with the path in the message. Needs
//! `../shared/data` (skips with a reason without it).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::loading::{Loader, SceneSource};
use clem_sim::{Session, SessionConfig};
use clem_testdata::shared;
use std::path::PathBuf;
use std::time::Duration;

/// Starts loading `source` and waits for it, woken by the loader after each message (no
/// polling): the steps seen, and the result.
fn load(source: SceneSource) -> (Vec<String>, anyhow::Result<crate::loading::PreparedScene>) {
    let (woke, wakes) = std::sync::mpsc::channel();
    let mut loader = Loader::start(source, SessionConfig::shipped().unwrap(), move || {
        let _ = woke.send(());
    });
    let mut steps = Vec::new();
    loop {
        if steps.last() != Some(&loader.step) {
            steps.push(loader.step.clone());
        }
        if let Some(r) = loader.poll() {
            return (steps, r);
        }
        wakes
            .recv_timeout(Duration::from_secs(300))
            .expect("the loader reports within 5 minutes");
    }
}

#[test]
fn a_ct_becomes_a_scene_with_progress() {
    let Some(ct) = shared("ct/chest-contrast-crop/ct.nii.gz") else {
        return;
    };
    let source = SceneSource::Ct(ct);
    assert!(source.describe().contains("CT"));
    let (steps, result) = load(source);
    let prepared = result.unwrap();
    println!("steps: {steps:?}");
    assert!(
        steps.iter().any(|s| s.contains("reading the CT")),
        "{steps:?}"
    );
    assert!(steps.len() >= 3, "{steps:?}");
    let skin = &prepared.scene.tissues[prepared.skin_index];
    assert!(skin.mesh.triangle_count() > 1000);
    assert!(prepared.start_mm.is_finite());
    Session::new(&prepared.scene, SessionConfig::shipped().unwrap()).unwrap();
}

#[test]
fn a_missing_ct_fails_with_its_path() {
    let source = SceneSource::Ct(PathBuf::from("/nonexistent/ct.nii.gz"));
    let (_, result) = load(source);
    let e = format!("{:#}", result.unwrap_err());
    assert!(e.contains("/nonexistent/ct.nii.gz"), "{e}");
}
