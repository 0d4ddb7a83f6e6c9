//! `clem phantom` from the command line: the CT and label files it writes read back through
//! `clem_io::read_nifti` with the geometry it reports, the labels agree with the CT, the JSON
//! keys are there, and bad options are one line on stderr with a non-zero exit.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use common::clem;

use clem_io::read_nifti;
use serde_json::Value;

#[test]
fn writes_ct_and_labels_that_read_back_with_the_reported_geometry() {
    let dir = tempfile::tempdir().unwrap();
    let ct_path = dir.path().join("ct.nii.gz");
    let labels_path = dir.path().join("labels.nii");
    let run = clem(&[
        "phantom",
        "--out",
        ct_path.to_str().unwrap(),
        "--labels",
        labels_path.to_str().unwrap(),
        "--voxel",
        "2",
        "--json",
    ]);
    assert_eq!(run.code, 0, "{}", run.stderr);
    let json: Value = serde_json::from_str(run.stdout.trim()).unwrap();
    let dims: Vec<usize> = json["dims"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    assert_eq!(dims, [80, 60, 70]);
    let spacing: Vec<f64> = json["spacing_mm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(spacing, [2.0; 3]);
    for name in [
        "insertion_site",
        "vein_target",
        "artery_target",
        "pleura_target",
        "sternal_notch",
    ] {
        assert_eq!(
            json["landmarks"][name].as_array().unwrap().len(),
            3,
            "{name}"
        );
    }
    assert_eq!(json["label_values"]["subclavian_vein"], 6);

    let ct = read_nifti(&ct_path).unwrap();
    let labels = read_nifti(&labels_path).unwrap();
    assert_eq!(ct.dims(), [80, 60, 70]);
    assert_eq!(ct.spacing_mm(), [2.0; 3]);
    let origin = json["origin_mm"].as_array().unwrap();
    for (c, o) in origin.iter().enumerate() {
        assert!((ct.origin_mm()[c] - o.as_f64().unwrap()).abs() < 1e-4);
        assert!((labels.origin_mm()[c] - ct.origin_mm()[c]).abs() < 1e-9);
        assert!((ct.direction().col(c) - clem_geom::DMat3::IDENTITY.col(c)).length() < 1e-6);
    }
    assert_eq!(labels.dims(), ct.dims());
    // The vein (label 6) is contrast-bright, the lung (label 8) is air-dark.
    for (&l, &hu) in labels.data().iter().zip(ct.data()) {
        match l as u8 {
            6 => assert!((120.0..=200.0).contains(&hu), "vein at {hu}"),
            8 => assert!((-900.0..=-800.0).contains(&hu), "lung at {hu}"),
            0 => assert!(hu < -900.0, "air at {hu}"),
            _ => {}
        }
    }
    // The vein target lies in the vein.
    let t = &json["landmarks"]["vein_target"];
    let p = clem_geom::DVec3::new(
        t[0].as_f64().unwrap(),
        t[1].as_f64().unwrap(),
        t[2].as_f64().unwrap(),
    );
    let g = labels.world_to_index(p).round();
    let l = *labels
        .get(g.x as usize, g.y as usize, g.z as usize)
        .unwrap();
    assert_eq!(l, 6.0);
}

#[test]
fn human_output_and_refusals() {
    let dir = tempfile::tempdir().unwrap();
    let ct_path = dir.path().join("ct.nii");
    let run = clem(&[
        "phantom",
        "--out",
        ct_path.to_str().unwrap(),
        "--voxel",
        "3",
    ]);
    assert_eq!(run.code, 0, "{}", run.stderr);
    assert!(run.stdout.contains("insertion_site"), "{}", run.stdout);
    assert!(ct_path.is_file());

    for (args, needle) in [
        (vec!["--voxel", "0"], "voxel"),
        (vec!["--noise", "-5"], "noise"),
        (vec!["--out", "/no/such/folder/ct.nii"], "does not exist"),
    ] {
        let mut all = vec!["phantom"];
        if !args.contains(&"--out") {
            all.extend(["--out", ct_path.to_str().unwrap()]);
        }
        all.extend(args.iter());
        let run = clem(&all);
        assert_ne!(run.code, 0, "{all:?}");
        assert_eq!(run.stderr.trim().lines().count(), 1, "{}", run.stderr);
        assert!(run.stderr.contains(needle), "{all:?}: {}", run.stderr);
    }
    let run = clem(&[
        "phantom",
        "--out",
        dir.path().join("ct.img").to_str().unwrap(),
    ]);
    assert_ne!(run.code, 0);
    assert!(run.stderr.contains(".nii"), "{}", run.stderr);
}
