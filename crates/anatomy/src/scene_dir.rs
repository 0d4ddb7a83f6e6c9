//! Scene folders on disk (`scene.toml` and one mesh per tissue), and the built-in phantom
//! scene, built once and cached.

use crate::patient::{Patient, PatientOptions, generate_patient};
use crate::phantom::{PhantomOptions, thorax_phantom};
use crate::scene::{SceneFile, TissueEntry};
use crate::segment::SurfaceOptions;
use crate::{AnatomyError, Scene, Tissue, phantom_scene};
use clem_geom::DVec3;
use clem_io::{MeshFormat, read_mesh, write_mesh};
use std::path::{Path, PathBuf};

/// The name of the file that describes a scene folder.
pub const SCENE_FILE: &str = "scene.toml";

/// Bumped whenever the phantom or its scene pipeline changes, so a stale cache is rebuilt.
pub const PHANTOM_SCENE_VERSION: u32 = 4;

fn io_error(path: &Path, what: impl std::fmt::Display) -> AnatomyError {
    AnatomyError::Io(format!("{}: {what}", path.display()))
}

/// Reads a scene folder: `DIR/scene.toml` and the meshes it names.
///
/// # Errors
/// One-line messages naming the file: a missing folder or `scene.toml`, malformed TOML, an
/// unknown role, a mesh that cannot be read.
pub fn read_scene(dir: &Path) -> Result<Scene, AnatomyError> {
    let toml_path = dir.join(SCENE_FILE);
    if !dir.is_dir() {
        return Err(io_error(
            dir,
            "not a folder (a scene is a folder with scene.toml)",
        ));
    }
    let text = std::fs::read_to_string(&toml_path).map_err(|e| io_error(&toml_path, e))?;
    let file = SceneFile::parse(&text).map_err(|e| io_error(&toml_path, e))?;
    let mut tissues = Vec::with_capacity(file.tissues.len());
    for entry in &file.tissues {
        let mesh_path = dir.join(&entry.mesh);
        let mesh = read_mesh(&mesh_path).map_err(|e| AnatomyError::Io(e.to_string()))?;
        let mut tissue = Tissue::new(entry.name.clone(), entry.role, mesh);
        if let Some(c) = entry.colour {
            tissue.colour = c;
        }
        if let Some(o) = entry.opacity {
            tissue.opacity = o;
        }
        tissues.push(tissue);
    }
    let name = if file.name.is_empty() {
        dir.file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
    } else {
        file.name
    };
    Ok(Scene {
        name,
        tissues,
        landmarks: file
            .landmarks
            .into_iter()
            .map(|(n, p)| (n, DVec3::from_array(p)))
            .collect(),
    })
}

/// Writes a scene folder (created if needed): `NAME.ply` (binary PLY, exact coordinates) per
/// tissue, then `scene.toml`. Each file is written atomically.
pub fn write_scene(scene: &Scene, dir: &Path) -> Result<(), AnatomyError> {
    std::fs::create_dir_all(dir).map_err(|e| io_error(dir, e))?;
    let mut entries = Vec::with_capacity(scene.tissues.len());
    for tissue in &scene.tissues {
        let file_name = format!("{}.ply", sanitise(&tissue.name));
        write_mesh(&dir.join(&file_name), &tissue.mesh, MeshFormat::PlyBinary)
            .map_err(|e| AnatomyError::Io(e.to_string()))?;
        entries.push(TissueEntry {
            name: tissue.name.clone(),
            role: tissue.role,
            mesh: file_name,
            colour: Some(tissue.colour),
            opacity: Some(tissue.opacity),
        });
    }
    let file = SceneFile {
        name: scene.name.clone(),
        frame: crate::scene::FRAME.to_owned(),
        tissues: entries,
        landmarks: scene
            .landmarks
            .iter()
            .map(|(n, p)| (n.clone(), p.to_array()))
            .collect(),
    };
    let path = dir.join(SCENE_FILE);
    let tmp = dir.join(format!(".{SCENE_FILE}.{}.tmp", std::process::id()));
    std::fs::write(&tmp, file.to_toml()).map_err(|e| io_error(&tmp, e))?;
    std::fs::rename(&tmp, &path).map_err(|e| io_error(&path, e))
}

