//! `clem mesh` on the real CT data, and its error paths.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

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
