//! The `clem` command line: outputs, JSON keys, and every error path (one line on stderr,
//! non-zero exit, no panic).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use common::{clem, fails, json, shared};

use std::path::{Path, PathBuf};

/// A 3 × 3-vertex square patch (8 triangles) as OBJ, 2 mm spacing.
fn write_patch(dir: &Path) -> PathBuf {
    let mut s = String::new();
    for j in 0..3 {
        for i in 0..3 {
            s += &format!("v {} {} 0\n", 2 * i, 2 * j);
        }
    }
    for j in 0..2 {
        for i in 0..2 {
            let v = j * 3 + i + 1;
            s += &format!("f {} {} {}\nf {} {} {}\n", v, v + 1, v + 4, v, v + 4, v + 3);
        }
    }
    let p = dir.join("patch.obj");
    std::fs::write(&p, s).unwrap();
    p
}

#[test]
fn no_arguments_opens_the_trainer_or_says_there_is_no_display() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_clem"))
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    assert_ne!(out.status.code(), Some(0));
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = err
        .lines()
        .filter(|l| l.starts_with("clem: error"))
        .collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(
        lines[0].contains("clem render") && lines[0].contains("--headless"),
        "{err}"
    );
    let r = clem(&["--help"]);
    assert_eq!(r.code, 0);
    for c in [
        "profile", "lem", "deform", "bench", "sim", "render", "mesh", "phantom",
    ] {
        assert!(r.stdout.contains(c), "{}", r.stdout);
    }
    let h = clem(&["lem", "--help"]);
    assert_eq!(h.code, 0);
    assert!(h.stdout.contains("--incompressible"));
}

