//! File formats for clem.
//!
//! Meshes: [`read_mesh`] and [`write_mesh`] for OBJ, PLY (ASCII and binary) and STL (ASCII and
//! binary), and [`read_points`] for point sets such as surface scans (PLY, OBJ, STL, XYZ).
//! Coordinates are millimetres, stored and read without scaling.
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
