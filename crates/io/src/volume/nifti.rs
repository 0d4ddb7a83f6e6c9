//! NIfTI-1 single files (`.nii`, `.nii.gz`) into a [`Volume`] in the patient frame (LPS, mm).
//!
//! The header is parsed by the `nifti` crate; the voxel data is read here so that its size is
//! checked against the file before anything is allocated, and so that every data type converts
//! to `f32` with `scl_slope`/`scl_inter` applied.
//!
//! Placement: the sform when `sform_code > 0`, else the qform when `qform_code > 0` (quaternion,
//! offsets, `pixdim` and `qfac`), else the NIfTI "method 1" fallback (spacing `pixdim` along
//! the axes, origin 0). NIfTI world coordinates are RAS+; they are turned into LPS by negating
//! x and y of the origin and of every axis direction.

use super::MAX_VOXELS;
use crate::IoError;
use crate::error::number_text;
use clem_geom::{DMat3, DVec3, Volume};
use flate2::read::MultiGzDecoder;
use nifti::{Endianness, NiftiHeader, NiftiType};
use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;

/// Format name used in error messages.
const FORMAT: &str = "NIfTI";

/// Reads a NIfTI-1 file (`.nii` or gzip-compressed `.nii.gz`, detected by content) into a
/// volume of `f32` values (`raw · scl_slope + scl_inter` when `scl_slope` is non-zero, else the
/// raw values), placed in patient LPS millimetres (see the module docs).
///
/// Refused with an [`IoError`] naming the file: a missing file, a bad or truncated header, a
/// `.hdr`/`.img` pair header, more than one volume (a 4-D series), an unsupported data type
/// (complex, RGB, 128-bit), a data size larger than the file can hold or than
/// [`MAX_VOXELS`], truncated data, a value that is not finite (NaN, or
/// beyond `f32` after scaling), and a degenerate affine.
pub fn read_nifti(path: impl AsRef<Path>) -> Result<Volume<f32>, IoError> {
    let path = path.as_ref();
    let (mut reader, stored) = open(path)?;
    let header = read_header(path, &mut reader)?;
    let dims = volume_dims(path, &header)?;
    let (datatype, bytes_per_voxel) = scalar_type(path, &header)?;
    let voxels = checked_voxels(path, dims)?;
    let layout = data_layout(path, &header, voxels * bytes_per_voxel, stored)?;
    let raw = read_voxel_bytes(path, &mut reader, layout)?;
    let data = convert(
        &raw,
        datatype,
        header.endianness,
        header.scl_slope,
        header.scl_inter,
    );
    drop(raw);
    check_finite(path, &header, &data)?;
    into_volume(path, &header, dims, data)
}

/// How the file is stored: its size and whether it is gzip-compressed.
#[derive(Debug, Clone, Copy)]
struct Stored {
    file_len: u64,
    gz: bool,
}

/// Where the voxel data lies: `data_bytes` from `vox_offset` of the (inflated) stream.
#[derive(Debug, Clone, Copy)]
struct DataLayout {
    vox_offset: u64,
    data_bytes: u64,
}

/// Opens the file as a stream of NIfTI bytes (gzip detected by its magic and inflated).
fn open(path: &Path) -> Result<(Box<dyn Read>, Stored), IoError> {
    let file = File::open(path).map_err(|e| IoError::read(path, e))?;
    let file_len = file.metadata().map_err(|e| IoError::read(path, e))?.len();
    let mut buf = BufReader::new(file);
    let head = buf.fill_buf().map_err(|e| IoError::read(path, e))?;
    let gz = head.starts_with(&[0x1f, 0x8b]);
    let reader: Box<dyn Read> = if gz {
        Box::new(MultiGzDecoder::new(buf))
    } else {
        Box::new(buf)
    };
    Ok((reader, Stored { file_len, gz }))
}

/// The 348-byte header; refuses the header of a `.hdr`/`.img` pair.
fn read_header(path: &Path, reader: &mut dyn Read) -> Result<NiftiHeader, IoError> {
    let header = NiftiHeader::from_reader(reader)
        .map_err(|e| IoError::parse_from(path, FORMAT, "bad header", e))?;
    if &header.magic == nifti::header::MAGIC_CODE_NI1 {
        return Err(IoError::parse(
            path,
            FORMAT,
            "this is the header of a .hdr/.img pair; only single-file .nii/.nii.gz is read",
        ));
    }
    Ok(header)
}

