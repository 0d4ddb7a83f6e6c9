//! DICOM CT series from a folder into a [`Volume`] of Hounsfield units in patient LPS mm.
//!
//! Every regular file in the folder is looked at; files without the `DICM` magic (at byte 128
//! after the preamble, or at byte 0) are skipped and counted. The DICOM files are grouped by
//! SeriesInstanceUID. Slices are sorted along the slice normal `n = row × column` (the
//! ImageOrientationPatient cosines) by the projection `ImagePositionPatient · n`.
//!
//! Grid: `i` runs along a row (the row cosine, spacing PixelSpacing\[1\], the column spacing),
//! `j` down the columns (the column cosine, spacing PixelSpacing\[0\], the row spacing), `k`
//! along `n`. Values are `stored · RescaleSlope + RescaleIntercept` (HU), per slice.
//!
//! Irregular series are never read silently wrong:
//! - **gantry tilt** (the slice positions do not step along the normal) and **uneven gaps**
//!   (the steps along the normal differ by more than 1 % or 0.01 mm) are detected and the
//!   slices are resampled onto a regular, orthogonal grid along the normal by linear
//!   interpolation between the two neighbouring slices. The grid covers the in-plane union of
//!   all slices; its first and last planes pass through the first and last slice positions,
//!   with a spacing no larger than the smallest gap. Voxels outside every slice's field of
//!   view are set to [`FILL_HU`]. Each detection and the resampling are reported in
//!   [`CtVolume::warnings`]. A grid of more than 32 times the slices' voxels (slices far
//!   apart, a tiny gap beside large ones) is refused as [`IoError::TooLarge`].
//! - slices with different orientations, sizes or pixel spacings, two slices at one position,
//!   multi-frame objects, and missing geometry attributes are refused with an
//!   [`IoError::Series`].
//!
//! A **single slice** (such as `CT_small.dcm`) gives a one-slice volume whose `k` spacing is
//! the SliceThickness (1 mm when absent), with a warning saying so.

//!
//! The reading is split by concern: `scan` finds the series in a folder, `header` reads the
//! tags one slice needs, `pixels` decodes the pixel data into HU, `assemble` orders the
//! slices, checks their geometry and builds the volume, `resample` is the interpolation onto
//! a regular grid (plain numerics), and `check` walks a file's element headers before the
//! parser reads it.

mod assemble;
mod check;
mod header;
mod pixels;
mod resample;
mod scan;

use crate::IoError;
use clem_geom::Volume;
use std::path::{Path, PathBuf};

pub use scan::SeriesInfo;

/// HU given to resampled voxels that no slice covers (air).
pub const FILL_HU: f32 = -1024.0;

/// Format name used in error messages.
const FORMAT: &str = "DICOM";

/// A CT series read into a volume of Hounsfield units.
#[derive(Debug, Clone)]
pub struct CtVolume {
    /// The voxels in HU, placed in patient LPS mm.
    pub volume: Volume<f32>,
    /// SeriesInstanceUID of the series read.
    pub series_uid: String,
    /// SeriesDescription (empty when absent).
    pub description: String,
    /// Modality (empty when absent).
    pub modality: String,
    /// The slice files in the order used (sorted along the slice normal).
    pub files: Vec<PathBuf>,
    /// The original slice positions along the slice normal (`ImagePositionPatient · n`), mm,
    /// ascending.
    pub slice_positions_mm: Vec<f64>,
    /// Whether the slices were resampled onto a regular grid (gantry tilt or uneven gaps).
    pub resampled: bool,
    /// What was unusual and how it was handled (skipped files, tilt, uneven gaps, resampling,
    /// a single slice), one line each.
    pub warnings: Vec<String>,
}

/// Lists the DICOM series in `folder`, sorted by SeriesInstanceUID.
///
/// Only the headers are read (up to the pixel data). Non-DICOM files are skipped; an
/// unreadable folder, a DICOM file that does not parse (e.g. truncated within its header) and a
/// folder with no DICOM files at all ([`IoError::NoDicom`]) are errors.
pub fn list_dicom_series(folder: impl AsRef<Path>) -> Result<Vec<SeriesInfo>, IoError> {
    let (headers, _skipped) = scan::scan(folder.as_ref())?;
    Ok(scan::group(&headers)
        .into_iter()
        .map(|(_, s)| SeriesInfo::of(&s))
        .collect())
}

/// Reads one CT series from `folder` into HU (see the module docs for the geometry and the
/// handling of gantry tilt, uneven gaps and single slices).
///
/// `series_uid`: `None` reads the only series; when the folder holds several the error
/// ([`IoError::NoSuchSeries`]) lists them. `Some(uid)` picks that series.
///
/// Errors name the folder or the file: [`IoError::Read`], [`IoError::NoDicom`],
/// [`IoError::NoSuchSeries`], [`IoError::Parse`] (a truncated or malformed file, an element
/// longer than the file, sequences nested too deep, a rescale that takes HU beyond `f32`),
/// [`IoError::UnsupportedTransferSyntax`] (compressed pixel data this build cannot decode,
/// naming the syntax, or on which its decoder fails), [`IoError::Series`] (slices that do not
/// form one volume), [`IoError::TooLarge`].
pub fn read_dicom_series(
    folder: impl AsRef<Path>,
    series_uid: Option<&str>,
) -> Result<CtVolume, IoError> {
    let folder = folder.as_ref();
    let (headers, skipped) = scan::scan(folder)?;
    let (uid, slices) = scan::pick(folder, scan::group(&headers), series_uid)?;
    let mut warnings = Vec::new();
    if skipped > 0 {
        warnings.push(format!(
            "skipped {skipped} file(s) in {} that are not DICOM",
            folder.display()
        ));
    }
    let other = headers.len() - slices.len();
    if other > 0 {
        warnings.push(format!(
            "ignored {other} DICOM file(s) of other series in {}",
            folder.display()
        ));
    }
    let images = pixels::read_series(folder, &slices)?;
    assemble::assemble(folder, uid, slices, images, warnings)
}
