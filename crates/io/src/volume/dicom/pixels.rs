//! Decoding the pixel data of a series' slices into Hounsfield units (`stored · RescaleSlope +
//! RescaleIntercept`), with the size checks made before any pixel is read.

use super::FORMAT;
use super::check::check_structure;
use super::header::{SliceHeader, number, transfer_syntax};
use crate::IoError;
use crate::error::{number_text, one_line};
use crate::volume::MAX_VOXELS;
use dicom_dictionary_std::{tags, uids};
use dicom_object::{DefaultDicomObject, OpenFileOptions};
use dicom_pixeldata::{ConvertOptions, DecodedPixelData, ModalityLutOption, PixelDecoder};
use dicom_transfer_syntax_registry::{TransferSyntaxIndex, TransferSyntaxRegistry};
use rayon::prelude::*;
use std::path::Path;

/// Reads and decodes every slice (in parallel) as HU, `images[s]` for `slices[s]`, row by row
/// (`i` fastest). An absurd declared size and truncated uncompressed pixel data are refused
/// before any pixel is read; a damaged file is reported first.
pub(super) fn read_series(folder: &Path, slices: &[SliceHeader]) -> Result<Vec<Vec<f32>>, IoError> {
    check_declared_size(folder, slices)?;
    for h in slices {
        check_not_truncated(h)?;
    }
    slices.par_iter().map(|h| read_pixels(&h.path)).collect()
}

/// Refuses slices that together declare more than [`MAX_VOXELS`] voxels.
fn check_declared_size(folder: &Path, slices: &[SliceHeader]) -> Result<(), IoError> {
    let declared: u64 = slices
        .iter()
        .map(|h| u64::from(h.rows.unwrap_or(0)) * u64::from(h.cols.unwrap_or(0)))
        .sum();
    if declared > MAX_VOXELS as u64 {
        return Err(IoError::TooLarge {
            path: folder.to_path_buf(),
            reason: format!(
                "{} slices declare {declared} voxels, more than the limit of {MAX_VOXELS}",
                slices.len()
            ),
        });
    }
    Ok(())
}

/// Uncompressed pixel data must fit in the file: refuses a slice whose header declares more
/// bytes of it than the file has.
fn check_not_truncated(h: &SliceHeader) -> Result<(), IoError> {
    if !h.native {
        return Ok(());
    }
    let bytes = u64::from(h.rows.unwrap_or(0))
        * u64::from(h.cols.unwrap_or(0))
        * u64::from(h.bits_allocated.unwrap_or(0).div_ceil(8))
        * u64::from(h.frames);
    if bytes > h.file_len {
        return Err(IoError::parse(
            &h.path,
            FORMAT,
            format!(
                "truncated: the header declares {bytes} bytes of pixel data, the file has {} bytes",
                h.file_len
            ),
        ));
    }
    Ok(())
}

/// Runs the pixel codecs, which are third-party code: a panic in one (a bug it has on some
/// damaged data, such as an RLE segment shorter than the image) becomes an error naming the
/// file instead of ending the process. Returns the panic's message.
fn without_panics<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|payload| {
        let text = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic".to_string());
        one_line(&text)
    })
}

