//! `clem fit` from the command line: fits of synthetic profile CSVs and of a synthetic scan pair
//! against the parameters that made them, the JSON keys, the plot and the saved parameter sets
//! (and their use by `clem deform` and `clem profile`); then every refusal, each one line on
//! stderr naming the input and what is wrong, a non-zero exit and no panic.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use common::{clem, fails, json};

use clem_geom::{DVec3, TriMesh};
use clem_io::{MeshFormat, write_mesh};
use clem_model::{ClemProfile, ContinuumProfile, Deformer, Profile};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn f(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("no number '{key}' in {v}"))
}

/// Deterministic noise in [−1, 1) from a 64-bit LCG.
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        2.0 * ((self.0 >> 11) as f64 / (1u64 << 53) as f64) - 1.0
    }
}

const ALPHA: f64 = 0.004;
const C1: f64 = 0.1;
const C2: f64 = 0.0;

/// A measured profile CSV: displacement `−3 mm · w(r)` for r = 0, 0.25, ... 15 mm, plus noise
/// of at most `noise_mm`.
fn write_profile(
    dir: &Path,
    name: &str,
    profile: &dyn Profile,
    noise_mm: f64,
    seed: u64,
) -> PathBuf {
    let mut noise = Noise(seed);
    let mut text = String::from("r_mm,displacement_mm\n");
    for k in 0..=60 {
        let r = 0.25 * k as f64;
        let d = -3.0 * profile.weight(r) + noise_mm * noise.next();
        text += &format!("{r},{d}\n");
    }
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn clem_truth() -> ClemProfile {
    ClemProfile::new(ALPHA, C1, C2, 15.0).unwrap()
}

fn clem_csv(dir: &Path) -> PathBuf {
    write_profile(dir, "needle.csv", &clem_truth(), 0.003, 7)
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Asserts that fitted `key` is within `k` of its standard errors of `truth`.
fn within_errors(fit: &Value, key: &str, truth: f64, k: f64) {
    let value = f(fit, key);
    let se = f(fit, &format!("{key}_std_error"));
    assert!(se > 0.0, "{key}: standard error {se}");
    assert!(
        (value - truth).abs() <= k * se,
        "{key} = {value} ± {se}, truth {truth}"
    );
}

#[test]
fn clem_fit_of_a_synthetic_profile_recovers_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let csv = clem_csv(dir.path());
    let out = json(&clem(&[
        "fit",
        "--profile",
        s(&csv),
        "--model",
        "clem",
        "--json",
    ]));
    // One model has the shape of all: `models` by name and `ranking`.
    assert_eq!(out["ranking"], serde_json::json!(["clem"]));
    let v = &out["models"]["clem"];
    assert_eq!(v["model"], "clem");
    within_errors(v, "alpha", ALPHA, 4.0);
    within_errors(v, "c1", C1, 4.0);
    within_errors(v, "c2", C2, 4.0);
    // The noise is at most 0.003 mm of a 3 mm indentation: 0.001 in normalised units.
    assert!(f(v, "rmse") > 0.0 && f(v, "rmse") < 1e-3, "{v}");
    assert!(f(v, "max_abs_error") >= f(v, "rmse") && f(v, "max_abs_error") < 3e-3);
    assert_eq!(v["samples"], 61);
    assert!(v["jump_at_radius"].as_f64().unwrap() < 1e-3);
}

#[test]
fn all_models_are_ranked() {
    let dir = tempfile::tempdir().unwrap();
    let csv = clem_csv(dir.path());
    let v = json(&clem(&[
        "fit",
        "--profile",
        s(&csv),
        "--model",
        "all",
        "--json",
    ]));
    let models = v["models"].as_object().unwrap();
    assert_eq!(models.len(), 2);
    let clem_fit = &models["clem"];
    assert_eq!(clem_fit["model"], "clem");
    within_errors(clem_fit, "alpha", ALPHA, 4.0);
    let continuum = &models["continuum"];
    assert_eq!(continuum["model"], "continuum");
    for k in ["lambda_mm", "contact_radius_mm", "rmse", "max_abs_error"] {
        assert!(f(continuum, k) > 0.0, "{continuum}");
    }
    let ranking: Vec<&str> = v["ranking"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap())
        .collect();
    // The data are the C-LEM curve: it fits best.
    assert_eq!(ranking, ["clem", "continuum"]);
    assert!(f(clem_fit, "rmse") < f(continuum, "rmse"));
}

#[test]
fn the_plot_is_a_png() {
    let dir = tempfile::tempdir().unwrap();
    let csv = clem_csv(dir.path());
    let png = dir.path().join("out.png");
    let r = clem(&["fit", "--profile", s(&csv), "--plot", s(&png)]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(r.stdout.contains("plot: "), "{}", r.stdout);
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.len() > 1000);
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn saved_sets_accumulate_and_are_used() {
    let dir = tempfile::tempdir().unwrap();
    let needle = clem_csv(dir.path());
    let finger_truth = ContinuumProfile::new(4.0, 2.0, 15.0).unwrap();
    let finger = write_profile(dir.path(), "finger.csv", &finger_truth, 0.002, 11);
    let params = dir.path().join("p.toml");
    for (csv, set) in [(&needle, "needle"), (&finger, "finger")] {
        let r = clem(&[
            "fit",
            "--profile",
            s(csv),
            "--save",
            s(&params),
            "--set",
            set,
            "--indenter",
            set,
        ]);
        assert_eq!(r.code, 0, "{}", r.stderr);
        assert!(
            r.stdout.contains(&format!("saved set '{set}'")),
            "{}",
            r.stdout
        );
    }
    let file = clem_io::read_params(&params).unwrap();
    let names: Vec<&str> = file.sets.keys().map(String::as_str).collect();
    assert_eq!(names, ["finger", "needle"]);
    assert_eq!(file.sets["needle"].model.name(), "clem");
    assert_eq!(file.sets["needle"].indenter, "needle");
    assert_eq!(file.sets["finger"].model.name(), "continuum");
    assert_eq!(file.sets["finger"].indenter, "finger");
    assert_eq!(file.sets["finger"].samples, Some(61));

    // deform with the needle set moves the contact vertex to the tool.
    let mesh = dir.path().join("patch.obj");
    write_mesh(
        &mesh,
        &TriMesh::planar_grid(21, 21, 1.0).unwrap(),
        MeshFormat::Obj,
    )
    .unwrap();
    let out = dir.path().join("dented.ply");
    let v = json(&clem(&[
        "deform",
        "--mesh",
        s(&mesh),
        "--contact",
        "10,10,0",
        "--tool",
        "10,10,-2",
        "--params",
        s(&params),
        "--set",
        "needle",
        "--out",
        s(&out),
        "--json",
    ]));
    assert_eq!(v["vertices"], 441);
    let dented = clem_io::read_mesh(&out).unwrap();
    let centre = dented.positions()[10 * 21 + 10];
    assert!((centre.z + 2.0).abs() < 2e-3, "{centre}");
    // A vertex 5 mm away moved by the fitted weight, close to the truth.
    let side = dented.positions()[10 * 21 + 15];
    assert!(
        (side.z + 2.0 * clem_truth().weight(5.0)).abs() < 0.01,
        "{side} vs {}",
        -2.0 * clem_truth().weight(5.0)
    );

    // profile with the finger set tabulates the continuum fit.
    let v = json(&clem(&[
        "profile",
        "--params",
        s(&params),
        "--set",
        "finger",
        "--json",
    ]));
    assert_eq!(v["model"], "continuum");
    let w = v["weight"].as_array().unwrap();
    assert_eq!(w[0].as_f64().unwrap(), 1.0);
    let w10 = w[20].as_f64().unwrap();
    assert!((w10 - finger_truth.weight(10.0)).abs() < 0.01, "{w10}");

    // Two sets and none chosen: one line listing both.
    fails(
        &["profile", "--params", s(&params)],
        &["p.toml", "`finger`", "`needle`"],
    );
    fails(
        &["profile", "--params", s(&params), "--set", "thumb"],
        &["p.toml", "thumb", "`finger`", "`needle`"],
    );
}

/// The planar patch `planar_grid(nx, nx, h)` moved so that its centre is at `centre`.
fn patch(nx: usize, h: f64, centre: DVec3) -> TriMesh {
    let grid = TriMesh::planar_grid(nx, nx, h).unwrap();
    let half = (nx - 1) as f64 * h / 2.0;
    let shift = centre - DVec3::new(half, half, 0.0);
    let moved = grid.positions().iter().map(|p| *p + shift).collect();
    grid.with_positions(moved).unwrap()
}

/// `mesh` pressed by eq. 17 at `contact` with `profile`, the tool 4 mm below the contact.
fn pressed(mesh: &TriMesh, contact: DVec3, profile: ClemProfile) -> TriMesh {
    let mut deformer = Deformer::new(mesh.positions(), profile).unwrap();
    deformer.apply(contact, contact - 4.0 * DVec3::Z);
    mesh.with_positions(deformer.positions().to_vec()).unwrap()
}

fn write_xyz(path: &Path, points: &[DVec3]) {
    let mut text = String::from("# x y z, mm\n");
    for p in points {
        text += &format!("{} {} {}\n", p.x, p.y, p.z);
    }
    std::fs::write(path, text).unwrap();
}

const CONTACT: DVec3 = DVec3::new(12.0, -7.0, 30.0);

#[test]
fn scan_pair_fit_recovers_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let truth = clem_truth();
    let rest = dir.path().join("rest.ply");
    write_mesh(&rest, &patch(81, 0.5, CONTACT), MeshFormat::PlyBinary).unwrap();
    // The pressed scan: a finer grid, offset from the rest one, as a mesh and as a cloud.
    let fine = patch(101, 0.4, CONTACT + DVec3::new(0.13, -0.07, 0.0));
    let fine_pressed = pressed(&fine, CONTACT, truth);
    let pressed_mesh = dir.path().join("pressed.obj");
    write_mesh(&pressed_mesh, &fine_pressed, MeshFormat::Obj).unwrap();
    let pressed_cloud = dir.path().join("pressed.xyz");
    write_xyz(&pressed_cloud, fine_pressed.positions());
    let contact = format!("{},{},{}", CONTACT.x, CONTACT.y, CONTACT.z);
    // The dent has a cone point at the contact (w'(0) = C1 = 0.1/mm, a slope of 0.4 at 4 mm),
    // so the piecewise linear (or locally fitted) pressed scan, whose nearest points are
    // 0.15–0.35 mm from the contact, lies about C1 × 0.2 mm = 2 % of the indentation deeper
    // there than eq. 17 at r = 0. Normalising by that contact displacement scales the whole
    // measured weight by about 1/1.02: C2 = ln w(0) takes it up (about −0.02), while α and
    // C1, the shape, stay within their standard errors.
    for (pressed, tolerance) in [(&pressed_mesh, 0.025), (&pressed_cloud, 0.03)] {
        let out = json(&clem(&[
            "fit",
            "--rest",
            s(&rest),
            "--pressed",
            s(pressed),
            "--contact",
            &contact,
            "--radial",
            "--model",
            "clem",
            "--json",
        ]));
        println!("{}: {out}", pressed.display());
        let v = &out["models"]["clem"];
        assert_eq!(v["model"], "clem");
        let scan = &out["scan"];
        assert!(scan["used"].as_u64().unwrap() > 2000, "{scan}");
        assert!(scan["summary"].as_str().unwrap().contains("radial bins"));
        assert_eq!(v["samples"], 31, "bins at r = 0, 0.5, ... 15 mm");
        within_errors(v, "alpha", ALPHA, 3.0);
        within_errors(v, "c1", C1, 3.0);
        assert!((f(v, "alpha") - ALPHA).abs() < 0.2 * ALPHA, "{v}");
        assert!((f(v, "c1") - C1).abs() < 0.03 * C1, "{v}");
        assert!(f(v, "c2") < 0.0 && f(v, "c2") > -0.035, "{v}");
        assert!(f(v, "rmse") < 0.01, "{v}");
        let fitted = ClemProfile::new(f(v, "alpha"), f(v, "c1"), f(v, "c2"), 15.0).unwrap();
        let w0 = fitted.weight(0.0);
        for k in 0..=30 {
            let r = 0.5 * k as f64;
            let (w, want) = (fitted.weight(r), truth.weight(r));
            assert!(
                (w - want).abs() < tolerance,
                "{pressed:?}: w({r}) = {w}, truth {want}"
            );
            // The shape, with the contact's scale taken out, is closer still.
            assert!(
                (w / w0 - want).abs() < 0.01,
                "{pressed:?}: w({r})/w(0) = {}, truth {want}",
                w / w0
            );
        }
    }
}

#[test]
fn profile_csv_refusals_name_the_file_and_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let header = "r_mm,displacement_mm\n";
    let cases: &[(&str, String, &[&str])] = &[
        (
            "empty.csv",
            String::new(),
            &["empty.csv", "empty", "r_mm,displacement_mm"],
        ),
        (
            "header_only.csv",
            header.into(),
            &["header_only.csv", "0 samples", "two rows"],
        ),
        (
            "one_row.csv",
            format!("{header}0,-3\n"),
            &["one_row.csv", "1 sample;", "two rows"],
        ),
        (
            "nan.csv",
            format!("{header}0,-3\n0.5,-2.5\n1,NaN\n1.5,-1\n"),
            &[
                "nan.csv",
                "line 4",
                "displacement_mm 'NaN'",
                "not a finite number",
            ],
        ),
        (
            "column.csv",
            "r_mm,disp_mm\n0,-3\n1,-2\n".into(),
            &["column.csv", "no column 'displacement_mm'"],
        ),
        (
            "negative.csv",
            format!("{header}0,-3\n-0.5,-2\n1,-1\n"),
            &["negative.csv", "line 3", "r_mm -0.5 is negative"],
        ),
        (
            "zeros.csv",
            format!("{header}0,0\n1,0\n2,0\n3,0\n4,0\n"),
            &["zeros.csv", "every displacement is zero"],
        ),
        (
            "zero_at_contact.csv",
            format!("{header}0,0\n1,-2\n2,-1\n3,-0.5\n"),
            &[
                "zero_at_contact.csv",
                "displacement at the contact",
                "is zero",
            ],
        ),
        (
            "two_rows.csv",
            format!("{header}0,-3\n1,-2\n"),
            &["two_rows.csv", "2 samples", "at least 4"],
        ),
    ];
    for (name, text, needles) in cases {
        let p = write(d, name, text);
        let line = fails(&["fit", "--profile", s(&p)], needles);
        println!("{line}");
    }
    // A description given with --source does not hide the file.
    let zeros = d.join("zeros.csv");
    fails(
        &["fit", "--profile", s(&zeros), "--source", "lab bench 3"],
        &["zeros.csv", "every displacement is zero"],
    );
    println!(
        "{}",
        fails(
            &["fit", "--profile", s(&d.join("missing.csv"))],
            &["missing.csv", "No such file"],
        )
    );
}

