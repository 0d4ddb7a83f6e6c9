//! Placing a series' decoded slices into one volume: the geometry they share, their order
//! along the slice normal, the checks of their spacing (gantry tilt, uneven gaps, a single
//! slice), and the [`CtVolume`], resampled onto a regular grid where the slices do not form
//! one.

use super::header::SliceHeader;
use super::resample::{self, Stack};
use super::{CtVolume, FILL_HU, FORMAT};
use crate::IoError;
use crate::volume::MAX_VOXELS;
use clem_geom::{DMat3, DVec3, Volume};
use std::path::Path;

/// How many times more voxels a resampled grid may have than its slices. The gantry-tilted
/// GE head series (18.5°, gaps 1.1 to 7 mm) grows 5.8 times.
const MAX_RESAMPLE_GROWTH: f64 = 32.0;

/// Largest difference between two slices' orientation cosines, or pixel spacings (mm), that
/// still counts as the same.
const SAME_GEOMETRY: f64 = 1e-4;

/// Slices closer than this along the normal, mm, lie at one position.
const SAME_POSITION_MM: f64 = 1e-3;

/// The geometry every slice of a series shares.
#[derive(Debug, Clone, Copy)]
struct Frame {
    rows: usize,
    cols: usize,
    /// Spacing along `i` (between columns) and `j` (between rows), mm.
    sx: f64,
    sy: f64,
    /// Row cosine (`i`), column cosine (`j`), normal (`k`), orthonormal.
    r: DVec3,
    c: DVec3,
    n: DVec3,
}

/// A slice's position (ImagePositionPatient), mm; [`frame_of`] checked every slice has one.
fn position(h: &SliceHeader) -> DVec3 {
    h.position.unwrap_or(DVec3::ZERO)
}

/// Places decoded slices (`images[s]` belongs to `slices[s]`, HU, `i` fastest) into a volume:
/// checks, sorts, detects tilt and uneven gaps, and resamples where needed.
pub(super) fn assemble(
    folder: &Path,
    series_uid: String,
    slices: Vec<SliceHeader>,
    images: Vec<Vec<f32>>,
    mut warnings: Vec<String>,
) -> Result<CtVolume, IoError> {
    let frame = frame_of(folder, &slices)?;
    check_pixel_counts(&frame, &slices, &images)?;
    let (slices, images) = sort_along_normal(frame.n, slices, images);
    let d: Vec<f64> = slices.iter().map(|h| position(h).dot(frame.n)).collect();
    check_distinct_positions(folder, &slices, &d)?;
    // One slice has no gap to measure: its k spacing is its SliceThickness.
    let single_slice_mm =
        (slices.len() == 1).then(|| single_slice_spacing(&slices[0], &mut warnings));
    let tilted = detect_tilt(&frame, &slices, &mut warnings);
    let uneven = detect_uneven_gaps(&d, &mut warnings);
    let (volume, resampled) = if tilted || uneven {
        let volume = resampled_volume(folder, &frame, &slices, &images, &d, &mut warnings)?;
        (volume, true)
    } else {
        let sz = single_slice_mm.unwrap_or_else(|| mean_gap(&d));
        let volume = regular_volume(folder, &frame, position(&slices[0]), sz, images)?;
        (volume, false)
    };
    Ok(CtVolume {
        volume,
        series_uid,
        description: slices[0].description.clone(),
        modality: slices[0].modality.clone(),
        files: slices.iter().map(|h| h.path.clone()).collect(),
        slice_positions_mm: d,
        resampled,
        warnings,
    })
}

/// The geometry of the first slice, after checking that every slice is a single frame with
/// a position and the first one's orientation, pixel spacing and size.
fn frame_of(folder: &Path, slices: &[SliceHeader]) -> Result<Frame, IoError> {
    let first = &slices[0];
    let iop = first
        .orientation
        .ok_or_else(|| missing(first, "ImageOrientationPatient"))?;
    let ps = first
        .pixel_spacing
        .ok_or_else(|| missing(first, "PixelSpacing"))?;
    let rows = first.rows.ok_or_else(|| missing(first, "Rows"))?;
    let cols = first.cols.ok_or_else(|| missing(first, "Columns"))?;
    for h in slices {
        check_like_first(folder, h, first, iop, ps, (rows, cols))?;
    }
    let (r, c, n) = orthonormal(first, iop)?;
    Ok(Frame {
        rows: rows as usize,
        cols: cols as usize,
        sx: ps[1],
        sy: ps[0],
        r,
        c,
        n,
    })
}

