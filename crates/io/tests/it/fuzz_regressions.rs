//! Regression tests for the bugs the fuzz targets (`fuzz/`, issue 7) found in the loaders: each
//! input that crashed, hung, over-allocated or failed a target's check, minimised and kept in
//! `tests/fuzz-regressions/` (see its README.md), must now give a one-line error naming the
//! file, or the right result.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clem_io::{
    IoError, MeshFormat, list_dicom_series, read_dicom_series, read_mesh, read_nifti, write_mesh,
};
use std::io::Read;
use std::path::{Path, PathBuf};

fn input(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz-regressions")
        .join(name)
}

/// A temporary folder holding a copy of the input file `name` (gzip-compressed inputs are
/// inflated), as the only file of a DICOM folder.
fn folder_with(name: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = std::fs::read(input(name)).unwrap();
    let mut name = name.to_string();
    if let Some(stem) = name.strip_suffix(".gz") {
        let mut inflated = Vec::new();
        flate2::read::GzDecoder::new(&bytes[..])
            .read_to_end(&mut inflated)
            .unwrap();
        bytes = inflated;
        name = stem.to_string();
    }
    let file = dir.path().join(name);
    std::fs::write(&file, bytes).unwrap();
    (dir, file)
}

/// The error is one line and names `path`; returns the message.
fn one_line_naming(e: &IoError, path: &Path) -> String {
    let msg = e.to_string();
    assert!(!msg.contains('\n'), "{msg:?}");
    assert!(msg.contains(&path.display().to_string()), "{msg}");
    msg
}

/// Reading (and, with `listing_too`, listing, which reads headers up to PixelData) refuses the
/// folder's only file, naming it, with `expected` in the message.
fn dicom_file_refused(name: &str, listing_too: bool, expected: &str) {
    let (dir, file) = folder_with(name);
    let mut errors = vec![read_dicom_series(dir.path(), None).map(|_| ()).unwrap_err()];
    if listing_too {
        errors.push(list_dicom_series(dir.path()).map(|_| ()).unwrap_err());
    }
    for e in errors {
        let msg = one_line_naming(&e, &file);
        assert!(msg.contains(expected), "{msg}");
    }
}

