//! CT to tissues for clem, and the scenes the simulator loads.
//!
//! - [`marching_cubes()`]: a parallel, topologically consistent marching cubes on a
//!   [`Volume`](clem_geom::Volume) that yields an indexed [`TriMesh`](clem_geom::TriMesh) in
//!   world coordinates (patient LPS, mm); [`taubin_smooth`] (smoothing without shrinkage) and
//!   [`decimate()`] (meshopt) to a target size.
//! - Tissues: [`body_mask`] (whose surface is the skin), [`components()`], and the masks of
//!   [`segment`]: bone by hysteresis, lung as air inside the body, the opening that detaches
//!   the scanner table, and [`mask_surface`].
//! - [`scene_from_ct`] (a CT and optional label masks to a scene) and [`phantom_scene`];
//!   [`thorax_phantom`], the built-in synthetic CT with its label map and landmarks, and
//!   [`builtin_scene`], its scene; [`generate_patient`], a different chest per seed from
//!   published anatomy ([`patient`]), and [`patient_scene`], its scene.
//!
//! The scenes it builds are `clem-scene`'s [`Scene`](clem_scene::Scene); this crate reads and
//! writes no files (scene folders are `clem-io`'s, the built-in scene's cache the front end's).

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
pub mod segment;
mod smooth;

pub use builtin::{
    BUILTIN_SURFACE, PATIENT_SCENE_VERSION, PATIENT_VOXEL_MM, PHANTOM_SCENE_VERSION, builtin_scene,
};
pub use components::{body_mask, components};
pub use decimate::{DECIMATE_MAX_RELATIVE_ERROR, decimate, decimate_within};
pub use error::AnatomyError;
pub use marching_cubes::marching_cubes;
pub use patient::{Measurements, Patient, PatientOptions, PatientParams, Side, generate_patient};
pub use phantom::{Phantom, PhantomOptions, thorax_phantom};
pub use scene_build::{
    CLAVICLE_SEARCH_MM, LabelMap, SceneOptions, SceneReport, clavicle_point_from_bone,
    patient_scene, phantom_scene, scene_from_ct,
};
pub use segment::{SurfaceOptions, mask_surface};
pub use smooth::{TAUBIN_LAMBDA, TAUBIN_MU, taubin_smooth};