/// The error for a slice without a valid `what`.
fn missing(h: &SliceHeader, what: &str) -> IoError {
    IoError::series(
        &h.path,
        format!("has no valid {what}; cannot place the slice"),
    )
}

/// Checks that slice `h` is one frame with a position, and has the orientation `iop`, pixel
/// spacing `ps` (mm) and size `(rows, cols)` of the `first`.
fn check_like_first(
    folder: &Path,
    h: &SliceHeader,
    first: &SliceHeader,
    iop: [f64; 6],
    ps: [f64; 2],
    (rows, cols): (u32, u32),
) -> Result<(), IoError> {
    if h.frames != 1 {
        return Err(IoError::series(
            &h.path,
            format!(
                "is a multi-frame object ({} frames); only single-frame slices are read",
                h.frames
            ),
        ));
    }
    h.position
        .ok_or_else(|| missing(h, "ImagePositionPatient"))?;
    let o = h
        .orientation
        .ok_or_else(|| missing(h, "ImageOrientationPatient"))?;
    if o.iter()
        .zip(iop)
        .any(|(a, b)| (a - b).abs() > SAME_GEOMETRY)
    {
        return Err(IoError::series(
            folder,
            format!(
                "slices have different orientations ({} has {o:?}, {} has {iop:?}); they do not form one volume",
                h.path.display(),
                first.path.display()
            ),
        ));
    }
    let p = h.pixel_spacing.ok_or_else(|| missing(h, "PixelSpacing"))?;
    if (p[0] - ps[0]).abs() > SAME_GEOMETRY || (p[1] - ps[1]).abs() > SAME_GEOMETRY {
        return Err(IoError::series(
            folder,
            format!(
                "slices have different pixel spacings ({} has {p:?}, {} has {ps:?})",
                h.path.display(),
                first.path.display()
            ),
        ));
    }
    if h.rows != Some(rows) || h.cols != Some(cols) {
        return Err(IoError::series(
            folder,
            format!(
                "slices have different sizes ({} is {:?}×{:?}, {} is {rows}×{cols})",
                h.path.display(),
                h.rows,
                h.cols,
                first.path.display()
            ),
        ));
    }
    Ok(())
}

/// The row cosine, column cosine and normal of ImageOrientationPatient `iop`, made
/// orthonormal; refused unless they are two orthogonal unit vectors to within 1 %.
fn orthonormal(first: &SliceHeader, iop: [f64; 6]) -> Result<(DVec3, DVec3, DVec3), IoError> {
    let r = DVec3::new(iop[0], iop[1], iop[2]);
    let c = DVec3::new(iop[3], iop[4], iop[5]);
    let (lr, lc) = (r.length(), c.length());
    if (lr - 1.0).abs() > 1e-2 || (lc - 1.0).abs() > 1e-2 || (r.dot(c) / (lr * lc)).abs() > 1e-2 {
        return Err(IoError::series(
            &first.path,
            format!("ImageOrientationPatient {iop:?} is not two orthogonal unit vectors"),
        ));
    }
    // Gram–Schmidt: the stored cosines are rounded to a few decimals.
    let r = r / lr;
    let c = (c - r * r.dot(c)).normalize();
    Ok((r, c, r.cross(c)))
}

/// Refuses a slice whose decoded pixels are not `cols × rows`.
fn check_pixel_counts(
    frame: &Frame,
    slices: &[SliceHeader],
    images: &[Vec<f32>],
) -> Result<(), IoError> {
    let (rows, cols) = (frame.rows, frame.cols);
    match slices
        .iter()
        .zip(images)
        .find(|(_, img)| img.len() != rows * cols)
    {
        Some((h, img)) => Err(IoError::parse(
            &h.path,
            FORMAT,
            format!("pixel data holds {} pixels, not {cols}×{rows}", img.len()),
        )),
        None => Ok(()),
    }
}

/// The slices and their images sorted by position along the normal `n`, then by
/// InstanceNumber.
fn sort_along_normal(
    n: DVec3,
    slices: Vec<SliceHeader>,
    images: Vec<Vec<f32>>,
) -> (Vec<SliceHeader>, Vec<Vec<f32>>) {
    let mut pairs: Vec<(SliceHeader, Vec<f32>)> = slices.into_iter().zip(images).collect();
    pairs.sort_by(|(a, _), (b, _)| {
        position(a)
            .dot(n)
            .total_cmp(&position(b).dot(n))
            .then(a.instance.cmp(&b.instance))
    });
    pairs.into_iter().unzip()
}

