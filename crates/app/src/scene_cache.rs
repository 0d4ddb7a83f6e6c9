//! The built-in scenes' cache: where clem keeps what it builds once (the built-in phantom's
//! scene, generated patients' scenes) and how a cached copy is read, checked and written. This
//! is the front end's policy (the environment, a folder per version); the scenes are built by
//! clem-anatomy and their folders read and written by clem-io.

use anyhow::Result;
use clem_anatomy::patient::{Patient, PatientOptions, generate_patient};
use clem_anatomy::{
    BUILTIN_SURFACE, PATIENT_SCENE_VERSION, PATIENT_VOXEL_MM, PHANTOM_SCENE_VERSION, patient_scene,
    phantom::phantom_landmarks,
};
use clem_geom::DVec3;
use clem_io::{read_scene, write_scene};
use clem_scene::{SCENE_FILE, Scene};
use std::path::{Path, PathBuf};

/// Where clem caches what it builds (the built-in scene): `$CLEM_CACHE_DIR`, else `clem` in
/// the user's cache folder as the `dirs` crate finds it (`$XDG_CACHE_HOME`, else
/// `$HOME/.cache`, on Linux); `None` when there is none.
pub fn default_cache_root() -> Option<PathBuf> {
    std::env::var_os("CLEM_CACHE_DIR")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| dirs::cache_dir().map(|p| p.join("clem")))
}

/// The folder the built-in scene is cached in under `cache_root`.
pub fn builtin_scene_dir(cache_root: &Path) -> PathBuf {
    cache_root.join(format!("phantom-scene-v{PHANTOM_SCENE_VERSION}"))
}

/// Whether the built-in scene is cached under `cache_root` (its `scene.toml` is there).
pub fn builtin_scene_is_cached(cache_root: Option<&Path>) -> bool {
    cache_root.is_some_and(|r| builtin_scene_dir(r).join(SCENE_FILE).is_file())
}

/// The built-in scene ([`clem_anatomy::builtin_scene`]), read from `cache_root` when it was
/// built before, otherwise built and written there (into a temporary folder renamed into
/// place, so an interrupted build leaves no half cache). A cache whose landmarks are not the
/// phantom's (an older phantom) is rebuilt. Returns the scene and whether it came from the
/// cache. With no usable cache folder the scene is built and returned anyway.
pub fn builtin_scene(cache_root: Option<&Path>) -> Result<(Scene, bool)> {
    let dir = cache_root.map(builtin_scene_dir);
    if let Some(dir) = &dir
        && let Some(scene) = read_cache(dir, &phantom_landmarks())
    {
        return Ok((scene, true));
    }
    let scene = clem_anatomy::builtin_scene()?;
    if let Some(dir) = &dir {
        write_cache(&scene, dir);
    }
    Ok((scene, false))
}

/// The folder a patient's scene is cached in under `cache_root`.
pub fn patient_scene_dir(cache_root: &Path, patient: &Patient) -> PathBuf {
    cache_root.join(format!("{}-v{PATIENT_SCENE_VERSION}", patient.name()))
}

/// A generated patient and its scene ([`patient_scene`] at [`PATIENT_VOXEL_MM`] with
/// [`BUILTIN_SURFACE`]), read from `cache_root` when it was built before with the same
/// landmarks, otherwise built and written there the way [`builtin_scene`] does. Returns the
/// patient, the scene and whether the scene came from the cache.
pub fn patient_scene_cached(
    options: &PatientOptions,
    cache_root: Option<&Path>,
) -> Result<(Patient, Scene, bool)> {
    let patient = generate_patient(options)?;
    let dir = cache_root.map(|root| patient_scene_dir(root, &patient));
    if let Some(dir) = &dir
        && let Some(scene) = read_cache(dir, &patient.landmarks)
    {
        return Ok((patient, scene, true));
    }
    let scene = patient_scene(&patient, PATIENT_VOXEL_MM, &BUILTIN_SURFACE)?;
    if let Some(dir) = &dir {
        write_cache(&scene, dir);
    }
    Ok((patient, scene, false))
}

/// The scene cached in `dir` when there is one and its landmarks are `expected`; a cache that
/// cannot be read or holds other landmarks (an older build) is removed, to be rebuilt.
fn read_cache(dir: &Path, expected: &[(String, DVec3)]) -> Option<Scene> {
    if !dir.join(SCENE_FILE).is_file() {
        return None;
    }
    if let Ok(scene) = read_scene(dir) {
        let same = expected
            .iter()
            .all(|(n, p)| scene.landmark(n).is_some_and(|q| q.distance(*p) < 1e-9));
        if same {
            return Some(scene);
        }
        let _ = std::fs::remove_dir_all(dir);
    }
    None
}

/// Writes a cached scene into a temporary folder renamed into place (so an interrupted build
/// leaves no half cache); a cache that cannot be written only costs the next start the build.
fn write_cache(scene: &Scene, dir: &Path) {
    if let Some(parent) = dir.parent() {
        let _ = std::fs::create_dir_all(parent);
    }
    let tmp = dir.with_extension(format!("tmp{}", std::process::id()));
    if write_scene(scene, &tmp).is_ok() && std::fs::rename(&tmp, dir).is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
}
