//! The first hour (issue 16): paths as people give them (item 3), readable fit results (item
//! 4) and the sanity checks that catch wrong units and wrong places (item 2), each through the
//! commands the issue quotes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use clem_geom::TriMesh;
use clem_io::{MeshFormat, write_mesh};
use common::{clem, fails, json, shared};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A profile CSV of `rows` rows 0.5 mm apart: `-depth_mm · exp(-r/4)`.
fn profile_csv(dir: &Path, rows: usize, depth_mm: f64) -> PathBuf {
    let mut text = String::from("r_mm,displacement_mm\n");
    for k in 0..rows {
        let r = 0.5 * k as f64;
        text += &format!("{r},{}\n", -depth_mm * (-r / 4.0).exp());
    }
    let p = dir.join("profile.csv");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn replay_takes_the_out_folder_and_names_a_folder_without_a_log() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/artery.toml");
    let run = clem(&[
        "sim",
        "--headless",
        "--script",
        s(&script),
        "--out",
        s(&out),
        "--json",
    ]);
    assert_eq!(run.code, 0, "{}", run.stderr);
    // The folder --out wrote is what --replay takes.
    let v = json(&clem(&["sim", "--replay", s(&out), "--json"]));
    assert_eq!(v["matches_recorded"], true, "{v}");
    assert_eq!(v["outcome"], "arterial_puncture");
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    fails(
        &["sim", "--replay", s(&empty)],
        &["--replay", "empty", "is a folder without session.jsonl"],
    );
}

#[test]
fn files_clem_does_not_read_or_write_are_named_with_what_it_does() {
    let dir = tempfile::tempdir().unwrap();
    let nrrd = dir.path().join("vol.nrrd");
    std::fs::write(&nrrd, b"NRRD0004\n").unwrap();
    fails(
        &["mesh", "--ct", s(&nrrd), "--iso", "-300", "--out", "a.obj"],
        &["vol.nrrd", ".nii, .nii.gz", "DICOM"],
    );
    if let Some(slice) = shared("dicom/CT_small.dcm") {
        fails(
            &["mesh", "--ct", s(&slice), "--iso", "-300", "--out", "a.obj"],
            &["CT_small.dcm", "one DICOM file", "series from its folder"],
        );
    }
    // render writes PNG only: a .jpg name is refused before anything renders.
    let jpg = dir.path().join("a.jpg");
    fails(&["render", "--out", s(&jpg)], &["a.jpg", ".png"]);
    assert!(!jpg.exists());
    // A folder where a file is expected is named as a folder.
    fails(
        &[
            "deform",
            "--mesh",
            s(dir.path()),
            "--contact",
            "0,0,0",
            "--tool",
            "0,0,1",
            "--params",
            "../../params/default.toml",
            "--set",
            "finger",
            "--out",
            "b.obj",
        ],
        &["--mesh", "is a folder"],
    );
    fails(
        &["phantom", "--out", s(dir.path())],
        &["--out", "is a folder"],
    );
}

