//! Reading the real meshes in `../shared/data/meshes`: counts, agreement between formats, an
//! independent OBJ reader, round trips and damaged copies. Each test is skipped, with a
//! printed reason, when the data folder is absent.

use clem_geom::{DVec3, TriMesh};
use clem_io::{MeshFormat, read_mesh, read_points, write_mesh};
use clem_testdata::shared;

const TORSO_VERTICES: usize = 12_015;
const TORSO_TRIANGLES: usize = 23_762;
const BUNNY_VERTICES: usize = 35_947;
const BUNNY_FACES: usize = 69_451;

fn bounds(mesh: &TriMesh) -> (DVec3, DVec3) {
    mesh.positions().iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    )
}

#[test]
fn torso_obj_ply_and_stl_agree() {
    let Some(dir) = shared("meshes") else { return };
    let obj = read_mesh(&dir.join("Torso.obj")).unwrap();
    let ply = read_mesh(&dir.join("Torso.ply")).unwrap();
    let stl = read_mesh(&dir.join("Torso.stl")).unwrap();
    let (lo, hi) = bounds(&obj);
    for (name, mesh) in [("ply", &ply), ("stl", &stl), ("obj", &obj)] {
        assert_eq!(mesh.vertex_count(), TORSO_VERTICES, "{name}");
        assert_eq!(mesh.triangle_count(), TORSO_TRIANGLES, "{name}");
        let (l, h) = bounds(mesh);
        assert!((l - lo).abs().max_element() < 1e-3, "{name}: {l} vs {lo}");
        assert!((h - hi).abs().max_element() < 1e-3, "{name}: {h} vs {hi}");
    }
    // The three files were exported from one mesh whose vertices are numbered in order of
    // first use, so even STL's merged corners come back in the same order: the meshes agree
    // vertex by vertex (OBJ text has 6 decimals, PLY and STL are f32).
    assert_eq!(ply.triangles(), obj.triangles());
    assert_eq!(stl.triangles(), obj.triangles());
    for (a, (b, c)) in obj
        .positions()
        .iter()
        .zip(ply.positions().iter().zip(stl.positions()))
    {
        assert!((*a - *b).abs().max_element() < 1e-5, "{a} vs {b}");
        assert_eq!(b, c);
    }
    // A torso in mm: about 34 cm wide and 73 cm tall.
    let size = hi - lo;
    assert!(size.x > 300.0 && size.x < 400.0 && size.z > 600.0, "{size}");
}

#[test]
fn torso_obj_matches_tobj() {
    let Some(dir) = shared("meshes") else { return };
    let path = dir.join("Torso.obj");
    let ours = read_mesh(&path).unwrap();
    let options = tobj::LoadOptions {
        triangulate: true,
        ..Default::default()
    };
    let (models, _) = tobj::load_obj(&path, &options).unwrap();
    let mut corners = 0;
    let mut ours_t = ours.triangles().iter();
    for model in &models {
        let m = &model.mesh;
        for t in m.indices.chunks_exact(3) {
            let mine = ours_t.next().unwrap();
            for (k, &i) in t.iter().enumerate() {
                let i = i as usize;
                let theirs = DVec3::new(
                    m.positions[3 * i].into(),
                    m.positions[3 * i + 1].into(),
                    m.positions[3 * i + 2].into(),
                );
                let p = ours.positions()[mine[k] as usize];
                assert!((p - theirs).abs().max_element() < 1e-4, "{p} vs {theirs}");
                corners += 1;
            }
        }
    }
    assert!(ours_t.next().is_none());
    assert_eq!(corners, 3 * TORSO_TRIANGLES);
}

#[test]
fn bunny_with_extra_vertex_properties() {
    let Some(dir) = shared("meshes") else { return };
    let path = dir.join("bunny.ply");
    let bunny = read_mesh(&path).unwrap();
    assert_eq!(bunny.vertex_count(), BUNNY_VERTICES);
    // All faces of this file are triangles.
    assert_eq!(bunny.triangle_count(), BUNNY_FACES);
    let points = read_points(&path).unwrap();
    assert_eq!(points, bunny.positions());
    // The Stanford bunny is stored in metres: about 0.16 m across.
    let (lo, hi) = bounds(&bunny);
    assert!((hi - lo).max_element() < 0.2, "{lo} {hi}");
}

#[test]
fn torso_round_trips_through_every_format() {
    let Some(dir) = shared("meshes") else { return };
    let torso = read_mesh(&dir.join("Torso.ply")).unwrap();
    let out = tempfile::tempdir().unwrap();
    for (name, format) in [
        ("t.obj", MeshFormat::Obj),
        ("a.ply", MeshFormat::PlyAscii),
        ("b.ply", MeshFormat::PlyBinary),
        ("a.stl", MeshFormat::StlAscii),
        ("b.stl", MeshFormat::StlBinary),
    ] {
        let path = out.path().join(name);
        write_mesh(&path, &torso, format).unwrap();
        let back = read_mesh(&path).unwrap();
        // Positions came from f32, so even STL is exact here; OBJ and PLY would be for any f64.
        assert_eq!(back, torso, "{name}");
    }
}

#[test]
fn damaged_copies_of_real_files_are_refused() {
    let Some(dir) = shared("meshes") else { return };
    let out = tempfile::tempdir().unwrap();
    for name in ["Torso.ply", "Torso.stl", "bunny.ply", "Torso.obj"] {
        let bytes = std::fs::read(dir.join(name)).unwrap();
        let cut = out.path().join(name);
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let err = read_mesh(&cut).unwrap_err();
        let msg = err.to_string();
        assert_eq!(err.path(), cut);
        if name.ends_with(".obj") {
            // Half an OBJ is a valid OBJ whose faces name vertices past the cut, or whose
            // last line is cut mid-number.
            assert!(msg.contains(name), "{msg}");
        } else {
            assert!(
                msg.contains(name) && msg.contains("truncated") && !msg.contains('\n'),
                "{msg}"
            );
        }
    }
}