/// The data type and its bytes per voxel; refuses the types that are not one scalar.
fn scalar_type(path: &Path, header: &NiftiHeader) -> Result<(NiftiType, u64), IoError> {
    let datatype = header
        .data_type()
        .map_err(|e| IoError::parse_from(path, FORMAT, "bad datatype", e))?;
    let bytes_per_voxel = match datatype {
        NiftiType::Uint8 | NiftiType::Int8 => 1,
        NiftiType::Int16 | NiftiType::Uint16 => 2,
        NiftiType::Int32 | NiftiType::Uint32 | NiftiType::Float32 => 4,
        NiftiType::Int64 | NiftiType::Uint64 | NiftiType::Float64 => 8,
        other => {
            return Err(IoError::parse(
                path,
                FORMAT,
                format!("data type {other:?} is not a scalar this reader converts"),
            ));
        }
    };
    Ok((datatype, bytes_per_voxel))
}

/// The number of voxels; refuses more than [`MAX_VOXELS`].
fn checked_voxels(path: &Path, dims: [usize; 3]) -> Result<u64, IoError> {
    let voxels = dims[0] as u64 * dims[1] as u64 * dims[2] as u64;
    if voxels > MAX_VOXELS as u64 {
        return Err(IoError::TooLarge {
            path: path.to_path_buf(),
            reason: format!(
                "header declares {}×{}×{} = {voxels} voxels, more than the limit of {MAX_VOXELS}",
                dims[0], dims[1], dims[2]
            ),
        });
    }
    Ok(voxels)
}

/// Checks `vox_offset` and that `data_bytes` of voxel data fit in the file (a gzip file in
/// what it can inflate to), before anything is allocated for them.
fn data_layout(
    path: &Path,
    header: &NiftiHeader,
    data_bytes: u64,
    stored: Stored,
) -> Result<DataLayout, IoError> {
    let vox_offset = header.vox_offset;
    if !(348.0..1.0e9).contains(&vox_offset) {
        return Err(IoError::parse(
            path,
            FORMAT,
            format!("vox_offset {vox_offset} is not a valid data offset"),
        ));
    }
    // `vox_offset` is finite, ≥ 348 and < 1e9 (checked above), so the cast is exact enough.
    let vox_offset = vox_offset as u64;
    let Stored { file_len, gz } = stored;
    let available = if gz {
        file_len.saturating_mul(crate::volume::MAX_DEFLATE_RATIO)
    } else {
        file_len.saturating_sub(vox_offset)
    };
    if data_bytes > available {
        return Err(if gz {
            IoError::TooLarge {
                path: path.to_path_buf(),
                reason: format!(
                    "header declares {data_bytes} bytes of voxel data, more than a {file_len}-byte gzip file can hold"
                ),
            }
        } else {
            IoError::parse(
                path,
                FORMAT,
                format!(
                    "truncated: the header declares {data_bytes} bytes of voxel data at offset {vox_offset}, the file has {available}"
                ),
            )
        });
    }
    Ok(DataLayout {
        vox_offset,
        data_bytes,
    })
}

/// Skips the extensions after the header, then reads exactly the voxel data.
fn read_voxel_bytes(
    path: &Path,
    reader: &mut dyn Read,
    layout: DataLayout,
) -> Result<Vec<u8>, IoError> {
    let DataLayout {
        vox_offset,
        data_bytes,
    } = layout;
    let skip = vox_offset - 348;
    let skipped = std::io::copy(&mut (&mut *reader).take(skip), &mut std::io::sink())
        .map_err(|e| IoError::parse_from(path, FORMAT, "cannot read the extensions", e))?;
    if skipped != skip {
        return Err(IoError::parse(
            path,
            FORMAT,
            "truncated: the file ends before the voxel data",
        ));
    }
    // `data_bytes` ≤ 8 · MAX_VOXELS, which fits in usize on the 64-bit targets clem builds for.
    let want = usize::try_from(data_bytes).map_err(|_| IoError::TooLarge {
        path: path.to_path_buf(),
        reason: format!("{data_bytes} bytes of voxel data do not fit in memory"),
    })?;
    let mut raw = Vec::new();
    raw.try_reserve_exact(want).map_err(|_| IoError::TooLarge {
        path: path.to_path_buf(),
        reason: format!("cannot allocate {want} bytes of voxel data"),
    })?;
    let got = (&mut *reader)
        .take(data_bytes)
        .read_to_end(&mut raw)
        .map_err(|e| IoError::parse_from(path, FORMAT, "cannot read the voxel data", e))?;
    if got != want {
        return Err(IoError::parse(
            path,
            FORMAT,
            format!("truncated: the voxel data holds {got} of {want} bytes"),
        ));
    }
    Ok(raw)
}