#[test]
fn stdout_closing_early_ends_quietly() {
    // 150 001 rows: far more than a pipe holds, so clem is still writing when it closes.
    let mut child = Command::new(env!("CARGO_BIN_EXE_clem"))
        .args([
            "profile", "--model", "clem", "--alpha", "0", "--c1", "0.25", "--c2", "0", "--step",
            "0.0001",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut head = [0u8; 700];
    child.stdout.take().unwrap().read_exact(&mut head).unwrap();
    // The read end is dropped here, as `head -c 700` exits.
    let out = child.wait_with_output().unwrap();
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(out.status.code(), Some(141));
    assert!(head.starts_with(b"r_mm,weight\n"));
}

#[test]
fn fit_reports_units_fixed_point_and_the_rows_dropped() {
    let dir = tempfile::tempdir().unwrap();
    // The case: 41 rows, the last 10 beyond --radius 15 mm.
    let csv = profile_csv(dir.path(), 41, 3.0);
    let text = clem(&["fit", "--profile", s(&csv)]);
    assert_eq!(text.code, 0, "{}", text.stderr);
    let t = &text.stdout;
    assert!(
        t.contains("rows: 41 read, 10 beyond --radius 15 mm dropped"),
        "{t}"
    );
    assert!(t.contains("normalised"), "{t}");
    assert!(t.contains("lambda_mm") && t.contains(" mm\n"), "{t}");
    // Text names are the JSON's; no number in exponent notation.
    assert!(t.contains("jump_at_radius") && !t.contains("w(R) "), "{t}");
    let exponent = t
        .as_bytes()
        .windows(3)
        .any(|w| w[0].is_ascii_digit() && w[1] == b'e' && (w[2].is_ascii_digit() || w[2] == b'-'));
    assert!(!exponent, "{t}");
    // One JSON shape for one model and for all.
    for model in ["clem", "continuum", "all"] {
        let v = json(&clem(&[
            "fit",
            "--profile",
            s(&csv),
            "--model",
            model,
            "--json",
        ]));
        let ranking = v["ranking"].as_array().unwrap();
        assert_eq!(ranking.len(), if model == "all" { 2 } else { 1 }, "{v}");
        for name in ranking {
            let fit = &v["models"][name.as_str().unwrap()];
            assert_eq!(fit["samples"], 31, "{v}");
        }
        assert_eq!(v["rows"]["read"], 41);
        assert_eq!(v["rows"]["beyond_radius"], 10);
    }
}

#[test]
fn force_n_gives_the_saved_stiffness() {
    let dir = tempfile::tempdir().unwrap();
    let csv = profile_csv(dir.path(), 31, 3.0);
    let params = dir.path().join("p.toml");
    let v = json(&clem(&[
        "fit",
        "--profile",
        s(&csv),
        "--force-n",
        "0.6",
        "--save",
        s(&params),
        "--set",
        "mine",
        "--json",
    ]));
    // 0.6 N over the 3 mm at the contact.
    assert!(
        (v["stiffness_n_per_mm"].as_f64().unwrap() - 0.2).abs() < 1e-12,
        "{v}"
    );
    assert!(
        (v["contact_depth_mm"].as_f64().unwrap() - 3.0).abs() < 1e-12,
        "{v}"
    );
    let file = clem_io::read_params(&params).unwrap();
    let k = file.sets["mine"].stiffness_n_per_mm.unwrap();
    assert!((k - 0.2).abs() < 1e-12, "{k}");
    let text = clem(&["fit", "--profile", s(&csv), "--force-n", "0.6"]);
    assert!(
        text.stdout
            .contains("stiffness_n_per_mm 0.2000 (0.6000 N over 3.000 mm"),
        "{}",
        text.stdout
    );
}

#[test]
fn a_ct_not_in_hounsfield_units_is_named() {
    let Some(head) = shared("ct/headsq/headsq.nii.gz") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("skin.obj");
    fails(
        &[
            "mesh",
            "--ct",
            s(&head),
            "--iso",
            "-300",
            "--skin",
            "--out",
            s(&out),
        ],
        &[
            "--iso -300",
            "headsq.nii.gz",
            "values 0..3926",
            "Hounsfield units?",
        ],
    );
    fails(
        &[
            "mesh",
            "--ct",
            s(&head),
            "--scene",
            s(&dir.path().join("scene")),
        ],
        &["headsq.nii.gz", "Hounsfield units?"],
    );
    assert!(!dir.path().join("scene").exists());
    // In the volume's own units the surface is made, with the warning.
    let r = clem(&["mesh", "--ct", s(&head), "--iso", "500", "--out", s(&out)]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(
        r.stderr.contains("warning") && r.stderr.contains("Hounsfield"),
        "{}",
        r.stderr
    );
}

#[test]
fn points_off_their_surface_and_meshes_in_metres_are_caught() {
    let dir = tempfile::tempdir().unwrap();
    let params = "../../params/default.toml";
    if let Some(torso) = shared("meshes/Torso.obj") {
        // The case: a contact 1000 mm from the mesh no longer "moves 0 vertices".
        fails(
            &[
                "deform",
                "--mesh",
                s(&torso),
                "--contact",
                "1000,0,0",
                "--tool",
                "1000,0,5",
                "--params",
                params,
                "--set",
                "finger",
                "--out",
                s(&dir.path().join("t.obj")),
            ],
            &[
                "--contact 1000,0,0",
                "mm from --mesh",
                "Torso.obj",
                "within 5 mm",
            ],
        );
    }
    if let Some(ct) = shared("ct/chest-contrast-crop/ct.nii.gz") {
        // The README's old example: about 500 mm outside the chest crop.
        fails(
            &[
                "mesh",
                "--ct",
                s(&ct),
                "--scene",
                s(&dir.path().join("crop")),
                "--landmark",
                "insertion_site=60,-80,40",
            ],
            &[
                "--landmark insertion_site=60,-80,40",
                "mm from the scene's skin",
            ],
        );
    }
    // A 20 mm patch written in metres deforms with a warning naming the unit.
    let metres = dir.path().join("patch-m.obj");
    write_mesh(
        &metres,
        &TriMesh::planar_grid(21, 21, 0.001).unwrap(),
        MeshFormat::Obj,
    )
    .unwrap();
    let r = clem(&[
        "deform",
        "--mesh",
        s(&metres),
        "--contact",
        "0.01,0.01,0",
        "--tool",
        "0.01,0.01,-0.002",
        "--params",
        params,
        "--set",
        "finger",
        "--out",
        s(&dir.path().join("d.obj")),
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(r.stderr.contains("metres"), "{}", r.stderr);
    // A scan pair's contact 20 mm off the rest scan (the scan measurement's own check).
    let rest = dir.path().join("rest.obj");
    write_mesh(
        &rest,
        &TriMesh::planar_grid(41, 41, 1.0).unwrap(),
        MeshFormat::Obj,
    )
    .unwrap();
    fails(
        &[
            "fit",
            "--rest",
            s(&rest),
            "--pressed",
            s(&rest),
            "--contact",
            "20,20,20",
            "--radial",
        ],
        &["rest.obj", "contact point is 20.00 mm from the rest scan"],
    );
}

#[test]
fn a_dent_the_scan_cannot_resolve_is_warned_about() {
    let Some(torso) = shared("meshes/Torso.obj") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // A vertex of the Torso's chest (about 6 mm edges there) pressed 5 mm with the needle set,
    // whose dent is a few mm wide.
    let contact = "-51.268997,-119.973099,-47.679993";
    let pressed = dir.path().join("pressed.obj");
    let r = clem(&[
        "deform",
        "--mesh",
        s(&torso),
        "--contact",
        contact,
        "--tool",
        "-51.268997,-114.973099,-47.679993",
        "--params",
        "../../params/default.toml",
        "--set",
        "needle",
        "--out",
        s(&pressed),
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let fit = clem(&[
        "fit",
        "--rest",
        s(&torso),
        "--pressed",
        s(&pressed),
        "--contact",
        contact,
        "--radial",
    ]);
    assert_eq!(fit.code, 0, "{}", fit.stderr);
    assert!(
        fit.stderr.contains("under the rest scan's spacing"),
        "{}",
        fit.stderr
    );
    // A finely sampled dent gets no such warning.
    let csv = profile_csv(dir.path(), 31, 3.0);
    let fine = clem(&["fit", "--profile", s(&csv)]);
    assert!(!fine.stderr.contains("warning"), "{}", fine.stderr);
    // Too few rows in the dent for the model's parameters.
    let coarse = dir.path().join("coarse.csv");
    std::fs::write(
        &coarse,
        "r_mm,displacement_mm\n0,-3\n2,-1.2\n4,-0.5\n6,-0.2\n8,-0.05\n10,-0.01\n12,0\n14,0\n",
    )
    .unwrap();
    let few = clem(&["fit", "--profile", s(&coarse), "--model", "clem"]);
    assert_eq!(few.code, 0, "{}", few.stderr);
    assert!(few.stderr.contains("fewer than 9"), "{}", few.stderr);
}
