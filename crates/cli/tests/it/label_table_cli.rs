//! The phantom's label map round trip: `clem phantom --labels L` writes the names of its values
//! beside the map (ITK-SNAP), and `clem mesh --ct P --scene D --labels L` reads them, so every
//! label becomes a tissue with the role its name says.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use common::clem;

#[test]
fn phantom_labels_round_trip_through_clem_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let ct = dir.path().join("phantom.nii.gz");
    let labels = dir.path().join("labels.nii.gz");
    let (ct_s, labels_s) = (ct.to_str().unwrap(), labels.to_str().unwrap());
    let r = clem(&[
        "phantom", "--out", ct_s, "--labels", labels_s, "--voxel", "2",
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let table = std::fs::read_to_string(dir.path().join("labels.txt")).unwrap();
    assert!(table.contains("ITK-SnAP Label Description File"), "{table}");
    assert!(table.contains("\"subclavian_vein\""), "{table}");
    let scene = dir.path().join("scene");
    let r = clem(&[
        "mesh",
        "--ct",
        ct_s,
        "--scene",
        scene.to_str().unwrap(),
        "--labels",
        labels_s,
        "--max-triangles",
        "20000",
        "--json",
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let json: serde_json::Value = serde_json::from_str(r.stdout.trim()).unwrap();
    let tissues = json["tissues"].as_array().unwrap();
    let role_of = |name: &str| {
        tissues
            .iter()
            .find(|t| t["name"] == name)
            .unwrap_or_else(|| panic!("no tissue {name}: {tissues:?}"))["role"]
            .as_str()
            .unwrap()
            .to_owned()
    };
    for (name, role) in [
        ("subclavian_vein", "vein"),
        ("subclavian_artery", "artery"),
        ("clavicle", "bone"),
        ("first_rib", "bone"),
        ("lung", "lung"),
        ("fat", "fat"),
    ] {
        assert_eq!(role_of(name), role, "{name}");
    }
}
