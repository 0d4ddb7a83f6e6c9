//! Geometry for clem: triangle meshes, their normals, vertex areas and adjacency, and a
//! spatial grid that answers "every vertex within R of a point" in time proportional to the
//! answer, and ray casts and nearest-point queries against a mesh (a BVH from parry3d).
//!
//! It also holds [`Volume`], a regular grid of samples (CT, label maps) placed in the patient
//! frame.
//!
//! Units: positions are in millimetres, areas in mm². No file IO lives here (see `clem-io`).

mod error;
mod grid_index;
mod mesh;
mod ray;
pub mod timing;
mod volume;

pub use error::GeomError;
pub use glam::{DMat3, DVec3};
pub use grid_index::SpatialGrid;
pub use mesh::{Adjacency, TriMesh};
pub use ray::{CROSSING_EPS_MM, RayCaster, RayHit, SurfacePoint};
pub use volume::{Volume, VolumeError};