/// Target `obj` (round trip through STL): a coordinate beyond `f32` was written to STL as
/// infinity, giving a file that no reader accepts. Now the write is refused and leaves nothing.
#[test]
fn stl_refuses_a_coordinate_beyond_f32() {
    let mesh = read_mesh(&input("stl_write_beyond_f32.obj")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    for format in [MeshFormat::StlBinary, MeshFormat::StlAscii] {
        let path = dir.path().join("out.stl");
        let e = write_mesh(&path, &mesh, format).unwrap_err();
        assert!(matches!(e, IoError::Unrepresentable { .. }), "{e}");
        let msg = one_line_naming(&e, &path);
        assert!(msg.contains("vertex 0") && msg.contains("f32"), "{msg}");
        assert!(!path.exists());
    }
}

/// Targets `dicom_file` (a 1 s timeout) and `dicom_series` (out of memory): the DICOM parser
/// allocates and zero-fills the length an element declares before reading it. A 4 GB
/// declaration in a 642-byte file is now refused before the parser sees it.
#[test]
fn dicom_element_longer_than_the_file_is_refused() {
    dicom_file_refused(
        "dicom_declared_length.dcm",
        true,
        "element (0009,1001) declares 4026531840 bytes",
    );
}

/// Target `dicom_file` (timeout): an AT value of 2 bytes, which the parser counts but does not
/// consume, so that it reads its next header from the middle of a value: 1.1 GB declared.
#[test]
fn dicom_misaligned_by_a_short_at_value_is_refused() {
    dicom_file_refused(
        "dicom_at_misaligned.dcm",
        true,
        "element (5443,0008) declares",
    );
}

/// Target `dicom_series` (out of memory, malloc of 3.8 GB): two bytes that name no VR, which
/// the parser reads as UN with a 32-bit length (in an element after PixelData's tag, which only
/// the pixel read reaches).
#[test]
fn dicom_unknown_vr_with_a_huge_length_is_refused() {
    dicom_file_refused(
        "dicom_unknown_vr.dcm",
        false,
        "element (E1E1,E1E1) declares 3789677025 bytes",
    );
}

/// Target `dicom_file` (malloc of 4.2 GB, in the long run): after a non-zero
/// PixelRepresentation the parser reads every element the dictionary gives as US or SS as SS,
/// whatever its header says; here a PixelPaddingValue whose header says SQ (a sequence, which
/// allocates nothing) declaring 4.2 GB.
#[test]
fn dicom_value_the_parser_retypes_as_ss_is_refused() {
    dicom_file_refused(
        "dicom_signed_pixel_padding.dcm",
        true,
        "element (0028,0120) declares 4196663298 bytes",
    );
}

/// Stack overflow (found with a hand-made input while fixing the two above; the fuzzer's
/// 4 kB inputs cannot nest this deep): the parser builds nested sequences by recursion, so
/// 20000 levels (a 700 kB file) aborted the process.
#[test]
fn dicom_sequences_nested_too_deep_are_refused() {
    dicom_file_refused(
        "dicom_deep_sequences.dcm.gz",
        true,
        "nested more than 64 deep",
    );
}

/// Target `dicom_series` (panic in the RLE decoder, index out of bounds): segments that decode
/// to fewer bytes than the image. The codec's panic is now this file's error.
#[test]
fn dicom_rle_segment_shorter_than_the_image_is_an_error() {
    let (dir, file) = folder_with("dicom_rle_short_segment.dcm");
    let e = read_dicom_series(dir.path(), None).unwrap_err();
    assert!(
        matches!(e, IoError::UnsupportedTransferSyntax { .. }),
        "{e}"
    );
    let msg = one_line_naming(&e, &file);
    assert!(
        msg.contains("RLE Lossless") && msg.contains("the decoder failed"),
        "{msg}"
    );
}

/// Target `dicom_series` (out of memory, malloc of 7.5 GB): the RLE decoder allocates as many
/// segment offsets as the fragment's header claims.
#[test]
fn dicom_rle_header_with_too_many_segments_is_refused() {
    let (dir, file) = folder_with("dicom_rle_segment_count.dcm");
    let e = read_dicom_series(dir.path(), None).unwrap_err();
    let msg = one_line_naming(&e, &file);
    assert!(
        msg.contains("RLE fragment 0") && msg.contains("1 to 15"),
        "{msg}"
    );
}

/// Target `dicom_series` (check: finite HU): RescaleSlope -7.5e240 gave -inf HU.
#[test]
fn dicom_rescale_beyond_f32_is_refused() {
    let (dir, file) = folder_with("dicom_rescale_beyond_f32.dcm");
    let e = read_dicom_series(dir.path(), None).unwrap_err();
    let msg = one_line_naming(&e, &file);
    assert!(
        msg.contains("RescaleSlope -7.5e240") && msg.contains("beyond f32"),
        "{msg}"
    );
}

/// Target `dicom_series` (panic: attempt to add with overflow): a slice shifted 1e30 mm
/// in-plane is a gantry "tilt" whose resampled grid size overflowed `usize`.
#[test]
fn dicom_tilt_whose_grid_overflows_is_refused() {
    let dir = input("dicom_tilt_overflow");
    let e = read_dicom_series(&dir, None).unwrap_err();
    assert!(matches!(e, IoError::TooLarge { .. }), "{e}");
    let msg = one_line_naming(&e, &dir);
    assert!(msg.contains("the resampled grid"), "{msg}");
}

/// Found reading the resampling code while fixing the overflow above: three 4×4 slices
/// 0.002 mm and 60 m apart asked for a grid of 480 million voxels (1.9 GB), under
/// `MAX_VOXELS`. A grid may now have at most 32 times the slices' voxels.
#[test]
fn dicom_tiny_gap_beside_a_huge_one_is_refused() {
    let dir = input("dicom_tiny_gap");
    let e = read_dicom_series(&dir, None).unwrap_err();
    assert!(matches!(e, IoError::TooLarge { .. }), "{e}");
    let msg = one_line_naming(&e, &dir);
    assert!(
        msg.contains("32× the 48 voxels of the slices") && msg.contains("0.002 to"),
        "{msg}"
    );
}

/// Target `dicom_series` (check: one-line errors): a SeriesInstanceUID holding a line break
/// went unescaped into the list of series.
#[test]
fn dicom_series_list_escapes_line_breaks() {
    let dir = input("dicom_uid_line_break");
    let e = read_dicom_series(&dir, None).unwrap_err();
    assert!(matches!(e, IoError::NoSuchSeries { .. }), "{e}");
    let msg = one_line_naming(&e, &dir);
    assert!(msg.contains("1.2.3\\n4"), "{msg}");
    // The listing itself keeps the UID as it is.
    let series = list_dicom_series(&dir).unwrap();
    assert!(series.iter().any(|s| s.uid == "1.2.3\n4"), "{series:?}");
}

/// Check of target `nifti` (finite values), on hand-made inputs: a float32 voxel that is NaN,
/// and an scl_slope of 3e38 that takes int16 values beyond f32, were read as they were.
#[test]
fn nifti_non_finite_values_are_refused() {
    for (name, expected) in [
        ("nifti_nan_voxel.nii", "voxel 47 is NaN"),
        ("nifti_slope_beyond_f32.nii", "scl_slope 3e38"),
    ] {
        let path = input(name);
        let e = read_nifti(&path).unwrap_err();
        let msg = one_line_naming(&e, &path);
        assert!(
            msg.contains(expected) && msg.contains("must be finite"),
            "{msg}"
        );
    }
}