/// Refuses two slices at one position along the normal (`d`, mm, ascending): two
/// acquisitions in one series.
fn check_distinct_positions(
    folder: &Path,
    slices: &[SliceHeader],
    d: &[f64],
) -> Result<(), IoError> {
    for (dd, hh) in d.windows(2).zip(slices.windows(2)) {
        if dd[1] - dd[0] < SAME_POSITION_MM {
            return Err(IoError::series(
                folder,
                format!(
                    "{} and {} lie at the same position along the slice normal ({:.3} mm); two acquisitions in one series are not read",
                    hh[0].path.display(),
                    hh[1].path.display(),
                    dd[0]
                ),
            ));
        }
    }
    Ok(())
}

/// The k spacing of a one-slice volume, mm: its SliceThickness, or 1 mm; says which.
fn single_slice_spacing(slice: &SliceHeader, warnings: &mut Vec<String>) -> f64 {
    let thickness = slice.slice_thickness;
    let sz = thickness.unwrap_or(1.0);
    warnings.push(format!(
        "a single slice: a one-slice volume with k spacing {sz} mm ({})",
        if thickness.is_some() {
            "its SliceThickness"
        } else {
            "no SliceThickness; 1 mm assumed"
        }
    ));
    sz
}

/// Whether the slices (sorted) step off the normal by more than 5 % of a pixel in the plane
/// (a gantry tilt); says by what angle and shift.
fn detect_tilt(frame: &Frame, slices: &[SliceHeader], warnings: &mut Vec<String>) -> bool {
    let n = frame.n;
    let p0 = position(&slices[0]);
    let max_shift = slices
        .iter()
        .map(|h| {
            let v = position(h) - p0;
            (v - n * v.dot(n)).length()
        })
        .fold(0.0, f64::max);
    let tilted = max_shift > 0.05 * frame.sx.min(frame.sy);
    if tilted {
        let step = position(&slices[slices.len() - 1]) - p0;
        let angle = (step.dot(n) / step.length())
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
        warnings.push(format!(
            "gantry tilt: the slice positions step at {angle:.1}° to the slice normal (in-plane shift up to {max_shift:.1} mm)"
        ));
    }
    tilted
}

/// The mean gap between the positions `d` along the normal, mm (NaN for one slice).
fn mean_gap(d: &[f64]) -> f64 {
    (d[d.len() - 1] - d[0]) / (d.len() - 1) as f64
}

/// Whether the gaps between the positions `d` (mm, ascending) differ by more than 1 % of
/// their mean or 0.01 mm; says from what to what.
fn detect_uneven_gaps(d: &[f64], warnings: &mut Vec<String>) -> bool {
    let (min_gap, max_gap) = resample::gap_range(d);
    let uneven = max_gap - min_gap > (0.01 * mean_gap(d)).max(0.01);
    if uneven {
        warnings.push(format!(
            "uneven slice gaps along the normal: {min_gap:.2} to {max_gap:.2} mm"
        ));
    }
    uneven
}

/// The slices as they are: the first at `origin`, `sz` mm apart along the normal.
fn regular_volume(
    folder: &Path,
    frame: &Frame,
    origin: DVec3,
    sz: f64,
    images: Vec<Vec<f32>>,
) -> Result<Volume<f32>, IoError> {
    let dims = [frame.cols, frame.rows, images.len()];
    let data = images.into_iter().flatten().collect();
    let direction = DMat3::from_cols(frame.r, frame.c, frame.n);
    Volume::with_direction(dims, [frame.sx, frame.sy, sz], origin, direction, data)
        .map_err(|source| invalid(folder, source))
}

