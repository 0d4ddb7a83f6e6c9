//! `clem mesh` on the real CT data, and its error paths.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use common::{clem, fails, json, shared};

#[test]
fn head_ct_skin_surface() {
    let Some(ct) = shared("ct/headsq/headsq.nii.gz") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("skin.obj");
    // The skin of this head CT is at about 500 in its own units.
    let r = clem(&[
        "mesh",
        "--ct",
        ct.to_str().unwrap(),
        "--iso",
        "500",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let v: serde_json::Value = serde_json::from_str(r.stdout.trim()).unwrap();
    assert_eq!(v["dims"], serde_json::json!([64, 64, 93]));
    assert!(v["components"].as_u64().unwrap() >= 1);
    let mesh = clem_io::read_mesh(&out).unwrap();
    assert_eq!(mesh.vertex_count() as u64, v["vertices"].as_u64().unwrap());
    // A head of about 200 mm × 200 mm × 140 mm: its skin is tens of thousands of mm².
    let area = v["area_mm2"].as_f64().unwrap();
    assert!((5e4..2e5).contains(&area), "area {area}");
}

#[test]
fn popi_skin_only() {
    let Some(ct) = shared("ct/popi-thorax-00") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("skin.ply");
    let all = json(&clem(&[
        "mesh",
        "--ct",
        ct.to_str().unwrap(),
        "--iso",
        "-300",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]));
    let skin = json(&clem(&[
        "mesh",
        "--ct",
        ct.to_str().unwrap(),
        "--iso",
        "-300",
        "--skin",
        "--smooth",
        "5",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]));
    let (a, s) = (
        all["area_mm2"].as_f64().unwrap(),
        skin["area_mm2"].as_f64().unwrap(),
    );
    // The skin alone is well under half of every −300 HU surface (lungs, airways, table).
    assert!(s < 0.5 * a, "skin {s} of {a} mm²");
    assert_eq!(
        clem_io::read_mesh(&out).unwrap().triangle_count() as u64,
        skin["faces"].as_u64().unwrap()
    );
}

#[test]
fn mesh_errors_are_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.ply");
    let o = out.to_str().unwrap();
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let junk = dir.path().join("junk.nii");
    std::fs::write(&junk, b"not a nifti file").unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec![
                "mesh",
                "--ct",
                "/no/such/ct.nii.gz",
                "--iso",
                "0",
                "--out",
                o,
            ],
            "/no/such/ct.nii.gz",
        ),
        (
            vec![
                "mesh",
                "--ct",
                empty.to_str().unwrap(),
                "--iso",
                "0",
                "--out",
                o,
            ],
            "empty",
        ),
        (
            vec![
                "mesh",
                "--ct",
                junk.to_str().unwrap(),
                "--iso",
                "0",
                "--out",
                o,
            ],
            "junk.nii",
        ),
        (
            vec![
                "mesh",
                "--ct",
                junk.to_str().unwrap(),
                "--iso",
                "nan",
                "--out",
                o,
            ],
            "nan",
        ),
        (
            vec![
                "mesh",
                "--ct",
                junk.to_str().unwrap(),
                "--iso",
                "0",
                "--out",
                "x.vtk",
            ],
            "x.vtk",
        ),
    ];
    for (args, needle) in cases {
        fails(&args, &[needle]);
    }
    assert!(!out.exists());
}

#[test]
fn contrast_ct_scene_with_a_label_mask() {
    let Some(dir) = shared("ct/chest-contrast-crop") else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    let scene = out.path().join("scene");
    let v = json(&clem(&[
        "mesh",
        "--ct",
        dir.join("ct.nii.gz").to_str().unwrap(),
        "--scene",
        scene.to_str().unwrap(),
        "--labels",
        dir.join("subclavian_artery_left.nii.gz").to_str().unwrap(),
        dir.join("aorta.nii.gz").to_str().unwrap(),
        "--landmark",
        "insertion_site=40,-150,785.6",
        "--json",
    ]));
    let roles: Vec<(&str, &str)> = v["tissues"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| (t["name"].as_str().unwrap(), t["role"].as_str().unwrap()))
        .collect();
    assert!(roles.contains(&("skin", "skin")), "{roles:?}");
    assert!(
        roles.contains(&("subclavian_artery_left", "artery")),
        "{roles:?}"
    );
    assert!(roles.contains(&("aorta", "artery")), "{roles:?}");
    assert_eq!(
        v["landmarks"]["insertion_site"],
        serde_json::json!([40.0, -150.0, 785.6])
    );
    assert!(v["landmarks"]["artery_target"].is_array());
    let read = clem_io::read_scene(&scene).unwrap();
    assert_eq!(read.tissues.len(), roles.len());
}

#[test]
fn scene_errors_are_one_line() {
    let Some(dir) = shared("ct/chest-contrast-crop") else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    let ct = dir.join("ct.nii.gz");
    let scene = out.path().join("s");
    // A mask whose name says nothing about its role.
    let odd = out.path().join("thing.nii.gz");
    std::fs::copy(dir.join("aorta.nii.gz"), &odd).unwrap();
    let base = [
        "mesh",
        "--ct",
        ct.to_str().unwrap(),
        "--scene",
        scene.to_str().unwrap(),
    ];
    fn with<'a>(base: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
        [base, extra].concat()
    }
    fails(
        &with(&base, &["--labels", odd.to_str().unwrap()]),
        &["thing", "FILE:ROLE"],
    );
    fails(
        &with(&base, &["--landmark", "insertion_site=1,2"]),
        &["insertion_site"],
    );
    fails(
        &with(&base, &["--labels", "/no/such/mask.nii.gz"]),
        &["mask.nii.gz"],
    );
    let with_role = format!("{}:vein", odd.display());
    let v = json(&clem(&with(&base, &["--labels", &with_role, "--json"])));
    assert!(
        v["tissues"]
            .as_array()
            .unwrap()
            .iter()
            .any(|t| t["role"] == "vein")
    );
}
