//! Paths as people give them: a folder where a file is expected, a format clem does not read
//! or write. Each refusal is one line naming the option, the path and what would do.

use anyhow::{Result, bail};
use std::path::{Path, PathBuf};

/// The mesh files clem writes (and reads), by extension.
pub const MESH_EXTENSIONS: [&str; 3] = ["obj", "ply", "stl"];

/// The input file `path` given to `flag` (`what` names its kind, e.g. "mesh file"). A folder
/// holding the one file clem expects there (`obvious`, e.g. `session.jsonl` in a `--out`
/// folder) stands for that file; any other folder is refused as a folder.
pub fn input_file(path: &Path, flag: &str, what: &str, obvious: Option<&str>) -> Result<PathBuf> {
    if !path.is_dir() {
        return Ok(path.to_path_buf());
    }
    if let Some(name) = obvious {
        let inside = path.join(name);
        if inside.is_file() {
            return Ok(inside);
        }
        bail!(
            "{flag} {}: is a folder without {name} in it; give the {what} itself",
            path.display()
        );
    }
    bail!(
        "{flag} {}: is a folder; give a {what} (a file) instead",
        path.display()
    );
}

/// Checks an output file before any work: not a folder, in a folder that exists, and with one
/// of `extensions` (lower case, without the dot), which the writer produces.
pub fn output_file(path: &Path, flag: &str, extensions: &[&str]) -> Result<()> {
    if path.is_dir() {
        bail!(
            "{flag} {}: is a folder; give a file name in it (e.g. {})",
            path.display(),
            path.join(format!(
                "out.{}",
                extensions.first().copied().unwrap_or("txt")
            ))
            .display()
        );
    }
    let name = path.file_name().map(|n| n.to_string_lossy().to_lowercase());
    let known = name
        .as_deref()
        .is_some_and(|n| extensions.iter().any(|e| n.ends_with(&format!(".{e}"))));
    if !known {
        let list: Vec<String> = extensions.iter().map(|e| format!(".{e}")).collect();
        bail!(
            "{flag} {}: clem writes {} here; give a file name ending in {}",
            path.display(),
            list.iter()
                .map(|e| e.trim_start_matches('.').to_uppercase())
                .collect::<Vec<_>>()
                .join(" or "),
            list.join(" or ")
        );
    }
    if let Some(parent) = path.parent()
        && !parent.as_os_str().is_empty()
        && !parent.is_dir()
    {
        bail!(
            "{flag} {}: the folder {} does not exist",
            path.display(),
            parent.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folders_and_extensions() {
        let dir = tempfile::tempdir().unwrap();
        let e = output_file(dir.path(), "--out", &["png"]).unwrap_err();
        assert!(e.to_string().contains("is a folder"), "{e}");
        let e = output_file(&dir.path().join("a.jpg"), "--out", &["png"]).unwrap_err();
        assert!(e.to_string().contains("ending in .png"), "{e}");
        assert!(output_file(&dir.path().join("A.PNG"), "--out", &["png"]).is_ok());
        let e = output_file(&dir.path().join("no/a.png"), "--out", &["png"]).unwrap_err();
        assert!(e.to_string().contains("does not exist"), "{e}");
        let e = input_file(dir.path(), "--replay", "log", Some("session.jsonl")).unwrap_err();
        assert!(e.to_string().contains("without session.jsonl"), "{e}");
        std::fs::write(dir.path().join("session.jsonl"), "").unwrap();
        assert_eq!(
            input_file(dir.path(), "--replay", "log", Some("session.jsonl")).unwrap(),
            dir.path().join("session.jsonl")
        );
        let e = input_file(dir.path(), "--mesh", "mesh file", None).unwrap_err();
        assert!(e.to_string().contains("is a folder"), "{e}");
    }
}
