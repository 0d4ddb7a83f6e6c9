//! Writing a [`Volume`] as a NIfTI-1 single file (`.nii`, or `.nii.gz` gzip-compressed, by
//! the file name's extension), little-endian, with both the sform and the qform set from the
//! volume's placement (`sform_code = qform_code = 1`, scanner coordinates).
//!
//! The volume is in patient LPS millimetres; NIfTI world coordinates are RAS+, so x and y of
//! the origin and of every axis direction are negated (the inverse of [`read_nifti`]'s
//! conversion), and [`read_nifti`](super::read_nifti) gives back the same dims, spacing,
//! origin, direction and values (to `f32` precision in the header).
//!
//! [`read_nifti`]: super::read_nifti

use crate::IoError;
use crate::file::write_atomically;
use clem_geom::{DMat3, DVec3, Volume};
use flate2::Compression;
use flate2::write::GzEncoder;
use std::io::Write;
use std::path::Path;

/// Format name used in error messages.
const FORMAT: &str = "NIfTI";

/// A sample type that a NIfTI-1 file stores as it is.
trait Sample: Copy {
    /// NIfTI `datatype` code.
    const DATATYPE: i16;
    /// Bits per voxel.
    const BITPIX: i16;
    /// Appends the little-endian bytes of `self`.
    fn put(self, out: &mut Vec<u8>);
}

impl Sample for f32 {
    const DATATYPE: i16 = 16;
    const BITPIX: i16 = 32;
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
}

impl Sample for u8 {
    const DATATYPE: i16 = 2;
    const BITPIX: i16 = 8;
    fn put(self, out: &mut Vec<u8>) {
        out.push(self);
    }
}

/// Writes a CT (or any `f32` volume) as NIfTI-1 `FLOAT32`, atomically.
///
/// `.nii.gz` (any case) is gzip-compressed, `.nii` is not; any other extension is refused
/// with [`IoError::UnknownExtension`]. A dimension over 32767 (the header's limit) is refused
/// with [`IoError::Unrepresentable`]; a failed write leaves nothing at `path`.
pub fn write_nifti_f32(path: impl AsRef<Path>, volume: &Volume<f32>) -> Result<(), IoError> {
    write_nifti(path.as_ref(), volume)
}

/// Writes a label map or mask as NIfTI-1 `UINT8`, atomically (see [`write_nifti_f32`]).
pub fn write_nifti_u8(path: impl AsRef<Path>, volume: &Volume<u8>) -> Result<(), IoError> {
    write_nifti(path.as_ref(), volume)
}

/// Whether `path` asks for gzip; refuses extensions other than `.nii` and `.nii.gz`.
fn gzipped(path: &Path) -> Result<bool, IoError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if name.ends_with(".nii.gz") {
        Ok(true)
    } else if name.ends_with(".nii") {
        Ok(false)
    } else {
        Err(IoError::UnknownExtension {
            path: path.to_path_buf(),
            expected: ".nii or .nii.gz",
        })
    }
}

fn write_nifti<T: Sample>(path: &Path, volume: &Volume<T>) -> Result<(), IoError> {
    let gz = gzipped(path)?;
    let header = header::<T>(path, volume)?;
    let mut bytes = Vec::with_capacity(header.len() + volume.len() * (T::BITPIX as usize / 8));
    bytes.extend_from_slice(&header);
    for &v in volume.data() {
        v.put(&mut bytes);
    }
    write_atomically(path, |out| {
        if gz {
            let mut enc = GzEncoder::new(out, Compression::new(6));
            enc.write_all(&bytes)?;
            enc.finish()?;
            Ok(())
        } else {
            out.write_all(&bytes)
        }
    })
}