/// The slices resampled onto a regular orthogonal grid along the normal (see
/// [`resample`]); refuses a grid of more than [`MAX_RESAMPLE_GROWTH`] times the slices' voxels
/// or [`MAX_VOXELS`]; says how it resampled.
fn resampled_volume(
    folder: &Path,
    frame: &Frame,
    slices: &[SliceHeader],
    images: &[Vec<f32>],
    d: &[f64],
    warnings: &mut Vec<String>,
) -> Result<Volume<f32>, IoError> {
    let Frame {
        rows,
        cols,
        sx,
        sy,
        r,
        c,
        n,
    } = *frame;
    let corners: Vec<[f64; 2]> = slices
        .iter()
        .map(|h| [position(h).dot(r), position(h).dot(c)])
        .collect();
    let stack = Stack {
        cols,
        rows,
        spacing_mm: [sx, sy],
        images,
        corners_mm: &corners,
        depths_mm: d,
    };
    // The grid may be larger than the slices (tilt widens it, a small gap deepens it) but
    // not by more than MAX_RESAMPLE_GROWTH, nor beyond MAX_VOXELS.
    let input_voxels = slices.len() as f64 * rows as f64 * cols as f64;
    let limit = (input_voxels * MAX_RESAMPLE_GROWTH).min(MAX_VOXELS as f64);
    let grid = resample::grid_for(&stack, limit)
        .map_err(|dims| too_large(folder, dims, limit, input_voxels, d))?;
    let (data, filled) = resample::resample(&stack, &grid, FILL_HU);
    let [nx, ny, nz] = grid.dims;
    let [u_min, v_min, d0] = grid.origin_mm;
    let dz = grid.spacing_mm[2];
    warnings.push(format!(
        "resampled by linear interpolation between slices onto a regular {nx}×{ny}×{nz} grid along the slice normal, spacing {sx:.4}×{sy:.4}×{dz:.3} mm; {filled} voxels ({:.1} %) outside every slice set to {FILL_HU} HU",
        100.0 * filled as f64 / grid.voxels() as f64
    ));
    let origin = r * u_min + c * v_min + n * d0;
    let direction = DMat3::from_cols(r, c, n);
    Volume::with_direction(grid.dims, grid.spacing_mm, origin, direction, data)
        .map_err(|source| invalid(folder, source))
}

/// The error for a volume the geometry crate refuses.
fn invalid(folder: &Path, source: clem_geom::VolumeError) -> IoError {
    IoError::InvalidVolume {
        path: folder.to_path_buf(),
        source,
    }
}