/// Refuses NaN or infinite samples (float data, or a scaling beyond `f32`): no CT values.
fn check_finite(path: &Path, header: &NiftiHeader, data: &[f32]) -> Result<(), IoError> {
    match data.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(IoError::parse(
            path,
            FORMAT,
            format!(
                "voxel {i} is {} (scl_slope {}, scl_inter {}); every value must be finite",
                data[i],
                number_text(header.scl_slope),
                number_text(header.scl_inter)
            ),
        )),
        None => Ok(()),
    }
}

/// The samples placed in patient LPS mm (see the module docs).
fn into_volume(
    path: &Path,
    header: &NiftiHeader,
    dims: [usize; 3],
    data: Vec<f32>,
) -> Result<Volume<f32>, IoError> {
    let (origin, axes) = placement(path, header)?;
    let spacing = [axes[0].length(), axes[1].length(), axes[2].length()];
    if !spacing.iter().all(|s| s.is_finite() && *s > 0.0) {
        return Err(IoError::parse(
            path,
            FORMAT,
            format!("the affine gives voxel spacings {spacing:?} mm; each must be positive"),
        ));
    }
    // RAS+ → LPS: negate x and y.
    let ras_to_lps = |v: DVec3| DVec3::new(-v.x, -v.y, v.z);
    let direction = DMat3::from_cols(
        ras_to_lps(axes[0] / spacing[0]),
        ras_to_lps(axes[1] / spacing[1]),
        ras_to_lps(axes[2] / spacing[2]),
    );
    Volume::with_direction(dims, spacing, ras_to_lps(origin), direction, data).map_err(|source| {
        IoError::InvalidVolume {
            path: path.to_path_buf(),
            source,
        }
    })
}

/// The three spatial dimensions; refuses 4-D data with more than one volume.
fn volume_dims(path: &Path, header: &NiftiHeader) -> Result<[usize; 3], IoError> {
    let rank = header.dim[0];
    if !(1..=7).contains(&rank) {
        return Err(IoError::parse(
            path,
            FORMAT,
            format!("dim[0] = {rank}; it must be 1 to 7"),
        ));
    }
    let rank = usize::from(rank);
    let d = |i: usize| {
        if i <= rank {
            usize::from(header.dim[i])
        } else {
            1
        }
    };
    let dims = [d(1), d(2), d(3)];
    if dims.contains(&0) {
        return Err(IoError::parse(
            path,
            FORMAT,
            format!("dimensions {dims:?} include a zero"),
        ));
    }
    let extra: usize = (4..=rank).map(d).product();
    if extra > 1 {
        return Err(IoError::parse(
            path,
            FORMAT,
            format!(
                "holds {extra} volumes (dims {:?}); only one 3-D volume is read",
                &header.dim[1..=rank]
            ),
        ));
    }
    Ok(dims)
}

/// Converts the raw voxel bytes to `f32`, applying the NIfTI scaling.
fn convert(
    raw: &[u8],
    datatype: NiftiType,
    endian: Endianness,
    slope: f32,
    inter: f32,
) -> Vec<f32> {
    let le = matches!(endian, Endianness::Little);
    macro_rules! conv {
        ($t:ty, $n:expr) => {
            raw.chunks_exact($n)
                .map(|c| {
                    // `chunks_exact($n)` yields slices of exactly `$n` bytes.
                    let mut b = [0u8; $n];
                    b.copy_from_slice(c);
                    (if le {
                        <$t>::from_le_bytes(b)
                    } else {
                        <$t>::from_be_bytes(b)
                    }) as f64
                })
                .collect::<Vec<f64>>()
        };
    }
    let values: Vec<f64> = match datatype {
        NiftiType::Uint8 => raw.iter().map(|&v| f64::from(v)).collect(),
        NiftiType::Int8 => raw.iter().map(|&v| f64::from(v as i8)).collect(),
        NiftiType::Int16 => conv!(i16, 2),
        NiftiType::Uint16 => conv!(u16, 2),
        NiftiType::Int32 => conv!(i32, 4),
        NiftiType::Uint32 => conv!(u32, 4),
        NiftiType::Float32 => conv!(f32, 4),
        NiftiType::Int64 => conv!(i64, 8),
        NiftiType::Uint64 => conv!(u64, 8),
        NiftiType::Float64 => conv!(f64, 8),
        // `read_nifti` refuses every other type before calling this.
        _ => Vec::new(),
    };
    let scale = slope.is_finite() && slope != 0.0 && inter.is_finite();
    let (s, b) = (f64::from(slope), f64::from(inter));
    values
        .into_iter()
        .map(|v| if scale { (v * s + b) as f32 } else { v as f32 })
        .collect()
}

