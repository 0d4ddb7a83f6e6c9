//! The built-in scenes' recipes: the default phantom's scene ([`builtin_scene`]) and the
//! surface options and voxel size the built-in and generated-patient scenes are meshed with,
//! with the versions a cache of them is keyed by. Where such a cache lives and how it is read
//! and written is the front end's concern (clem-app), not this crate's.

use crate::phantom::{PhantomOptions, thorax_phantom};
use crate::segment::SurfaceOptions;
use crate::{AnatomyError, phantom_scene};
use clem_scene::Scene;

/// Bumped whenever the phantom or its scene pipeline changes, so a stale cache is rebuilt.
pub const PHANTOM_SCENE_VERSION: u32 = 5;

/// Bumped whenever the patient generator or its scene pipeline changes, so a stale cache is
/// rebuilt.
pub const PATIENT_SCENE_VERSION: u32 = 2;

/// The voxel size a patient's scene is meshed at, mm.
pub const PATIENT_VOXEL_MM: f64 = 1.0;

/// The surface options of the built-in scene: 10 Taubin iterations, at most 150 000
/// triangles per tissue.
pub const BUILTIN_SURFACE: SurfaceOptions = SurfaceOptions {
    smooth_iterations: 10,
    target_triangles: Some(150_000),
};

/// The built-in scene, built (a few seconds): the default phantom (1 mm voxels, no noise)
/// through [`phantom_scene`] with [`BUILTIN_SURFACE`]. Its landmarks are
/// [`phantom_landmarks`](crate::phantom::phantom_landmarks), by which a cached copy can be
/// told from an older phantom's.
pub fn builtin_scene() -> Result<Scene, AnatomyError> {
    let phantom = thorax_phantom(&PhantomOptions {
        noise_hu: 0.0,
        ..PhantomOptions::default()
    })?;
    phantom_scene(&phantom, &BUILTIN_SURFACE)
}