#[test]
fn output_refusals_name_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let csv = clem_csv(dir.path());
    let svg = dir.path().join("fit.svg");
    println!(
        "{}",
        fails(
            &["fit", "--profile", s(&csv), "--plot", s(&svg)],
            &["fit.svg", ".png"],
        )
    );
    assert!(!svg.exists());
    let nowhere = dir.path().join("no/such/folder/p.toml");
    println!(
        "{}",
        fails(
            &["fit", "--profile", s(&csv), "--save", s(&nowhere)],
            &["p.toml", "no/such/folder", "does not exist"],
        )
    );
    assert!(!dir.path().join("no").exists());
}

#[test]
fn scan_refusals_name_the_scans_and_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mesh = patch(41, 0.5, CONTACT);
    let rest = d.join("rest.obj");
    write_mesh(&rest, &mesh, MeshFormat::Obj).unwrap();
    let same = d.join("same.obj");
    write_mesh(&same, &mesh, MeshFormat::Obj).unwrap();
    let far_mesh = mesh
        .with_positions(
            mesh.positions()
                .iter()
                .map(|p| *p + DVec3::new(1000.0, 0.0, 0.0))
                .collect(),
        )
        .unwrap();
    let far = d.join("far.obj");
    write_mesh(&far, &far_mesh, MeshFormat::Obj).unwrap();
    let contact = format!("{},{},{}", CONTACT.x, CONTACT.y, CONTACT.z);
    let above = format!("{},{},{}", CONTACT.x, CONTACT.y, CONTACT.z + 50.0);
    let scans = |pressed: &Path, contact: &str| {
        [
            "fit",
            "--rest",
            s(&rest),
            "--pressed",
            s(pressed),
            "--contact",
            contact,
            "--radial",
        ]
        .map(str::to_string)
        .to_vec()
    };
    let run = |args: Vec<String>, needles: &[&str]| {
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        println!("{}", fails(&refs, needles));
    };
    run(
        scans(&far, &contact),
        &["rest.obj", "far.obj", "do not overlap"],
    );
    run(
        scans(&same, &above),
        &["rest.obj", "contact point is 50.00 mm from the rest scan"],
    );
    run(
        scans(&same, &contact),
        &["rest.obj", "same.obj", "all-zero displacement"],
    );
    run(
        scans(&d.join("nope.ply"), &contact),
        &["nope.ply", "No such file"],
    );
    let mut missing_rest = scans(&same, &contact);
    missing_rest[2] = s(&d.join("gone.obj")).to_string();
    run(missing_rest, &["gone.obj", "No such file"]);
    run(
        ["fit", "--rest", s(&rest), "--contact", &contact, "--radial"]
            .map(str::to_string)
            .to_vec(),
        &["--pressed"],
    );
    run(
        [
            "fit",
            "--rest",
            s(&rest),
            "--pressed",
            s(&same),
            "--contact",
            &contact,
        ]
        .map(str::to_string)
        .to_vec(),
        &["--direction", "--radial"],
    );
    run(
        [
            "fit",
            "--rest",
            s(&rest),
            "--pressed",
            s(&same),
            "--contact",
            "1,2",
        ]
        .map(str::to_string)
        .to_vec(),
        &["--contact", "X,Y,Z"],
    );
}