/// The 348-byte header and the 4-byte extension flag (no extensions): the data starts at 352.
fn header<T: Sample>(path: &Path, volume: &Volume<T>) -> Result<Vec<u8>, IoError> {
    let dims = volume.dims();
    let mut dim = [1i16; 8];
    dim[0] = 3;
    for (c, &n) in dims.iter().enumerate() {
        dim[c + 1] = i16::try_from(n).map_err(|_| IoError::Unrepresentable {
            path: path.to_path_buf(),
            format: FORMAT,
            reason: format!("dimensions {dims:?}: NIfTI-1 holds at most 32767 per axis"),
        })?;
    }
    let spacing = volume.spacing_mm();
    let lps_to_ras = |v: DVec3| DVec3::new(-v.x, -v.y, v.z);
    let d = volume.direction();
    let axes = [d.x_axis, d.y_axis, d.z_axis].map(lps_to_ras);
    let origin = lps_to_ras(volume.origin_mm());

    // The qform: a proper rotation and qfac = ±1 for the handedness.
    let rot = DMat3::from_cols(axes[0], axes[1], axes[2]);
    let qfac = if rot.determinant() < 0.0 { -1.0 } else { 1.0 };
    let proper = DMat3::from_cols(axes[0], axes[1], axes[2] * qfac);
    let [_, b, c, dq] = quaternion(proper);

    let mut h = vec![0u8; 352];
    let mut put = |at: usize, bytes: &[u8]| h[at..at + bytes.len()].copy_from_slice(bytes);
    put(0, &348i32.to_le_bytes());
    for (i, v) in dim.iter().enumerate() {
        put(40 + 2 * i, &v.to_le_bytes());
    }
    put(70, &T::DATATYPE.to_le_bytes());
    put(72, &T::BITPIX.to_le_bytes());
    let pixdim = [
        qfac as f32,
        spacing[0] as f32,
        spacing[1] as f32,
        spacing[2] as f32,
        0.0,
        0.0,
        0.0,
        0.0,
    ];
    for (i, v) in pixdim.iter().enumerate() {
        put(76 + 4 * i, &v.to_le_bytes());
    }
    put(108, &352f32.to_le_bytes()); // vox_offset
    put(112, &1f32.to_le_bytes()); // scl_slope
    put(116, &0f32.to_le_bytes()); // scl_inter
    put(123, &[2]); // xyzt_units: millimetres
    put(148, b"clem"); // descrip
    put(252, &1i16.to_le_bytes()); // qform_code: scanner
    put(254, &1i16.to_le_bytes()); // sform_code: scanner
    for (i, v) in [b, c, dq, origin.x, origin.y, origin.z].iter().enumerate() {
        put(256 + 4 * i, &(*v as f32).to_le_bytes());
    }
    for r in 0..3 {
        let row = [
            axes[0][r] * spacing[0],
            axes[1][r] * spacing[1],
            axes[2][r] * spacing[2],
            origin[r],
        ];
        for (c, v) in row.iter().enumerate() {
            // `+ 0.0` turns the −0 of a negated zero into 0.
            put(280 + 16 * r + 4 * c, &((*v + 0.0) as f32).to_le_bytes());
        }
    }
    put(344, b"n+1\0");
    Ok(h)
}

