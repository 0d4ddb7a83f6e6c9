//! A smoke run of the fuzz targets' seed corpora through the loaders in the normal test suite
//! (the coverage-guided runs are `scripts/fuzz.sh`): every seed either loads into finite,
//! well-indexed data or fails with one line naming the file, and none panics.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clem_io::{
    read_dicom_series, read_mesh, read_nifti, read_params, read_points, read_profile_csv,
};
use std::path::{Path, PathBuf};

fn seeds(target: &str) -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/seeds")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no seeds in {}", dir.display());
    files
}

/// `file` copied into a fresh folder as `name` (the loaders pick formats by extension).
fn staged(file: &Path, name: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::copy(file, &path).unwrap();
    (dir, path)
}

fn one_line(e: &impl std::fmt::Display, path: &Path) {
    let m = e.to_string();
    assert!(!m.contains('\n'), "{}: {m}", path.display());
    let name = path.file_name().unwrap().to_string_lossy();
    assert!(m.contains(name.as_ref()), "{}: {m}", path.display());
}

#[test]
fn mesh_and_point_seeds() {
    for (target, ext) in [("obj", "obj"), ("ply", "ply"), ("stl", "stl")] {
        for seed in seeds(target) {
            let (_d, p) = staged(&seed, &format!("seed.{ext}"));
            match read_mesh(&p) {
                Ok(m) => {
                    assert!(
                        m.positions().iter().all(|q| q.is_finite()),
                        "{}",
                        seed.display()
                    );
                    let n = m.vertex_count() as u32;
                    assert!(m.triangles().iter().flatten().all(|&i| i < n));
                }
                Err(e) => one_line(&e, &p),
            }
        }
    }
    for seed in seeds("xyz") {
        let (_d, p) = staged(&seed, "seed.xyz");
        match read_points(&p) {
            Ok(points) => assert!(points.iter().all(|q| q.is_finite())),
            Err(e) => one_line(&e, &p),
        }
    }
}

#[test]
fn volume_seeds() {
    for seed in seeds("nifti") {
        let (_d, p) = staged(&seed, "seed.nii");
        match read_nifti(&p) {
            Ok(v) => assert!(v.data().iter().all(|x| x.is_finite())),
            Err(e) => one_line(&e, &p),
        }
    }
    for seed in seeds("dicom_file") {
        let (d, p) = staged(&seed, "seed.dcm");
        match read_dicom_series(d.path(), None) {
            Ok(ct) => assert!(ct.volume.data().iter().all(|x| x.is_finite())),
            Err(e) => assert!(!e.to_string().contains('\n'), "{}: {e}", p.display()),
        }
    }
}

#[test]
fn table_seeds() {
    for seed in seeds("profile_csv") {
        let (_d, p) = staged(&seed, "seed.csv");
        match read_profile_csv(&p) {
            Ok(rows) => assert!(rows.iter().all(|(r, d)| r.is_finite() && d.is_finite())),
            Err(e) => one_line(&e, &p),
        }
    }
    for seed in seeds("params") {
        let (_d, p) = staged(&seed, "seed.toml");
        if let Err(e) = read_params(&p) {
            one_line(&e, &p);
        }
    }
}