/// Reads the pixels of one slice as HU, row by row (`i` fastest).
fn read_pixels(path: &Path) -> Result<Vec<f32>, IoError> {
    check_structure(path, false)?;
    let obj = OpenFileOptions::new()
        .open_file(path)
        .map_err(|e| IoError::parse_from(path, FORMAT, "", e))?;
    let ts_uid = transfer_syntax(&obj).to_string();
    let syntax = match TransferSyntaxRegistry.get(&ts_uid) {
        Some(ts) => format!("{} ({ts_uid})", ts.name()),
        None => {
            return Err(IoError::UnsupportedTransferSyntax {
                path: path.to_path_buf(),
                syntax: ts_uid,
                reason: "unknown transfer syntax".to_string(),
                source: None,
            });
        }
    };
    let Ok(Some(pixel_data)) = obj.element_opt(tags::PIXEL_DATA) else {
        return Err(IoError::parse(
            path,
            FORMAT,
            "no PixelData element (a truncated file, or not an image)",
        ));
    };
    if ts_uid == uids::RLE_LOSSLESS {
        check_rle_fragments(path, pixel_data.value().fragments().unwrap_or_default())?;
    }
    let panicked = |panic: String| IoError::UnsupportedTransferSyntax {
        path: path.to_path_buf(),
        syntax: syntax.clone(),
        reason: format!("the decoder failed on this data: {panic}"),
        source: None,
    };
    let decoded = without_panics(|| obj.decode_pixel_data())
        .map_err(panicked)?
        .map_err(|e| IoError::undecodable(path, &syntax, e))?;
    check_single_sample_frame(path, &decoded)?;
    let expected = decoded.rows() as usize * decoded.columns() as usize;
    let options = ConvertOptions::new().with_modality_lut(ModalityLutOption::None);
    let raw: Vec<f32> = without_panics(|| decoded.to_vec_with_options(&options))
        .map_err(panicked)?
        .map_err(|e| IoError::parse_from(path, FORMAT, "pixel data", e))?;
    if raw.len() != expected {
        return Err(IoError::parse(
            path,
            FORMAT,
            format!(
                "pixel data holds {} of the {expected} pixels the header declares",
                raw.len()
            ),
        ));
    }
    rescale(path, &obj, &raw)
}

/// The RLE decoder trusts each fragment's header: it allocates as many offsets as the segment
/// count says (up to 2^32) and slices the fragment by it. The standard's header is 64 bytes:
/// the count (1 to 15) and 15 offsets; a fragment without one is refused.
fn check_rle_fragments(path: &Path, fragments: &[Vec<u8>]) -> Result<(), IoError> {
    for (i, fragment) in fragments.iter().enumerate() {
        let segments = fragment
            .get(..4)
            .and_then(|b| <[u8; 4]>::try_from(b).ok())
            .map(u32::from_le_bytes);
        if fragment.len() < 64 || !segments.is_some_and(|n| (1..=15).contains(&n)) {
            return Err(IoError::parse(
                path,
                FORMAT,
                format!(
                    "RLE fragment {i} ({} bytes) has no valid header (1 to 15 segments in \
                     64 bytes)",
                    fragment.len()
                ),
            ));
        }
    }
    Ok(())
}

/// Refuses decoded data that is not one frame of one sample per pixel (a CT slice).
fn check_single_sample_frame(path: &Path, decoded: &DecodedPixelData<'_>) -> Result<(), IoError> {
    if decoded.samples_per_pixel() != 1 {
        return Err(IoError::series(
            path,
            format!(
                "has {} samples per pixel; a CT slice has 1",
                decoded.samples_per_pixel()
            ),
        ));
    }
    if decoded.number_of_frames() != 1 {
        return Err(IoError::series(
            path,
            format!(
                "is a multi-frame object ({} frames); only single-frame slices are read",
                decoded.number_of_frames()
            ),
        ));
    }
    Ok(())
}

/// The stored values `raw` in HU by the file's RescaleSlope (default 1) and RescaleIntercept
/// (default 0 HU); a value the rescale takes beyond `f32` is refused.
fn rescale(path: &Path, obj: &DefaultDicomObject, raw: &[f32]) -> Result<Vec<f32>, IoError> {
    let slope = number(obj, tags::RESCALE_SLOPE).unwrap_or(1.0);
    let intercept = number(obj, tags::RESCALE_INTERCEPT).unwrap_or(0.0);
    let (s, b) = (slope as f32, intercept as f32);
    let hu: Vec<f32> = raw.iter().map(|&v| v * s + b).collect();
    if let Some(i) = hu.iter().position(|v| !v.is_finite()) {
        return Err(IoError::parse(
            path,
            FORMAT,
            format!(
                "RescaleSlope {} and RescaleIntercept {} take pixel {i} ({}) to {} HU, beyond \
                 f32",
                number_text(slope),
                number_text(intercept),
                raw[i],
                hu[i]
            ),
        ));
    }
    Ok(hu)
}