#[test]
fn profile_tables() {
    let r = clem(&[
        "profile", "--model", "clem", "--alpha", "0.001", "--c1", "0.2", "--c2", "0",
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let lines: Vec<&str> = r.stdout.lines().collect();
    assert_eq!(lines[0], "r_mm,weight");
    assert_eq!(lines.len(), 1 + 31, "0..15 mm in 0.5 mm steps");
    assert_eq!(lines[1], "0,1");
    let (r5, w5) = lines[11].split_once(',').unwrap();
    assert_eq!(r5, "5");
    // exp(0.001·125/6 − 0.2·25/2 + 0.2·5) = exp(−1.4791666…)
    assert!((w5.parse::<f64>().unwrap() - 0.227_827_465_520_290_3).abs() < 1e-14);
    assert!(lines[31].starts_with("15,"));

    let r = clem(&[
        "profile",
        "--model",
        "continuum",
        "--lambda",
        "2",
        "--contact-radius",
        "2",
        "--step",
        "2",
        "--radius",
        "5",
        "--json",
    ]);
    let v = json(&r);
    assert_eq!(v["model"], "continuum");
    let radii: Vec<f64> = v["r_mm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(radii, vec![0.0, 2.0, 4.0, 5.0]);
    let w4 = v["weight"][2].as_f64().unwrap();
    // K0(2)/K0(1)
    assert!((w4 - 0.113_893_872_749_533_44 / 0.421_024_438_240_708_34).abs() < 1e-12);
}

#[test]
fn profile_errors() {
    fails(
        &[
            "profile", "--model", "clem", "--alpha", "nan", "--c1", "0.2", "--c2", "0",
        ],
        &["alpha", "nan"],
    );
    fails(
        &[
            "profile", "--model", "clem", "--alpha", "inf", "--c1", "0.2", "--c2", "0",
        ],
        &["alpha"],
    );
    fails(
        &[
            "profile", "--model", "clem", "--alpha", "1", "--c1", "0.2", "--c2", "0",
        ],
        &["weight", "r = 15 mm"],
    );
    fails(
        &[
            "profile", "--model", "clem", "--alpha", "0", "--c1", "0.2", "--c2", "0", "--radius",
            "-1",
        ],
        &["radius"],
    );
    fails(
        &["profile", "--model", "clem", "--alpha", "0", "--c2", "0"],
        &["--c1"],
    );
    fails(
        &[
            "profile", "--model", "clem", "--alpha", "0", "--c1", "0", "--c2", "0", "--lambda", "2",
        ],
        &["--lambda"],
    );
    fails(
        &[
            "profile",
            "--model",
            "continuum",
            "--lambda",
            "0",
            "--contact-radius",
            "1",
        ],
        &["lambda"],
    );
    fails(
        &["profile", "--model", "elastic", "--lambda", "1"],
        &["elastic"],
    );
    fails(
        &[
            "profile", "--model", "clem", "--alpha", "0", "--c1", "0.2", "--c2", "0", "--step", "0",
        ],
        &["step"],
    );
}

#[test]
fn lem_grid_json_and_csv() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("dl.csv");
    let base = [
        "lem",
        "--nx",
        "21",
        "--ny",
        "15",
        "--spacing",
        "1",
        "--young",
        "0.05",
        "--length",
        "10",
        "--tension",
        "0.03",
        "--press",
        "10,7",
        "--depth",
        "2",
    ];
    let mut args = base.to_vec();
    args.extend(["--json", "--out", csv.to_str().unwrap()]);
    let free = json(&clem(&args));
    assert_eq!(free["elements"], 315);
    let force = free["force_n"].as_f64().unwrap();
    assert!(
        force > 0.0,
        "pressing in needs a positive force, got {force}"
    );
    assert!(free["volume_change_mm3"].as_f64().unwrap() < 0.0);
    assert_eq!(free["delta_p"].as_f64().unwrap(), 0.0);
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<&str> = text.lines().collect();
    assert_eq!(rows[0], "i,j,x_mm,y_mm,dl_mm");
    assert_eq!(rows.len(), 316);
    let pressed = rows.iter().find(|r| r.starts_with("10,7,")).unwrap();
    assert_eq!(pressed.rsplit(',').next().unwrap(), "-2");

    let mut args = base.to_vec();
    args.extend(["--json", "--incompressible"]);
    let inc = json(&clem(&args));
    assert!(inc["volume_change_mm3"].as_f64().unwrap().abs() < 1e-9);
    assert!(inc["delta_p"].as_f64().unwrap() < 0.0);
    // Keeping the volume makes the tissue stiffer.
    assert!(inc["force_n"].as_f64().unwrap() > force);
}

#[test]
fn lem_mesh_writes_the_dent() {
    let dir = tempfile::tempdir().unwrap();
    let patch = write_patch(dir.path());
    let out = dir.path().join("dented.ply");
    let r = clem(&[
        "lem",
        "--mesh",
        patch.to_str().unwrap(),
        "--young",
        "0.05",
        "--length",
        "10",
        "--tension",
        "0.03",
        "--press-vertex",
        "4",
        "--depth",
        "1.5",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    let v = json(&r);
    assert_eq!(v["elements"], 9);
    let mesh = clem_io::read_mesh(&out).unwrap();
    // The centre vertex (2, 2, 0) with normal +z went 1.5 mm in.
    let c = mesh.positions()[4];
    assert!(
        (c.z + 1.5).abs() < 1e-12 && (c.x - 2.0).abs() < 1e-12,
        "{c}"
    );
    assert_eq!(mesh.triangle_count(), 8);
    // Its neighbours dent less, in the same direction.
    assert!(mesh.positions()[1].z < 0.0 && mesh.positions()[1].z > -1.5);
}

#[test]
fn lem_on_torso() {
    let Some(torso) = shared("meshes/Torso.ply") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t.obj");
    let v = json(&clem(&[
        "lem",
        "--mesh",
        torso.to_str().unwrap(),
        "--young",
        "0.05",
        "--length",
        "10",
        "--tension",
        "0.03",
        "--press-vertex",
        "6000",
        "--depth",
        "3",
        "--incompressible",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(v["elements"], 12015);
    assert!(v["volume_change_mm3"].as_f64().unwrap().abs() < 1e-6);
    assert_eq!(clem_io::read_mesh(&out).unwrap().vertex_count(), 12015);
}

/// [`fails`] for arguments built at run time.
fn fails_owned(args: &[String], needles: &[&str]) {
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    fails(&refs, needles);
}

fn strings(parts: &[&[&str]]) -> Vec<String> {
    parts
        .iter()
        .flat_map(|p| p.iter().map(|s| s.to_string()))
        .collect()
}

#[test]
fn lem_errors() {
    let dir = tempfile::tempdir().unwrap();
    let patch = write_patch(dir.path());
    let p = patch.to_str().unwrap();
    let missing = dir.path().join("nope.obj");
    let missing = missing.to_str().unwrap();
    let out = dir.path().join("o.obj");
    let out = out.to_str().unwrap();
    let mat: &[&str] = &[
        "lem",
        "--young",
        "0.05",
        "--length",
        "10",
        "--tension",
        "0.03",
        "--depth",
        "1",
    ];
    let cases: &[(&[&str], &[&str])] = &[
        (
            &["--nx", "5", "--ny", "5", "--spacing", "1", "--press", "5,0"],
            &["--press 5,0", "outside"],
        ),
        (
            &["--nx", "5", "--ny", "5", "--spacing", "0", "--press", "1,1"],
            &["spacing"],
        ),
        (
            &["--nx", "5", "--ny", "5", "--spacing", "1", "--press", "1"],
            &["I,J"],
        ),
        (
            &["--nx", "5", "--spacing", "1", "--press", "1,1"],
            &["--ny"],
        ),
        (
            &["--mesh", missing, "--press-vertex", "0", "--out", out],
            &["nope.obj"],
        ),
        (
            &["--mesh", p, "--press-vertex", "99", "--out", out],
            &["--press-vertex 99", "9 vertices"],
        ),
        (&["--mesh", p, "--press-vertex", "1"], &["--out"]),
        (
            &["--mesh", p, "--press-vertex", "1", "--out", "x.vtk"],
            &["x.vtk"],
        ),
    ];
    for (extra, needles) in cases {
        fails_owned(&strings(&[mat, extra]), needles);
    }
    fails(
        &[
            "lem",
            "--nx",
            "5",
            "--ny",
            "5",
            "--spacing",
            "1",
            "--press",
            "1,1",
            "--young",
            "-1",
            "--length",
            "10",
            "--tension",
            "0.03",
            "--depth",
            "1",
        ],
        &["-1"],
    );
}

#[test]
fn deform_matches_the_library() {
    let dir = tempfile::tempdir().unwrap();
    let patch = write_patch(dir.path());
    let out = dir.path().join("d.ply");
    let r = clem(&[
        "deform",
        "--mesh",
        patch.to_str().unwrap(),
        "--contact",
        "2,2,0",
        "--tool",
        "2,2,-1",
        "--model",
        "clem",
        "--alpha",
        "0",
        "--c1",
        "0.2",
        "--c2",
        "0",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    let v = json(&r);
    assert_eq!(v["moved"], 9);
    let mesh = clem_io::read_mesh(&out).unwrap();
    let w = |r: f64| (-0.2 * r * r / 2.0 + 0.2 * r).exp();
    let p = mesh.positions();
    assert!((p[4].z + 1.0).abs() < 1e-14);
    assert!((p[1].z + w(2.0)).abs() < 1e-14, "{} vs {}", p[1].z, -w(2.0));
    assert!((p[0].z + w(8f64.sqrt())).abs() < 1e-14);
    assert_eq!(
        mesh.triangles(),
        clem_io::read_mesh(&patch).unwrap().triangles()
    );
}

#[test]
fn deform_errors() {
    let dir = tempfile::tempdir().unwrap();
    let patch = write_patch(dir.path());
    let p = patch.to_str().unwrap();
    let out = dir.path().join("o.obj");
    let o = out.to_str().unwrap();
    let args = |mesh: &str, contact: &str, out: &str| {
        strings(&[
            &[
                "deform",
                "--mesh",
                mesh,
                "--contact",
                contact,
                "--tool",
                "2,2,-1",
                "--out",
                out,
            ],
            &[
                "--model", "clem", "--alpha", "0", "--c1", "0.2", "--c2", "0",
            ],
        ])
    };
    fails_owned(&args(p, "2,2", o), &["X,Y,Z"]);
    fails_owned(&args(p, "2,nan,0", o), &["nan"]);
    fails_owned(
        &args("/no/such/mesh.obj", "2,2,0", o),
        &["/no/such/mesh.obj"],
    );
    // Truncated binary PLY, a mesh with no faces, a non-finite vertex, an empty file.
    let ply = dir.path().join("patch.ply");
    let mesh = clem_io::read_mesh(&patch).unwrap();
    clem_io::write_mesh(&ply, &mesh, clem_io::MeshFormat::PlyBinary).unwrap();
    let bytes = std::fs::read(&ply).unwrap();
    let cut = dir.path().join("cut.ply");
    std::fs::write(&cut, &bytes[..bytes.len() - 20]).unwrap();
    fails_owned(&args(cut.to_str().unwrap(), "2,2,0", o), &["cut.ply"]);
    let faceless = dir.path().join("faceless.obj");
    std::fs::write(&faceless, "v 0 0 0\nv 1 0 0\nv 0 1 0\n").unwrap();
    fails_owned(
        &args(faceless.to_str().unwrap(), "2,2,0", o),
        &["faceless.obj", "no faces"],
    );
    let nan = dir.path().join("nan.obj");
    std::fs::write(&nan, "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    fails_owned(&args(nan.to_str().unwrap(), "2,2,0", o), &["nan.obj"]);
    let empty = dir.path().join("empty.stl");
    std::fs::write(&empty, b"").unwrap();
    fails_owned(&args(empty.to_str().unwrap(), "2,2,0", o), &["empty.stl"]);
    fails_owned(
        &args(p, "2,2,0", "/no/such/dir/out.obj"),
        &["/no/such/dir/out.obj"],
    );
    // Nothing half-written is left behind.
    assert!(!out.exists());
}

#[test]
fn bench_smoke_json_has_every_figure() {
    // The data folder named, as the test finds it: the bench's own search (beside the
    // checkout the binary was built in) misses it when the target folder lies elsewhere.
    let data = shared("").map(|p| p.display().to_string());
    // `--smoke`: every measurement once on the smallest sizes (the full bench is for notes).
    let mut args = vec!["bench", "--smoke", "--json"];
    if let Some(d) = &data {
        args.extend(["--data", d]);
    }
    let v = json(&clem(&args));
    assert_eq!(v["size"], "smoke");
    assert_eq!(v["quick"], true);
    let d = v["deformer"].as_array().unwrap();
    assert_eq!(d.len(), 2);
    for row in d {
        for k in [
            "vertices",
            "indexed_update_us",
            "brute_force_us",
            "speedup",
            "in_range",
        ] {
            assert!(row[k].as_f64().is_some(), "deformer row lacks {k}: {row}");
        }
    }
    let l = v["lem"].as_array().unwrap();
    for row in l {
        for k in [
            "elements",
            "factor_ms",
            "new_contact_ms",
            "cached_contact_ms",
            "refactor_and_solve_ms",
        ] {
            assert!(row[k].as_f64().is_some(), "lem row lacks {k}: {row}");
        }
    }
    let fit = v["fit"].as_object().unwrap();
    for k in ["clem_ms", "continuum_ms"] {
        assert!(
            fit[k].as_f64().is_some_and(|t| t > 0.0),
            "fit lacks {k}: {fit:?}"
        );
    }
    assert_eq!(fit["samples_used"], 1000);
    // The scan figures need the Torso mesh: absent (with the reason) only when it is.
    let scan = v["scan"].as_object().unwrap();
    if shared("meshes/Torso.obj").is_some() {
        assert!(scan["skipped"].is_null(), "{scan:?}");
        for k in ["mesh_ms", "cloud_ms"] {
            assert!(scan[k].as_f64().is_some_and(|t| t > 0.0), "{k}: {scan:?}");
        }
        assert!(scan["mesh_measurements"].as_u64().unwrap() > 1000);
        assert!(scan["cloud_measurements"].as_u64().unwrap() > 1000);
    } else {
        assert!(scan["skipped"].as_str().unwrap().contains("Torso.obj"));
        assert!(scan.get("mesh_ms").is_none(), "{scan:?}");
    }
    let mesh = &v["mesh"];
    if shared("ct/popi-thorax-00").is_some() {
        assert!(
            mesh["parallel_ms"].as_f64().is_some_and(|t| t > 0.0),
            "{mesh}"
        );
        assert!(mesh["triangles"].as_u64().unwrap() > 100_000, "{mesh}");
    } else {
        assert!(mesh["skipped"].as_str().is_some(), "{mesh}");
    }
    let servo = v["servo"].as_array().unwrap();
    assert_eq!(servo.len(), 2);
    for row in servo {
        assert!(row["ticks"].as_u64().unwrap() > 500, "{row}");
    }
    let render = v["render"].as_array().unwrap();
    assert_eq!(render.len(), 2);
    for row in render {
        assert!(
            row["fps"].as_f64().is_some() || row["skipped"].as_str().is_some(),
            "{row}"
        );
    }
    assert_eq!(v["ultrasound"].as_array().unwrap().len(), 2);
    assert!(v["patient"]["median_ms"].as_f64().is_some_and(|t| t > 0.0));
}
