//! Scene folders on disk: `scene.toml` ([`SceneFile`], described in `clem-scene`) and one mesh
//! per tissue.

use crate::file::{read_toml_text, write_atomically};
use crate::{IoError, MeshFormat, read_mesh, write_mesh};
use clem_geom::DVec3;
use clem_scene::{FRAME, SCENE_FILE, Scene, SceneFile, Tissue, TissueEntry};
use std::io::Write;
use std::path::Path;

/// The largest `scene.toml` read, bytes (a scene with hundreds of tissues is a few kB).
const MAX_SCENE_FILE_BYTES: u64 = 1 << 20;

/// Reads a scene folder: `DIR/scene.toml` and the meshes it names (OBJ, PLY or STL).
///
/// # Errors
/// One-line messages naming the file: a missing folder or `scene.toml`, malformed TOML, an
/// unknown role ([`IoError::Scene`]), a mesh that cannot be read.
pub fn read_scene(dir: &Path) -> Result<Scene, IoError> {
    if !dir.is_dir() {
        return Err(IoError::read(
            dir,
            std::io::Error::other("not a folder (a scene is a folder with scene.toml)"),
        ));
    }
    let toml_path = dir.join(SCENE_FILE);
    let text = read_scene_file(&toml_path)?;
    let file = SceneFile::parse(&text).map_err(|source| IoError::Scene {
        path: toml_path.clone(),
        source,
    })?;
    let mut tissues = Vec::with_capacity(file.tissues.len());
    for entry in &file.tissues {
        let mesh = read_mesh(&dir.join(&entry.mesh))?;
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

/// `scene.toml`'s text: a regular file of at most [`MAX_SCENE_FILE_BYTES`], UTF-8.
fn read_scene_file(path: &Path) -> Result<String, IoError> {
    read_toml_text(path, MAX_SCENE_FILE_BYTES, |len| IoError::TooLarge {
        path: path.to_path_buf(),
        reason: format!(
            "{len} bytes is too large for a scene file (at most {MAX_SCENE_FILE_BYTES})"
        ),
    })
}

/// Writes a scene folder (created if needed): `NAME.ply` (binary PLY, exact coordinates) per
/// tissue, then `scene.toml`. Each file is written atomically.
///
/// # Errors
/// The folder or a file cannot be written (the message names it).
pub fn write_scene(scene: &Scene, dir: &Path) -> Result<(), IoError> {
    std::fs::create_dir_all(dir).map_err(|e| IoError::write(dir, e))?;
    let mut entries = Vec::with_capacity(scene.tissues.len());
    for tissue in &scene.tissues {
        let file_name = format!("{}.ply", sanitise(&tissue.name));
        write_mesh(&dir.join(&file_name), &tissue.mesh, MeshFormat::PlyBinary)?;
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
        frame: FRAME.to_owned(),
        tissues: entries,
        landmarks: scene
            .landmarks
            .iter()
            .map(|(n, p)| (n.clone(), p.to_array()))
            .collect(),
    };
    let text = file.to_toml();
    write_atomically(&dir.join(SCENE_FILE), |w| w.write_all(text.as_bytes()))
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
