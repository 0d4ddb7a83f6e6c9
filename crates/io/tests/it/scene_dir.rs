//! Scene folders: a scene written and read back exactly, and bad folders refused in one line
//! naming the file.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clem_geom::{DVec3, TriMesh};
use clem_io::{IoError, read_scene, write_scene};
use clem_scene::{SCENE_FILE, Scene, Tissue, TissueRole, landmark};

fn tetrahedron(offset: f64) -> TriMesh {
    let p = [
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(10.0, 0.0, 0.0),
        DVec3::new(0.0, 10.0, 0.0),
        DVec3::new(0.0, 0.0, 10.0),
    ]
    .map(|v| v + DVec3::splat(offset))
    .to_vec();
    TriMesh::new(p, vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]).unwrap()
}

fn scene() -> Scene {
    let mut vein = Tissue::new("subclavian vein", TissueRole::Vein, tetrahedron(20.0));
    vein.opacity = 0.75;
    let mut scene = Scene {
        name: "two tissues".to_owned(),
        tissues: vec![
            Tissue::new("skin", TissueRole::Skin, tetrahedron(0.0)),
            vein,
        ],
        landmarks: Vec::new(),
    };
    scene.set_landmark(landmark::INSERTION_SITE, DVec3::new(1.0, -2.5, 3.125));
    scene.set_landmark(landmark::VEIN_TARGET, DVec3::new(21.0, 21.0, 21.0));
    scene
}

#[test]
fn scene_folder_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("scene");
    let written = scene();
    write_scene(&written, &folder).unwrap();
    assert!(folder.join(SCENE_FILE).is_file());
    // A name that is not file-name-safe is written under a safe one.
    assert!(folder.join("subclavian_vein.ply").is_file());
    let read = read_scene(&folder).unwrap();
    assert_eq!(read.name, written.name);
    assert_eq!(read.tissues.len(), written.tissues.len());
    for (a, b) in written.tissues.iter().zip(&read.tissues) {
        assert_eq!(a.name, b.name);
        assert_eq!(a.role, b.role);
        assert_eq!(a.colour, b.colour);
        assert_eq!(a.opacity, b.opacity);
        assert_eq!(a.mesh.positions(), b.mesh.positions());
        assert_eq!(a.mesh.triangles(), b.mesh.triangles());
    }
    for (name, p) in &written.landmarks {
        assert_eq!(read.landmark(name), Some(*p), "{name}");
    }
}

#[test]
fn bad_scene_folders_are_refused_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing");
    let e = read_scene(&missing).unwrap_err();
    assert_eq!(e.path(), missing);
    let msg = e.to_string();
    assert!(msg.contains("missing") && !msg.contains('\n'), "{msg}");

    let folder = dir.path().join("scene");
    write_scene(&scene(), &folder).unwrap();
    std::fs::write(folder.join(SCENE_FILE), "[[tissue]]\nname = 1\n").unwrap();
    let e = read_scene(&folder).unwrap_err();
    assert!(matches!(e, IoError::Scene { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(msg.contains("scene.toml") && !msg.contains('\n'), "{msg}");

    // A mesh the file names but the folder lacks: the mesh file is named.
    std::fs::write(
        folder.join(SCENE_FILE),
        "[[tissue]]\nname = 'skin'\nrole = 'skin'\nmesh = 'gone.ply'\n",
    )
    .unwrap();
    let msg = read_scene(&folder).unwrap_err().to_string();
    assert!(msg.contains("gone.ply") && !msg.contains('\n'), "{msg}");
}