/// The error for a resampled grid of `dims` voxels (counted in `f64`) beyond `limit`, for
/// slices of `input_voxels` at positions `d` (mm).
fn too_large(folder: &Path, dims: [f64; 3], limit: f64, input_voxels: f64, d: &[f64]) -> IoError {
    let n = |x: f64| {
        if x < 1e12 {
            format!("{x:.0}")
        } else {
            format!("{x:.2e}")
        }
    };
    let (min_gap, max_gap) = resample::gap_range(d);
    IoError::TooLarge {
        path: folder.to_path_buf(),
        reason: format!(
            "the resampled grid {}×{}×{} exceeds the limit of {} voxels ({MAX_RESAMPLE_GROWTH}× \
             the {} voxels of the slices, at most {MAX_VOXELS}): the slices lie far apart or \
             their gaps are very uneven ({min_gap:.3} to {max_gap:.3} mm)",
            n(dims[0]),
            n(dims[1]),
            n(dims[2]),
            n(limit),
            n(input_voxels)
        ),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use std::path::PathBuf;

    /// A synthetic slice header: `cols`×`rows`, spacing (row, column) = (sy, sx).
    fn header(name: &str, position: DVec3, iop: [f64; 6], rows: u32, cols: u32) -> SliceHeader {
        SliceHeader {
            path: PathBuf::from(name),
            series_uid: "1.2.3".into(),
            description: String::new(),
            modality: "CT".into(),
            instance: None,
            position: Some(position),
            orientation: Some(iop),
            pixel_spacing: Some([0.5, 0.25]),
            slice_thickness: Some(1.0),
            rows: Some(rows),
            cols: Some(cols),
            frames: 1,
            bits_allocated: Some(16),
            native: true,
            file_len: 1 << 20,
        }
    }

    /// A linear function of world position: linear interpolation must reproduce it exactly.
    fn field(p: DVec3) -> f32 {
        (3.0 * p.x - 2.0 * p.y + 5.0 * p.z + 7.0) as f32
    }

    /// Pixels of a slice sampled from `field`.
    fn image(h: &SliceHeader) -> Vec<f32> {
        let iop = h.orientation.unwrap();
        let r = DVec3::new(iop[0], iop[1], iop[2]);
        let c = DVec3::new(iop[3], iop[4], iop[5]);
        let p0 = h.position.unwrap();
        let (rows, cols) = (h.rows.unwrap() as usize, h.cols.unwrap() as usize);
        let mut out = Vec::new();
        for j in 0..rows {
            for i in 0..cols {
                out.push(field(p0 + r * (i as f64 * 0.25) + c * (j as f64 * 0.5)));
            }
        }
        out
    }

    #[test]
    fn a_tilted_unevenly_spaced_series_is_resampled_exactly_for_a_linear_field() {
        // Oblique orientation (rotated about x by 20°), slices stepping along world z
        // (a gantry tilt) with gaps 1, 1, 2.5 along z, given out of order.
        let a = 20f64.to_radians();
        let iop = [1.0, 0.0, 0.0, 0.0, a.cos(), -a.sin()];
        let zs = [0.0, 1.0, 2.0, 4.5];
        let mut slices: Vec<SliceHeader> = zs
            .iter()
            .enumerate()
            .map(|(s, &z)| header(&format!("s{s}.dcm"), DVec3::new(-3.0, 5.0, z), iop, 6, 8))
            .collect();
        slices.swap(0, 2);
        let images = slices.iter().map(image).collect();
        let ct = assemble(
            Path::new("synthetic"),
            "1.2.3".into(),
            slices,
            images,
            vec![],
        )
        .unwrap();
        assert!(ct.resampled);
        let has = |s: &str| ct.warnings.iter().any(|w| w.contains(s));
        assert!(
            has("gantry tilt") && has("20.0°") && has("uneven"),
            "{:?}",
            ct.warnings
        );
        let v = &ct.volume;
        let n = v.direction().z_axis;
        let d = &ct.slice_positions_mm;
        assert!((d[3] - d[0] - 4.5 * a.cos()).abs() < 1e-9, "{d:?}");
        assert!(v.spacing_mm()[2] <= a.cos() + 1e-9);
        assert!((v.origin_mm().dot(n) - d[0]).abs() < 1e-9);
        let [nx, ny, nz] = v.dims();
        assert!((v.index_to_world(0.0, 0.0, (nz - 1) as f64).dot(n) - d[3]).abs() < 1e-9);
        assert_eq!(nx, 8);
        assert!(ny > 6);
        let mut inside = 0;
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let got = *v.get(i, j, k).unwrap();
                    if got == FILL_HU {
                        continue;
                    }
                    let want = field(v.index_to_world(i as f64, j as f64, k as f64));
                    assert!((got - want).abs() < 1e-3, "{got} vs {want} at {i},{j},{k}");
                    inside += 1;
                }
            }
        }
        assert!(inside > nx * 4 * nz, "{inside}");
    }

    #[test]
    fn a_regular_series_is_not_resampled_and_mixed_orientations_are_refused() {
        let iop = [0.0, 1.0, 0.0, 0.0, 0.0, -1.0]; // sagittal
        let slices: Vec<SliceHeader> = (0..3)
            .map(|s| {
                header(
                    &format!("s{s}.dcm"),
                    DVec3::new(2.0 - s as f64 * 1.5, 0.0, 0.0),
                    iop,
                    2,
                    3,
                )
            })
            .collect();
        let images: Vec<Vec<f32>> = slices.iter().map(image).collect();
        let ct = assemble(
            Path::new("f"),
            "u".into(),
            slices.clone(),
            images.clone(),
            vec![],
        )
        .unwrap();
        assert!(!ct.resampled && ct.warnings.is_empty(), "{:?}", ct.warnings);
        let v = &ct.volume;
        assert_eq!(v.dims(), [3, 2, 3]);
        assert_eq!(v.spacing_mm(), [0.25, 0.5, 1.5]);
        // Normal = row × column = (0,1,0) × (0,0,-1) = (-1, 0, 0): k runs towards -x.
        assert!((v.direction().z_axis - DVec3::NEG_X).length() < 1e-12);
        assert!((v.origin_mm() - DVec3::new(2.0, 0.0, 0.0)).length() < 1e-12);
        for k in 0..3 {
            let want = field(v.index_to_world(2.0, 1.0, k as f64));
            assert!((v.get(2, 1, k).unwrap() - want).abs() < 1e-4);
        }
        let mut bad = slices;
        bad[1].orientation = Some([1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        let e = assemble(Path::new("f"), "u".into(), bad, images, vec![]).unwrap_err();
        assert!(e.to_string().contains("different orientations"), "{e}");
    }
}
