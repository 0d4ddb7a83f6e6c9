//! Geometry for clem: triangle meshes, their normals, vertex areas and adjacency, and a
//! spatial grid that answers "every vertex within R of a point" in time proportional to the
//! answer, and ray casts and nearest-point queries against a mesh (a BVH from parry3d).
//!
//! It also holds [`Volume`], a regular grid of samples (CT, label maps) placed in the patient
//! frame.
//!
//! Units: positions are in millimetres, areas in mm². No file IO lives here (see `clem-io`).
//!
//! # Example
//!
//! A closed box of tissue, a needle's ray cast into it, and the vertices near a contact:
//!
//! ```
//! use clem_geom::{DVec3, RayCaster, SpatialGrid, TriMesh};
//!
//! let block = TriMesh::closed_box(DVec3::ZERO, DVec3::splat(100.0))?;
//! let caster = RayCaster::new(&block)?;
//! // From 10 mm in front of the y = 0 face, straight in.
//! let hit = caster.cast(DVec3::new(50.0, -10.0, 50.0), DVec3::Y, 1000.0).expect("a hit");
//! assert!((hit.t_mm - 10.0).abs() < 1e-9);
//! assert_eq!(hit.normal, DVec3::NEG_Y, "the face's outward normal");
//! assert!(caster.contains(DVec3::splat(50.0)));
//!
//! let skin = TriMesh::planar_grid(101, 101, 1.0)?;
//! let grid = SpatialGrid::new(skin.shared_positions().clone(), 5.0)?;
//! let mut near = Vec::new();
//! grid.within(DVec3::new(50.0, 50.0, 0.0), 3.0, &mut near);
//! assert_eq!(near.len(), 29, "the grid points within 3 mm: a disk of about 9π");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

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
