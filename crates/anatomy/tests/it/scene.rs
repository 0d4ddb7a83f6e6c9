//! Scenes: the phantom's (every role and landmark, landmarks where their names say), and
//! scenes from the real CTs in `../shared/data`. (Scene folders are clem-io's tests, the
//! built-in scene's cache clem-app's.)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use crate::common;

use clem_anatomy::phantom::LABEL_ARTERY;
use clem_anatomy::phantom::{PhantomOptions, thorax_phantom};
use clem_anatomy::{BUILTIN_SURFACE, LabelMap, SceneOptions, phantom_scene, scene_from_ct};
use clem_geom::{DVec3, RayCaster, Volume};
use clem_scene::{TissueRole, landmark};
use clem_testdata::shared;

#[test]
fn phantom_scene_has_every_role_and_landmark_in_place() {
    let phantom = thorax_phantom(&PhantomOptions::default()).unwrap();
    let scene = phantom_scene(&phantom, &BUILTIN_SURFACE).unwrap();
    for role in TissueRole::ALL {
        assert!(scene.tissue(role).is_some(), "no {role:?}");
    }
    for name in landmark::ALL {
        assert!(scene.landmark(name).is_some(), "no {name}");
    }
    let caster = |role| RayCaster::new(&scene.tissue(role).unwrap().mesh).unwrap();
    let at = |name| scene.landmark(name).unwrap();
    assert!(caster(TissueRole::Vein).contains(at(landmark::VEIN_TARGET)));
    assert!(caster(TissueRole::Artery).contains(at(landmark::ARTERY_TARGET)));
    assert!(!caster(TissueRole::Vein).contains(at(landmark::ARTERY_TARGET)));
    let skin = caster(TissueRole::Skin);
    for name in [
        landmark::INSERTION_SITE,
        landmark::STERNAL_NOTCH,
        landmark::CLAVICLE_POINT,
    ] {
        let d = skin.nearest_point(at(name), 10.0).unwrap().distance_mm;
        assert!(d < 1.0, "{name} is {d} mm off the skin");
    }
    // The pleura target lies in the 1.5 mm pleural layer over the lung.
    let lung = caster(TissueRole::Lung);
    let d = lung
        .nearest_point(at(landmark::PLEURA_TARGET), 10.0)
        .unwrap()
        .distance_mm;
    assert!(d < 2.0, "pleura target {d} mm from the lung");
    // The vessel meshes enclose what the labels say: the artery's mesh contains its voxels.
    let labels = &phantom.labels;
    let [nx, ny, _] = labels.dims();
    let artery = caster(TissueRole::Artery);
    let (mut inside, mut total) = (0, 0);
    for (v, _) in labels
        .data()
        .iter()
        .enumerate()
        .filter(|&(_, &l)| l == LABEL_ARTERY)
        .step_by(37)
    {
        let p = labels.index_to_world(
            (v % nx) as f64,
            ((v / nx) % ny) as f64,
            (v / (nx * ny)) as f64,
        );
        total += 1;
        inside += usize::from(artery.contains(p));
    }
    assert!(
        inside * 100 >= total * 95,
        "{inside} of {total} artery voxels inside its mesh"
    );
}

/// Mean HU of `ct` at world point `p` (nearest voxel), if inside.
fn hu_at(ct: &Volume<f32>, p: DVec3) -> Option<f32> {
    let q = ct.world_to_index(p).round();
    let [nx, ny, nz] = ct.dims();
    (q.min_element() >= 0.0 && q.x < nx as f64 && q.y < ny as f64 && q.z < nz as f64)
        .then(|| ct.get(q.x as usize, q.y as usize, q.z as usize).copied())
        .flatten()
}

#[test]
fn contrast_ct_artery_mask_lies_in_the_bright_vessel() {
    let Some(dir) = shared("ct/chest-contrast-crop") else {
        return;
    };
    let ct = clem_io::read_nifti(dir.join("ct.nii.gz")).unwrap();
    let mask = clem_io::read_nifti(dir.join("subclavian_artery_left.nii.gz")).unwrap();
    let labels = [LabelMap {
        name: "subclavian_artery_left".to_owned(),
        role: None,
        values: mask,
        names: Default::default(),
    }];
    let (scene, report) =
        scene_from_ct("crop", &ct, &labels, &SceneOptions::default(), &mut |_| ()).unwrap();
    let artery = scene.tissue(TissueRole::Artery).expect("artery tissue");
    assert_eq!(artery.name, "subclavian_artery_left");
    assert!(scene.tissue(TissueRole::Skin).is_some());
    assert!(report.bone_components >= 1, "{report:?}");
    // Inside the mesh, 1 mm in from each vertex, the CT is bright (contrast, > 150 HU) for
    // most vertices; the artery target (deepest point of the mask) is brighter still.
    let normals = artery.mesh.vertex_normals();
    let mut bright = 0;
    for (p, n) in artery.mesh.positions().iter().zip(&normals) {
        if hu_at(&ct, *p - *n * 1.0).is_some_and(|hu| hu > 150.0) {
            bright += 1;
        }
    }
    let total = artery.mesh.vertex_count();
    assert!(
        bright * 10 >= total * 7,
        "{bright} of {total} vertices bright inside"
    );
    let target = scene.landmark(landmark::ARTERY_TARGET).unwrap();
    assert!(hu_at(&ct, target).unwrap() > 200.0);
    assert!(RayCaster::new(&artery.mesh).unwrap().contains(target));
}

