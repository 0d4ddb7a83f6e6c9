//! The tags one slice needs, read before its pixels: series, placement, size, and how the pixel
//! data is stored.

use super::FORMAT;
use crate::IoError;
use clem_geom::DVec3;
use dicom_dictionary_std::tags;
use dicom_object::{DefaultDicomObject, OpenFileOptions, Tag};
use dicom_transfer_syntax_registry::{TransferSyntaxIndex, TransferSyntaxRegistry};
use std::path::{Path, PathBuf};

/// What is needed of one slice file before its pixels are read.
#[derive(Debug, Clone)]
pub(super) struct SliceHeader {
    /// The file.
    pub path: PathBuf,
    /// SeriesInstanceUID (empty when absent).
    pub series_uid: String,
    /// SeriesDescription (empty when absent).
    pub description: String,
    /// Modality (empty when absent).
    pub modality: String,
    /// InstanceNumber: breaks ties in the slice order.
    pub instance: Option<i64>,
    /// ImagePositionPatient: the centre of the first pixel, patient LPS mm.
    pub position: Option<DVec3>,
    /// ImageOrientationPatient: the row then the column direction cosines.
    pub orientation: Option<[f64; 6]>,
    /// PixelSpacing: between rows, then between columns, mm.
    pub pixel_spacing: Option<[f64; 2]>,
    /// SliceThickness, mm.
    pub slice_thickness: Option<f64>,
    /// Rows, px (at least 1).
    pub rows: Option<u32>,
    /// Columns, px (at least 1).
    pub cols: Option<u32>,
    /// NumberOfFrames (1 when absent).
    pub frames: u32,
    /// BitsAllocated per stored sample.
    pub bits_allocated: Option<u32>,
    /// Whether the pixel data is stored natively (uncompressed), so its size is known.
    pub native: bool,
    /// The file's size in bytes.
    pub file_len: u64,
}

/// Reads the header of the DICOM file at `path`, up to its pixel data.
pub(super) fn read_header(path: &Path) -> Result<SliceHeader, IoError> {
    let obj = OpenFileOptions::new()
        .read_until(tags::PIXEL_DATA)
        .open_file(path)
        .map_err(|e| IoError::parse_from(path, FORMAT, "", e))?;
    let file_len = std::fs::metadata(path)
        .map_err(|e| IoError::read(path, e))?
        .len();
    Ok(slice_header(path, &obj, file_len))
}

/// The transfer syntax UID of a file, without its padding.
pub(super) fn transfer_syntax(obj: &DefaultDicomObject) -> &str {
    obj.meta()
        .transfer_syntax()
        .trim_end_matches(|c: char| c == '\0' || c.is_whitespace())
}

/// A text attribute, trimmed; `None` when absent or not text.
fn text(obj: &DefaultDicomObject, tag: Tag) -> Option<String> {
    let e = obj.element_opt(tag).ok().flatten()?;
    let s = e.to_str().ok()?;
    Some(
        s.trim_matches(|c: char| c.is_whitespace() || c == '\0')
            .to_string(),
    )
}

/// A multi-valued number attribute; `None` when absent or not numbers.
fn numbers(obj: &DefaultDicomObject, tag: Tag) -> Option<Vec<f64>> {
    obj.element_opt(tag).ok().flatten()?.to_multi_float64().ok()
}

/// A single finite number attribute.
pub(super) fn number(obj: &DefaultDicomObject, tag: Tag) -> Option<f64> {
    numbers(obj, tag)?
        .first()
        .copied()
        .filter(|v| v.is_finite())
}

/// An integer attribute.
fn integer(obj: &DefaultDicomObject, tag: Tag) -> Option<i64> {
    obj.element_opt(tag).ok().flatten()?.to_int::<i64>().ok()
}

/// The header of a parsed file of `file_len` bytes; attributes that are absent or invalid
/// are `None`.
fn slice_header(path: &Path, obj: &DefaultDicomObject, file_len: u64) -> SliceHeader {
    let native = TransferSyntaxRegistry
        .get(transfer_syntax(obj))
        .is_some_and(|t| !t.is_encapsulated_pixel_data());
    let position = numbers(obj, tags::IMAGE_POSITION_PATIENT)
        .filter(|v| v.len() == 3 && v.iter().all(|x| x.is_finite()))
        .map(|v| DVec3::new(v[0], v[1], v[2]));
    let orientation = numbers(obj, tags::IMAGE_ORIENTATION_PATIENT)
        .filter(|v| v.len() == 6 && v.iter().all(|x| x.is_finite()))
        .map(|v| [v[0], v[1], v[2], v[3], v[4], v[5]]);
    let pixel_spacing = numbers(obj, tags::PIXEL_SPACING)
        .filter(|v| v.len() == 2 && v.iter().all(|x| x.is_finite() && *x > 0.0))
        .map(|v| [v[0], v[1]]);
    let dim = |tag| {
        integer(obj, tag)
            .and_then(|v| u32::try_from(v).ok())
            .filter(|v| *v > 0)
    };
    SliceHeader {
        path: path.to_path_buf(),
        series_uid: text(obj, tags::SERIES_INSTANCE_UID).unwrap_or_default(),
        description: text(obj, tags::SERIES_DESCRIPTION).unwrap_or_default(),
        modality: text(obj, tags::MODALITY).unwrap_or_default(),
        instance: integer(obj, tags::INSTANCE_NUMBER),
        position,
        orientation,
        pixel_spacing,
        slice_thickness: number(obj, tags::SLICE_THICKNESS).filter(|t| *t > 0.0),
        rows: dim(tags::ROWS),
        cols: dim(tags::COLUMNS),
        frames: integer(obj, tags::NUMBER_OF_FRAMES)
            .and_then(|v| u32::try_from(v).ok())
            .unwrap_or(1),
        bits_allocated: integer(obj, tags::BITS_ALLOCATED).and_then(|v| u32::try_from(v).ok()),
        native,
        file_len,
    }
}
