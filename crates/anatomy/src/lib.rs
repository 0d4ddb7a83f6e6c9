//! CT to tissues for clem, and the scenes the simulator loads.
//!
//! - [`marching_cubes()`]: a parallel, topologically consistent marching cubes on a
//!   [`Volume`](clem_geom::Volume) that yields an indexed [`TriMesh`](clem_geom::TriMesh) in
//!   world coordinates (patient LPS, mm); [`taubin_smooth`] (smoothing without shrinkage) and
//!   [`decimate()`] (meshopt) to a target size.
//! - Tissues: [`body_mask`] (whose surface is the skin), [`components()`], and the masks of
//!   segmentation: bone by hysteresis, lung as air inside the body, the opening that detaches
//!   the scanner table, and [`mask_surface`].
//! - [`scene_from_ct`] (a CT and optional label masks to a scene) and [`phantom_scene`];
//!   [`phantom::thorax_phantom`], the built-in synthetic CT with its label map and landmarks, and
//!   [`builtin_scene`], its scene; [`patient::generate_patient`], a different chest per
//!   seed from published anatomy, and [`patient_scene`], its scene.
//!
//! The scenes it builds are `clem-scene`'s [`Scene`](clem_scene::Scene); this crate reads and
//! writes no files (scene folders are `clem-io`'s, the built-in scene's cache the front end's).
//!
//! # Examples
//!
//! A CT to a scene: a ball of bone (1000 HU) in a ball of soft tissue (40 HU) in air, on
//! 2 mm voxels, gives a skin round the soft tissue and a bone round the bright ball.
//!
//! ```
//! use clem_anatomy::{SceneOptions, scene_from_ct};
//! use clem_geom::{DVec3, Volume};
//! use clem_scene::TissueRole;
//!
//! let n = 40;
//! let centre = DVec3::splat(39.0);
//! let hu: Vec<f32> = (0..n * n * n)
//!     .map(|v| {
//!         let (i, j, k) = (v % n, v / n % n, v / (n * n));
//!         let p = DVec3::new(i as f64, j as f64, k as f64) * 2.0;
//!         match p.distance(centre) {
//!             r if r < 12.0 => 1000.0,
//!             r if r < 32.0 => 40.0,
//!             _ => -1000.0,
//!         }
//!     })
//!     .collect();
//! let ct = Volume::new([n; 3], [2.0; 3], DVec3::ZERO, hu)?;
//! let (scene, report) = scene_from_ct("ball", &ct, &[], &SceneOptions::default(), &mut |_| ())?;
//! assert!(scene.tissue(TissueRole::Skin).is_some());
//! let bone = scene.tissue(TissueRole::Bone).expect("a bone");
//! let (lo, hi) = bone.mesh.bounds().expect("a bone surface");
//! assert!((lo - (centre - 12.0)).abs().max_element() < 2.0, "{lo}");
//! assert!((hi - (centre + 12.0)).abs().max_element() < 2.0, "{hi}");
//! assert_eq!((report.bone_components, report.lung_components), (1, 0));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! A patient: the same seed gives the same chest, and its vein lies as deep as the published
//! distribution [`patient`] draws from (20 ± 6 mm, Roger et al. 2017) allows: here within two
//! standard deviations.
//!
//! ```
//! use clem_anatomy::patient::{PatientOptions, generate_patient};
//!
//! let options = PatientOptions { seed: 7, ..PatientOptions::default() };
//! let patient = generate_patient(&options)?;
//! let depth = patient.measurements.vein_depth_mm;
//! assert!((20.0 - 2.0 * 6.0..=20.0 + 2.0 * 6.0).contains(&depth), "{depth} mm");
//! assert_eq!(generate_patient(&options)?.measurements, patient.measurements);
//! # Ok::<(), clem_anatomy::AnatomyError>(())
//! ```

#[cfg(feature = "bench")]
pub mod bench;
mod builtin;
mod components;
pub mod ct_vessels;
mod decimate;
mod error;
mod marching_cubes;
pub mod patient;
pub mod phantom;
mod rng;
mod scene_build;
mod segment;
mod smooth;

pub use builtin::{
    BUILTIN_SURFACE, PATIENT_SCENE_VERSION, PATIENT_VOXEL_MM, PHANTOM_SCENE_VERSION, builtin_scene,
};
pub use components::{body_mask, components};
pub use decimate::{DECIMATE_MAX_RELATIVE_ERROR, decimate, decimate_within};
pub use error::AnatomyError;
pub use marching_cubes::marching_cubes;
pub use scene_build::{
    CLAVICLE_SEARCH_MM, LabelMap, SceneOptions, SceneReport, clavicle_point_from_bone,
    patient_scene, phantom_scene, scene_from_ct,
};
pub use segment::{SurfaceOptions, mask_surface};
pub use smooth::{TAUBIN_LAMBDA, TAUBIN_MU, taubin_smooth};
