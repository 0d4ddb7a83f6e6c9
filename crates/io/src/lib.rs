//! File formats for clem.
//!
//! Meshes: [`read_mesh`] and [`write_mesh`] for OBJ, PLY (ASCII and binary) and STL (ASCII and
//! binary), and [`read_points`] for point sets such as surface scans (PLY, OBJ, STL, XYZ).
//! Coordinates are millimetres, stored and read without scaling.
//!
//! CT volumes: [`read_dicom_series`] (with [`list_dicom_series`]) and [`read_nifti`] into a
//! [`Volume`](clem_geom::Volume) in patient LPS millimetres; [`write_nifti_f32`] and
//! [`write_nifti_u8`] for volumes and label maps.
//!
//! Measured profiles: [`read_profile_csv`] for CSV files with columns `r_mm` and
//! `displacement_mm`.
//!
//! Parameter files: [`read_params`] and [`save_param_set`] for named sets of fitted
//! deformation parameters ([`ParamFile`], [`ParamSet`], [`ParamModel`]) in TOML.
//!
//! Scene folders: [`read_scene`] and [`write_scene`] for a folder with `scene.toml` (described
//! by `clem-scene`'s `SceneFile`) and one mesh per tissue.
//!
//! Every failure is an [`IoError`] whose message is one line naming the file and the problem;
//! malformed, truncated or hostile files are refused, never panicked on, and header counts are
//! checked against the file size before anything is allocated for them. Writes go to a
//! temporary file that is renamed into place, so a failed write leaves no partial file.
//!
//! # Example
//!
//! A mesh written as OBJ and read back exactly, and a CT written as gzipped NIfTI and read
//! back in the same place:
//!
//! ```
//! use clem_geom::{DVec3, TriMesh, Volume};
//! use clem_io::{MeshFormat, read_mesh, read_nifti, write_mesh, write_nifti_f32};
//!
//! let dir = tempfile::tempdir()?;
//! let tetrahedron = TriMesh::new(
//!     vec![DVec3::ZERO, DVec3::X * 10.0, DVec3::Y * 10.0, DVec3::Z * 10.0],
//!     vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
//! )?;
//! let obj = dir.path().join("tetrahedron.obj");
//! write_mesh(&obj, &tetrahedron, MeshFormat::Obj)?;
//! let mesh = read_mesh(&obj)?;
//! assert_eq!(mesh.positions(), tetrahedron.positions());
//! assert_eq!(mesh.triangles(), tetrahedron.triangles());
//!
//! // 4 × 3 × 2 voxels of 0.8 × 0.8 × 2.5 mm, HU from air up.
//! let hu: Vec<f32> = (0..24).map(|n| -1000.0 + 50.0 * n as f32).collect();
//! let ct = Volume::new([4, 3, 2], [0.8, 0.8, 2.5], DVec3::new(-10.0, 20.0, 30.0), hu)?;
//! let nii = dir.path().join("ct.nii.gz");
//! write_nifti_f32(&nii, &ct)?;
//! let read = read_nifti(&nii)?;
//! assert_eq!(read.dims(), ct.dims());
//! assert_eq!(read.data(), ct.data());
//! assert!((read.origin_mm() - ct.origin_mm()).length() < 1e-4);
//!
//! // A file that is not what its name says is one line naming it.
//! std::fs::write(&obj, "v 0 0 0\nf 1 2 3\n")?;
//! let e = read_mesh(&obj).unwrap_err().to_string();
//! assert!(e.contains("tetrahedron.obj") && !e.contains('\n'), "{e}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod error;
mod file;
mod label_table;
mod mesh;
mod params;
mod profile_csv;
mod scene_dir;
mod volume;

pub use error::IoError;
pub use label_table::{LabelEntry, label_table_beside, read_label_table, write_itksnap_labels};
pub use mesh::{MeshFormat, read_mesh, read_points, write_mesh};
pub use params::{ParamFile, ParamModel, ParamSet, SetMaterial, read_params, save_param_set};
pub use profile_csv::read_profile_csv;
pub use scene_dir::{read_scene, write_scene};
pub use volume::{
    CtVolume, FILL_HU, MAX_VOXELS, SeriesInfo, list_dicom_series, read_dicom_series, read_nifti,
};
pub use volume::{write_nifti_f32, write_nifti_u8};