/// A file-name-safe version of a tissue name.
fn sanitise(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Where clem caches what it builds (the built-in scene): `$CLEM_CACHE_DIR`, else
/// `$XDG_CACHE_HOME/clem`, else `$HOME/.cache/clem`; `None` when none is set.
pub fn default_cache_root() -> Option<PathBuf> {
    let var = |name| {
        std::env::var_os(name)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    var("CLEM_CACHE_DIR")
        .or_else(|| var("XDG_CACHE_HOME").map(|p| p.join("clem")))
        .or_else(|| var("HOME").map(|p| p.join(".cache").join("clem")))
}

/// The folder the built-in scene is cached in under `cache_root`.
pub fn builtin_scene_dir(cache_root: &Path) -> PathBuf {
    cache_root.join(format!("phantom-scene-v{PHANTOM_SCENE_VERSION}"))
}

/// The surface options of the built-in scene: 10 Taubin iterations, at most 150 000
/// triangles per tissue.
pub const BUILTIN_SURFACE: SurfaceOptions = SurfaceOptions {
    smooth_iterations: 10,
    target_triangles: Some(150_000),
};

/// The built-in scene: the default phantom (1 mm voxels, no noise) through
/// [`phantom_scene`], read from `cache_root` when it was built before, otherwise built and
/// written there (into a temporary folder renamed into place, so an interrupted build leaves
/// no half cache). A cache whose landmarks are not the phantom's (an older phantom) is rebuilt.
/// Returns the scene and whether it came from the cache. With no usable cache folder the
/// scene is built and returned anyway.
pub fn builtin_scene(cache_root: Option<&Path>) -> Result<(Scene, bool), AnatomyError> {
    let dir = cache_root.map(builtin_scene_dir);
    if let Some(dir) = &dir
        && dir.join(SCENE_FILE).is_file()
        && let Ok(scene) = read_scene(dir)
    {
        let expected = crate::phantom::phantom_landmarks();
        let same = expected
            .iter()
            .all(|(n, p)| scene.landmark(n).is_some_and(|q| q.distance(*p) < 1e-9));
        if same {
            return Ok((scene, true));
        }
        let _ = std::fs::remove_dir_all(dir);
    }
    let phantom = thorax_phantom(&PhantomOptions {
        noise_hu: 0.0,
        ..PhantomOptions::default()
    })?;
    let scene = phantom_scene(&phantom, &BUILTIN_SURFACE)?;
    if let Some(dir) = &dir {
        write_cache(&scene, dir);
    }
    Ok((scene, false))
}

/// Bumped whenever the patient generator or its scene pipeline changes, so a stale cache is
/// rebuilt.
pub const PATIENT_SCENE_VERSION: u32 = 1;

/// The voxel size a patient's scene is meshed at, mm.
pub const PATIENT_VOXEL_MM: f64 = 1.0;

/// The folder a patient's scene is cached in under `cache_root`.
pub fn patient_scene_dir(cache_root: &Path, patient: &Patient) -> PathBuf {
    cache_root.join(format!("{}-v{PATIENT_SCENE_VERSION}", patient.name()))
}

/// A generated patient and its scene ([`crate::patient_scene`] at [`PATIENT_VOXEL_MM`] with
/// [`BUILTIN_SURFACE`]), read from `cache_root` when it was built before with the same
/// landmarks, otherwise built and written there the way [`builtin_scene`] does. Returns the
/// patient, the scene and whether the scene came from the cache.
pub fn patient_scene_cached(
    options: &PatientOptions,
    cache_root: Option<&Path>,
) -> Result<(Patient, Scene, bool), AnatomyError> {
    let patient = generate_patient(options)?;
    let dir = cache_root.map(|root| patient_scene_dir(root, &patient));
    if let Some(dir) = &dir
        && dir.join(SCENE_FILE).is_file()
        && let Ok(scene) = read_scene(dir)
    {
        let same = patient
            .landmarks
            .iter()
            .all(|(n, p)| scene.landmark(n).is_some_and(|q| q.distance(*p) < 1e-9));
        if same {
            return Ok((patient, scene, true));
        }
        let _ = std::fs::remove_dir_all(dir);
    }
    let scene = crate::patient_scene(&patient, PATIENT_VOXEL_MM, &BUILTIN_SURFACE)?;
    if let Some(dir) = &dir {
        write_cache(&scene, dir);
    }
    Ok((patient, scene, false))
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
