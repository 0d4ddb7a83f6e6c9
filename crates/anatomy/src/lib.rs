//! CT to tissues for clem. For now: [`marching_cubes`], a parallel, topologically consistent
//! marching cubes on a [`Volume`](clem_geom::Volume) that yields an indexed [`TriMesh`]
//! (`clem_geom::TriMesh`) in world coordinates (patient frame, mm); and [`thorax_phantom`], the
//! built-in synthetic CT of the right upper chest with its label map and landmarks
//! ([`phantom`]); [`taubin_smooth`], smoothing without shrinkage; [`components`] and [`body_mask`], whose surface
//! is the skin.

mod components;
mod error;
mod marching_cubes;
pub mod phantom;
mod smooth;

pub use components::{body_mask, components};
pub use error::AnatomyError;
pub use marching_cubes::marching_cubes;
pub use phantom::{Phantom, PhantomOptions, thorax_phantom};
pub use smooth::{TAUBIN_LAMBDA, TAUBIN_MU, taubin_smooth};