/// Origin and the three axis vectors (spacing included) in NIfTI RAS+ millimetres.
fn placement(path: &Path, h: &NiftiHeader) -> Result<(DVec3, [DVec3; 3]), IoError> {
    let f = |v: f32| f64::from(v);
    if h.sform_code > 0 {
        let (x, y, z) = (h.srow_x, h.srow_y, h.srow_z);
        let origin = DVec3::new(f(x[3]), f(y[3]), f(z[3]));
        let axes = [0, 1, 2].map(|c| DVec3::new(f(x[c]), f(y[c]), f(z[c])));
        if !origin.is_finite() || !axes.iter().all(|a| a.is_finite()) {
            return Err(IoError::parse(
                path,
                FORMAT,
                "the sform has a non-finite entry",
            ));
        }
        return Ok((origin, axes));
    }
    let pix = [f(h.pixdim[1]), f(h.pixdim[2]), f(h.pixdim[3])];
    if !pix.iter().all(|p| p.is_finite() && *p > 0.0) {
        return Err(IoError::parse(
            path,
            FORMAT,
            format!("pixdim {pix:?} mm: each spacing must be positive"),
        ));
    }
    if h.qform_code > 0 {
        let (b, c, d) = (f(h.quatern_b), f(h.quatern_c), f(h.quatern_d));
        let a2 = 1.0 - (b * b + c * c + d * d);
        if !a2.is_finite() || a2 < -1e-6 {
            return Err(IoError::parse(
                path,
                FORMAT,
                format!("the qform quaternion ({b}, {c}, {d}) is not a unit quaternion"),
            ));
        }
        let a = a2.max(0.0).sqrt();
        let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
        // Columns of the rotation (NIfTI-1 standard, nifti1.h).
        let r = [
            DVec3::new(
                a * a + b * b - c * c - d * d,
                2.0 * (b * c + a * d),
                2.0 * (b * d - a * c),
            ),
            DVec3::new(
                2.0 * (b * c - a * d),
                a * a + c * c - b * b - d * d,
                2.0 * (c * d + a * b),
            ),
            DVec3::new(
                2.0 * (b * d + a * c),
                2.0 * (c * d - a * b),
                a * a + d * d - c * c - b * b,
            ),
        ];
        let origin = DVec3::new(f(h.quatern_x), f(h.quatern_y), f(h.quatern_z));
        if !origin.is_finite() {
            return Err(IoError::parse(
                path,
                FORMAT,
                "the qform offset is not finite",
            ));
        }
        return Ok((
            origin,
            [r[0] * pix[0], r[1] * pix[1], r[2] * (qfac * pix[2])],
        ));
    }
    Ok((
        DVec3::ZERO,
        [DVec3::X * pix[0], DVec3::Y * pix[1], DVec3::Z * pix[2]],
    ))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use std::io::Write;

    /// A minimal little-endian NIfTI-1 header (348 bytes) plus 4 extension bytes.
    fn header(dims: [u16; 3], datatype: i16, bitpix: i16) -> Vec<u8> {
        let mut h = vec![0u8; 352];
        h[0..4].copy_from_slice(&348i32.to_le_bytes());
        let dim = [3u16, dims[0], dims[1], dims[2], 1, 1, 1, 1];
        for (i, d) in dim.iter().enumerate() {
            h[40 + 2 * i..42 + 2 * i].copy_from_slice(&d.to_le_bytes());
        }
        h[70..72].copy_from_slice(&datatype.to_le_bytes());
        h[72..74].copy_from_slice(&bitpix.to_le_bytes());
        let pixdim = [1.0f32, 2.0, 3.0, 4.0, 0.0, 0.0, 0.0, 0.0];
        for (i, p) in pixdim.iter().enumerate() {
            h[76 + 4 * i..80 + 4 * i].copy_from_slice(&p.to_le_bytes());
        }
        h[108..112].copy_from_slice(&352f32.to_le_bytes());
        h[112..116].copy_from_slice(&2f32.to_le_bytes()); // scl_slope
        h[116..120].copy_from_slice(&(-10f32).to_le_bytes()); // scl_inter
        h[344..348].copy_from_slice(b"n+1\0");
        h
    }

    #[test]
    fn reads_a_small_file_with_scaling_and_the_fallback_placement() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.nii");
        let mut bytes = header([2, 2, 1], 4, 16);
        for v in [1i16, 2, 3, -4] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        std::fs::File::create(&p)
            .unwrap()
            .write_all(&bytes)
            .unwrap();
        let v = read_nifti(&p).unwrap();
        assert_eq!(v.dims(), [2, 2, 1]);
        assert_eq!(v.spacing_mm(), [2.0, 3.0, 4.0]);
        assert_eq!(v.data(), &[-8.0, -6.0, -4.0, -18.0]);
        // RAS identity → LPS: x and y flip.
        assert_eq!(v.direction().x_axis, DVec3::new(-1.0, 0.0, 0.0));
        assert_eq!(v.direction().y_axis, DVec3::new(0.0, -1.0, 0.0));
    }

    #[test]
    fn the_qform_is_placed_in_lps() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("q.nii");
        let mut bytes = header([1, 1, 2], 2, 8);
        bytes[252..254].copy_from_slice(&1i16.to_le_bytes()); // qform_code: scanner
        // 180° about z: the voxel axes run along -R, -A, +S (that is L, P, S).
        for (at, v) in [
            (256, 0.0f32),
            (260, 0.0),
            (264, 1.0),
            (268, 10.0),
            (272, 20.0),
            (276, 30.0),
        ] {
            bytes[at..at + 4].copy_from_slice(&v.to_le_bytes());
        }
        bytes[76..80].copy_from_slice(&(-1.0f32).to_le_bytes()); // qfac = -1 flips k
        bytes.extend_from_slice(&[1, 2]);
        std::fs::write(&p, &bytes).unwrap();
        let v = read_nifti(&p).unwrap();
        let d = v.direction();
        assert!((d.x_axis - DVec3::X).length() < 1e-6, "{d:?}");
        assert!((d.y_axis - DVec3::Y).length() < 1e-6, "{d:?}");
        assert!((d.z_axis - DVec3::NEG_Z).length() < 1e-6, "{d:?}");
        assert_eq!(v.origin_mm(), DVec3::new(-10.0, -20.0, 30.0));
        assert_eq!(v.spacing_mm(), [2.0, 3.0, 4.0]);
        assert_eq!(v.data(), &[-8.0, -6.0]);
        // An sform, when present, wins over the qform.
        bytes[254..256].copy_from_slice(&1i16.to_le_bytes());
        let srows = [
            [0.0f32, 3.0, 0.0, 1.0],
            [2.0, 0.0, 0.0, 2.0],
            [0.0, 0.0, 4.0, 3.0],
        ];
        for (r, row) in srows.iter().enumerate() {
            for (c, x) in row.iter().enumerate() {
                let at = 280 + 16 * r + 4 * c;
                bytes[at..at + 4].copy_from_slice(&x.to_le_bytes());
            }
        }
        std::fs::write(&p, &bytes).unwrap();
        let v = read_nifti(&p).unwrap();
        let d = v.direction();
        // i runs along +A (LPS -y), j along +R (LPS -x).
        assert!((d.x_axis - DVec3::NEG_Y).length() < 1e-6, "{d:?}");
        assert!((d.y_axis - DVec3::NEG_X).length() < 1e-6, "{d:?}");
        assert_eq!(v.origin_mm(), DVec3::new(-1.0, -2.0, 3.0));
        assert_eq!(v.spacing_mm(), [2.0, 3.0, 4.0]);
    }

    #[test]
    fn a_bad_header_keeps_the_parsers_error_as_its_source() {
        use std::error::Error;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("short.nii");
        std::fs::write(&p, &header([1, 1, 1], 4, 16)[..100]).unwrap();
        let e = read_nifti(&p).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.starts_with(&format!(
                "{} is not a valid NIfTI file: bad header: ",
                p.display()
            )),
            "{msg}"
        );
        let source = e.source().expect("the header parser's error");
        assert!(
            source.downcast_ref::<nifti::NiftiError>().is_some(),
            "{source:?}"
        );
        assert!(msg.contains(&source.to_string()), "{msg}");
    }

    #[test]
    fn an_absurd_size_is_refused_before_allocating() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("huge.nii");
        std::fs::write(&p, header([65535, 65535, 65535], 4, 16)).unwrap();
        let e = read_nifti(&p).unwrap_err();
        assert!(matches!(e, IoError::TooLarge { .. }), "{e}");
        // A size under the cap but more than the file holds is a truncation.
        std::fs::write(&p, header([100, 100, 100], 4, 16)).unwrap();
        let e = read_nifti(&p).unwrap_err().to_string();
        assert!(e.contains("truncated") && e.contains("huge.nii"), "{e}");
    }
}