#[test]
fn popi_scene_has_skin_bone_and_lung() {
    let Some(ct) = common::popi() else {
        return;
    };
    let (scene, report) =
        scene_from_ct("popi", ct, &[], &SceneOptions::default(), &mut |_| ()).unwrap();
    for role in [TissueRole::Skin, TissueRole::Bone, TissueRole::Lung] {
        let t = scene.tissue(role).unwrap_or_else(|| panic!("no {role:?}"));
        assert!(t.mesh.triangle_count() > 1000, "{role:?}");
        assert!(t.mesh.triangle_count() <= 400_000, "{role:?}");
    }
    // Two lungs (and perhaps the airways); ribs, sternum, spine and more are bone.
    assert!(report.lung_components >= 1, "{report:?}");
    assert!(report.bone_components >= 3, "{report:?}");
    // The lung lies inside the skin.
    let skin = RayCaster::new(&scene.tissue(TissueRole::Skin).unwrap().mesh).unwrap();
    let lung = &scene.tissue(TissueRole::Lung).unwrap().mesh;
    let (lo, hi) = lung.bounds().unwrap();
    assert!(skin.contains((lo + hi) / 2.0));
    assert!(scene.landmark(landmark::PLEURA_TARGET).is_some());
}

#[test]
fn scene_from_ct_finds_the_clavicle_point_over_the_bone_near_the_insertion_site() {
    let phantom = thorax_phantom(&PhantomOptions {
        voxel_mm: 2.0,
        ..PhantomOptions::default()
    })
    .unwrap();
    let insertion = phantom.landmark(landmark::INSERTION_SITE).unwrap();
    let options = SceneOptions {
        landmarks: vec![(landmark::INSERTION_SITE.to_owned(), insertion)],
        ..SceneOptions::default()
    };
    let (scene, report) =
        scene_from_ct("phantom-ct", &phantom.ct, &[], &options, &mut |_| ()).unwrap();
    assert_eq!(scene.landmark(landmark::INSERTION_SITE), Some(insertion));
    let found = scene
        .landmark(landmark::CLAVICLE_POINT)
        .unwrap_or_else(|| panic!("no clavicle point: {report:?}"));
    // Within two voxels of the phantom's analytic clavicle point, on the skin.
    let truth = phantom.landmark(landmark::CLAVICLE_POINT).unwrap();
    assert!(found.distance(truth) < 4.0, "{found} vs {truth}");
    let skin = RayCaster::new(&scene.tissue(TissueRole::Skin).unwrap().mesh).unwrap();
    let d = skin.nearest_point(found, 10.0).unwrap().distance_mm;
    assert!(d < 2.0, "{d} mm off the skin");
    // Without an insertion site there is nothing to be near: a note, no landmark.
    let (scene, report) = scene_from_ct(
        "phantom-ct",
        &phantom.ct,
        &[],
        &SceneOptions::default(),
        &mut |_| (),
    )
    .unwrap();
    assert!(scene.landmark(landmark::CLAVICLE_POINT).is_none());
    assert!(
        report.notes.iter().any(|n| n.contains("clavicle_point")),
        "{report:?}"
    );
    // An insertion site far from any bone (below the box's ribs, 60 mm lateral of the body):
    // refused, not guessed.
    let options = SceneOptions {
        landmarks: vec![(
            landmark::INSERTION_SITE.to_owned(),
            DVec3::new(-150.0, -10.0, -95.0),
        )],
        ..SceneOptions::default()
    };
    let (scene, _) = scene_from_ct("phantom-ct", &phantom.ct, &[], &options, &mut |_| ()).unwrap();
    assert!(scene.landmark(landmark::CLAVICLE_POINT).is_none());
}
