//! CT volumes: DICOM series ([`read_dicom_series`], [`list_dicom_series`]) and NIfTI files
//! ([`read_nifti`]), both into a [`clem_geom::Volume`] in the patient frame (LPS, mm); and
//! NIfTI writing ([`write_nifti_f32`], [`write_nifti_u8`]).
//!
//! Geometry convention (that of [`clem_geom::Volume`]): `origin_mm` is the centre of voxel
//! `(0, 0, 0)` and the columns of `direction` are the world directions of the `i`, `j`, `k`
//! axes; samples are stored x (`i`) fastest.

/// The most a deflate stream can expand, as decompressed bytes per compressed byte: about
/// 1032:1 (zlib's technical details: at best a 258-byte match, RFC 1951's longest, costs two
/// bits). A gzipped NIfTI or a deflated DICOM data set that claims to
/// inflate past this is refused before it is read.
pub(crate) const MAX_DEFLATE_RATIO: u64 = 1032;

mod dicom;
mod nifti;
mod nifti_write;

pub use dicom::{CtVolume, FILL_HU, SeriesInfo, list_dicom_series, read_dicom_series};
pub use nifti::read_nifti;
pub use nifti_write::{write_nifti_f32, write_nifti_u8};

/// The most voxels a reader accepts: 2²⁹ (2 GiB of `f32`). A header declaring more is refused
/// before anything is allocated for it.
pub const MAX_VOXELS: usize = 1 << 29;
