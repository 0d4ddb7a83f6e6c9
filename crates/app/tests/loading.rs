//! The loader thread builds a scene from a real CT (`--ct`), reporting its steps, and the
//! result is ready for a session; a bad path fails with the path in the message. Needs
//! `../shared/data` (skips with a reason without it).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clem_app::loading::{Loader, SceneSource};
use clem_sim::{Session, SessionConfig};
use std::path::PathBuf;
use std::time::{Duration, Instant};

fn data(rel: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data")
        .join(rel);
    if p.exists() {
        Some(p)
    } else {
        println!("skipped: {} is absent", p.display());
        None
    }
}

fn wait(
    mut loader: Loader,
) -> (
    Vec<String>,
    Result<clem_app::loading::PreparedScene, String>,
) {
    let start = Instant::now();
    let mut steps = Vec::new();
    loop {
        if steps.last() != Some(&loader.step) {
            steps.push(loader.step.clone());
        }
        if let Some(r) = loader.poll() {
            return (steps, r);
        }
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "loading took too long"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn a_ct_becomes_a_scene_with_progress() {
    let Some(ct) = data("ct/chest-contrast-crop/ct.nii.gz") else {
        return;
    };
    let source = SceneSource::Ct(ct);
    assert!(source.describe().contains("CT"));
    let (steps, result) = wait(Loader::start(
        source,
        SessionConfig::shipped().unwrap(),
        || {},
    ));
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
    let (_, result) = wait(Loader::start(
        source,
        SessionConfig::shipped().unwrap(),
        || {},
    ));
    let e = result.unwrap_err();
    assert!(e.contains("/nonexistent/ct.nii.gz"), "{e}");
}