/// The unit quaternion `[a, b, c, d]` (a ≥ 0) of a rotation matrix (nifti1_io's
/// `mat44_to_quatern`).
fn quaternion(r: DMat3) -> [f64; 4] {
    // r(i, j): row i, column j.
    let m = |i: usize, j: usize| r.col(j)[i];
    let trace = m(0, 0) + m(1, 1) + m(2, 2) + 1.0;
    let q = if trace > 0.5 {
        let a = 0.5 * trace.sqrt();
        [
            a,
            0.25 * (m(2, 1) - m(1, 2)) / a,
            0.25 * (m(0, 2) - m(2, 0)) / a,
            0.25 * (m(1, 0) - m(0, 1)) / a,
        ]
    } else {
        let xd = 1.0 + m(0, 0) - (m(1, 1) + m(2, 2));
        let yd = 1.0 + m(1, 1) - (m(0, 0) + m(2, 2));
        let zd = 1.0 + m(2, 2) - (m(0, 0) + m(1, 1));
        if xd > 1.0 {
            let b = 0.5 * xd.sqrt();
            [
                0.25 * (m(2, 1) - m(1, 2)) / b,
                b,
                0.25 * (m(0, 1) + m(1, 0)) / b,
                0.25 * (m(0, 2) + m(2, 0)) / b,
            ]
        } else if yd > 1.0 {
            let c = 0.5 * yd.sqrt();
            [
                0.25 * (m(0, 2) - m(2, 0)) / c,
                0.25 * (m(0, 1) + m(1, 0)) / c,
                c,
                0.25 * (m(1, 2) + m(2, 1)) / c,
            ]
        } else {
            let d = 0.5 * zd.sqrt();
            [
                0.25 * (m(1, 0) - m(0, 1)) / d,
                0.25 * (m(0, 2) + m(2, 0)) / d,
                0.25 * (m(1, 2) + m(2, 1)) / d,
                d,
            ]
        }
    };
    if q[0] < 0.0 { q.map(|v| -v) } else { q }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::read_nifti;

    fn assert_same_geometry<T, U>(a: &Volume<T>, b: &Volume<U>) {
        assert_eq!(a.dims(), b.dims());
        for c in 0..3 {
            assert!((a.spacing_mm()[c] - b.spacing_mm()[c]).abs() < 1e-5);
        }
        assert!(
            (a.origin_mm() - b.origin_mm()).length() < 1e-4,
            "{} {}",
            a.origin_mm(),
            b.origin_mm()
        );
        let (da, db) = (a.direction(), b.direction());
        for c in 0..3 {
            assert!((da.col(c) - db.col(c)).length() < 1e-5, "{da:?} {db:?}");
        }
    }

    /// A rotated, reflected, anisotropic volume with a recognisable ramp of values.
    fn sample() -> Volume<f32> {
        let dims = [5, 4, 3];
        let (s, c) = (0.3f64.sin(), 0.3f64.cos());
        // Rotation about z with the k axis flipped (a reflection: qfac = −1).
        let direction = DMat3::from_cols(
            DVec3::new(c, s, 0.0),
            DVec3::new(-s, c, 0.0),
            DVec3::new(0.0, 0.0, -1.0),
        );
        let data = (0..60).map(|n| n as f32 * 1.5 - 1000.0).collect();
        Volume::with_direction(
            dims,
            [0.8, 1.25, 2.5],
            DVec3::new(-120.5, 33.0, 7.25),
            direction,
            data,
        )
        .unwrap()
    }

    #[test]
    fn round_trip_f32_plain_and_gzip() {
        let dir = tempfile::tempdir().unwrap();
        let v = sample();
        for name in ["a.nii", "a.nii.gz", "B.NII.GZ"] {
            let p = dir.path().join(name);
            write_nifti_f32(&p, &v).unwrap();
            let back = read_nifti(&p).unwrap();
            assert_same_geometry(&v, &back);
            assert_eq!(back.data(), v.data(), "{name}");
            let raw = std::fs::read(&p).unwrap();
            assert_eq!(
                raw[..2] == [0x1f, 0x8b],
                name.to_lowercase().ends_with(".gz")
            );
        }
    }

    #[test]
    fn round_trip_u8_and_the_qform_alone() {
        let dir = tempfile::tempdir().unwrap();
        let f = sample();
        let labels = f.filled_like(0u8);
        let mut labels = labels;
        for (n, v) in labels.data_mut().iter_mut().enumerate() {
            *v = (n % 9) as u8;
        }
        let p = dir.path().join("l.nii");
        write_nifti_u8(&p, &labels).unwrap();
        let back = read_nifti(&p).unwrap();
        assert_same_geometry(&labels, &back);
        let want: Vec<f32> = labels.data().iter().map(|&v| f32::from(v)).collect();
        assert_eq!(back.data(), &want[..]);
        // With the sform switched off the reader places the volume by the qform: the same.
        let mut raw = std::fs::read(&p).unwrap();
        raw[254..256].copy_from_slice(&0i16.to_le_bytes());
        std::fs::write(&p, &raw).unwrap();
        let by_qform = read_nifti(&p).unwrap();
        assert_same_geometry(&labels, &by_qform);
        // And for the identity direction (RAS 180° about z).
        let id = Volume::new([2, 2, 2], [1.0; 3], DVec3::new(1.0, 2.0, 3.0), vec![7u8; 8]).unwrap();
        write_nifti_u8(&p, &id).unwrap();
        let mut raw = std::fs::read(&p).unwrap();
        raw[254..256].copy_from_slice(&0i16.to_le_bytes());
        std::fs::write(&p, &raw).unwrap();
        assert_same_geometry(&id, &read_nifti(&p).unwrap());
    }

    #[test]
    fn bad_extension_and_missing_folder_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let v = sample();
        let e = write_nifti_f32(dir.path().join("a.img"), &v).unwrap_err();
        assert!(matches!(e, IoError::UnknownExtension { .. }), "{e}");
        let e = write_nifti_f32(dir.path().join("no/such/a.nii"), &v)
            .unwrap_err()
            .to_string();
        assert!(e.contains("does not exist"), "{e}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
