//! Reading the real CT data in `../shared/data`: the POPI thorax DICOM series (geometry and HU),
//! the gantry-tilted GE head series (tilt and uneven gaps detected and resampled), the single
//! slice `CT_small.dcm`, the NIfTI files (affine into LPS, masks) and damaged or unusual inputs
//! (truncated files, folders without DICOM, a missing folder, two series in one folder). Each
//! test that needs the data is skipped, with a printed reason, when it is absent.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clem_geom::{DVec3, Volume};
use clem_io::{IoError, list_dicom_series, read_dicom_series, read_nifti};
use clem_testdata::shared;

fn range(v: &[f32]) -> (f32, f32) {
    v.iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        })
}

/// Mean over the box `lo..hi` (voxel indices).
fn box_mean(v: &Volume<f32>, lo: [usize; 3], hi: [usize; 3]) -> f64 {
    let mut sum = 0.0;
    let mut n = 0.0;
    for k in lo[2]..hi[2] {
        for j in lo[1]..hi[1] {
            for i in lo[0]..hi[0] {
                sum += f64::from(*v.get(i, j, k).unwrap());
                n += 1.0;
            }
        }
    }
    sum / n
}

fn assert_one_line_naming(e: &IoError, name: &str) {
    let msg = e.to_string();
    assert!(!msg.contains('\n'), "{msg}");
    assert!(msg.contains(name), "{msg}");
    println!("{msg}");
}

#[test]
fn popi_thorax_geometry_and_hounsfield_units() {
    let Some(dir) = shared("ct/popi-thorax-00") else {
        return;
    };
    let t = std::time::Instant::now();
    let ct = read_dicom_series(&dir, None).unwrap();
    println!("POPI read in {:.2} s", t.elapsed().as_secs_f64());
    let v = &ct.volume;
    assert_eq!(v.dims(), [512, 512, 141]);
    assert_eq!(v.spacing_mm(), [0.9765625, 0.9765625, 2.0]);
    assert!(ct.warnings.is_empty(), "{:?}", ct.warnings);
    assert!(!ct.resampled);
    assert_eq!(ct.modality, "CT");
    // Axial slices, sorted from z = -164.5 to 115.5.
    assert!((v.direction().x_axis - DVec3::X).length() < 1e-9);
    assert!((v.direction().y_axis - DVec3::Y).length() < 1e-9);
    assert!((v.direction().z_axis - DVec3::Z).length() < 1e-9);
    assert!((v.origin_mm().z - -164.5).abs() < 1e-6, "{}", v.origin_mm());
    assert!((v.index_to_world(0.0, 0.0, 140.0).z - 115.5).abs() < 1e-6);
    assert_eq!(ct.slice_positions_mm.len(), 141);
    assert!((ct.slice_positions_mm[0] - -164.5).abs() < 1e-6);
    assert!((ct.slice_positions_mm[140] - 115.5).abs() < 1e-6);
    assert_eq!(ct.files.len(), 141);
    // HU = raw - 1024: from -1024 to about 3000.
    let (lo, hi) = range(v.data());
    assert_eq!(lo, -1024.0);
    assert!((2500.0..3500.0).contains(&hi), "{hi}");
    // Air outside the body (top-left corner) and soft tissue in the mediastinum.
    let air = box_mean(v, [0, 0, 0], [32, 32, 141]);
    assert!((-1030.0..-950.0).contains(&air), "{air}");
    let soft = box_mean(v, [240, 170, 38], [320, 200, 43]);
    assert!((0.0..60.0).contains(&soft), "{soft}");
}

#[test]
fn tilted_series_with_uneven_gaps_is_detected_and_resampled() {
    let Some(dir) = shared("ct/ge-head-tilted") else {
        return;
    };
    let ct = read_dicom_series(&dir, None).unwrap();
    for w in &ct.warnings {
        println!("warning: {w}");
    }
    let has = |s: &str| ct.warnings.iter().any(|w| w.contains(s));
    assert!(has("gantry tilt") && has("18.5°"), "{:?}", ct.warnings);
    assert!(has("uneven slice gaps"), "{:?}", ct.warnings);
    assert!(has("resampled"), "{:?}", ct.warnings);
    assert!(
        has("not DICOM"),
        "the LICENSE file is skipped: {:?}",
        ct.warnings
    );
    assert!(ct.resampled);
    assert_eq!(ct.files.len(), 28);

    let v = &ct.volume;
    let [nx, ny, nz] = v.dims();
    let [sx, sy, sz] = v.spacing_mm();
    println!(
        "tilted: {nx}×{ny}×{nz}, spacing {sx}×{sy}×{sz} mm, origin {}, direction {:?}",
        v.origin_mm(),
        v.direction()
    );
    assert!((sx - 0.48828125).abs() < 1e-4 && (sy - 0.48828125).abs() < 1e-4);
    // The grid is regular along the normal: its first and last planes are the first and last
    // slices, and its step is no larger than the smallest gap.
    let d = &ct.slice_positions_mm;
    let gaps: Vec<f64> = d.windows(2).map(|w| w[1] - w[0]).collect();
    let min_gap = gaps.iter().copied().fold(f64::INFINITY, f64::min);
    let n = v.direction().z_axis;
    assert!((v.origin_mm().dot(n) - d[0]).abs() < 1e-6);
    assert!((v.index_to_world(0.0, 0.0, (nz - 1) as f64).dot(n) - d[27]).abs() < 1e-6);
    assert!(sz <= min_gap + 1e-9);
    // The in-plane grid covers every slice (the tilt shifts them by ~48 mm): wider than 512.
    assert_eq!(nx, 512);
    assert!(ny > 512, "{ny}");

    // The first plane holds exactly the first slice (the in-plane grid is aligned with it);
    // the last plane holds the last slice, interpolated bilinearly in-plane (the tilt shifts
    // it by a fraction of a pixel). Compare with each slice read on its own (a one-slice
    // volume) at the same world positions.
    for (file, k) in [(&ct.files[0], 0usize), (&ct.files[27], nz - 1)] {
        let tmp = tempfile::tempdir().unwrap();
        std::fs::copy(file, tmp.path().join("slice.dcm")).unwrap();
        let one = read_dicom_series(tmp.path(), None).unwrap().volume;
        assert_eq!(one.dims(), [512, 512, 1]);
        let bilinear = |x: f64, y: f64| -> f64 {
            let (x0, y0) = (x.floor() as usize, y.floor() as usize);
            let (fx, fy) = (x - x0 as f64, y - y0 as f64);
            let at = |i: usize, j: usize| f64::from(*one.get(i.min(511), j.min(511), 0).unwrap());
            (at(x0, y0) * (1.0 - fx) + at(x0 + 1, y0) * fx) * (1.0 - fy)
                + (at(x0, y0 + 1) * (1.0 - fx) + at(x0 + 1, y0 + 1) * fx) * fy
        };
        for (a, b) in [
            (5, 5),
            (100, 200),
            (256, 256),
            (500, 500),
            (300, 40),
            (128, 384),
        ] {
            // The output voxel nearest to pixel (a, b) of the slice.
            let idx = v.world_to_index(one.index_to_world(a as f64, b as f64, 0.0));
            assert!((idx.z - k as f64).abs() < 1e-6, "{idx}");
            let (i, j) = (idx.x.round(), idx.y.round());
            if k == 0 {
                assert!(
                    (idx.x - i).abs() < 1e-6 && (idx.y - j).abs() < 1e-6,
                    "{idx}"
                );
            }
            let back = one.world_to_index(v.index_to_world(i, j, k as f64));
            let want = bilinear(back.x, back.y);
            let got = f64::from(*v.get(i as usize, j as usize, k).unwrap());
            assert!(
                (got - want).abs() < 0.05,
                "{got} vs {want} at {a},{b} (plane {k})"
            );
        }
    }
    // Brain and skull inside, air outside.
    let (lo, hi) = range(v.data());
    println!("tilted HU range {lo} .. {hi}");
    assert!(hi > 1000.0 && lo <= -1000.0);
}

#[test]
fn single_slice_is_a_one_slice_volume() {
    let Some(file) = shared("dicom/CT_small.dcm") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    std::fs::copy(&file, tmp.path().join("CT_small.dcm")).unwrap();
    let ct = read_dicom_series(tmp.path(), None).unwrap();
    let v = &ct.volume;
    println!(
        "CT_small: {:?} spacing {:?} origin {} warnings {:?}",
        v.dims(),
        v.spacing_mm(),
        v.origin_mm(),
        ct.warnings
    );
    assert_eq!(v.dims(), [128, 128, 1]);
    assert!((v.spacing_mm()[0] - 0.661468).abs() < 1e-6);
    assert!(ct.warnings.iter().any(|w| w.contains("single slice")));
    let (lo, hi) = range(v.data());
    println!("CT_small HU {lo} .. {hi}");
    assert!(lo < -500.0 && hi > 500.0);
}

#[test]
fn two_series_in_one_folder_are_listed_and_chosen_by_uid() {
    let (Some(small), Some(popi)) = (shared("dicom/CT_small.dcm"), shared("ct/popi-thorax-00"))
    else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    std::fs::copy(&small, tmp.path().join("small.dcm")).unwrap();
    for i in 0..3 {
        let name = format!("00-slice{i:03}.dcm");
        std::fs::copy(popi.join(&name), tmp.path().join(&name)).unwrap();
    }
    std::fs::write(tmp.path().join("notes.txt"), "not DICOM").unwrap();
    let list = list_dicom_series(tmp.path()).unwrap();
    assert_eq!(list.len(), 2, "{list:?}");
    let mut counts: Vec<usize> = list.iter().map(|s| s.slices).collect();
    counts.sort();
    assert_eq!(counts, [1, 3]);
    let e = read_dicom_series(tmp.path(), None).unwrap_err();
    assert!(matches!(e, IoError::NoSuchSeries { .. }));
    for s in &list {
        assert!(e.to_string().contains(&s.uid), "{e}");
    }
    assert_one_line_naming(&e, "2 DICOM series");
    let popi_uid = &list.iter().find(|s| s.slices == 3).unwrap().uid;
    let ct = read_dicom_series(tmp.path(), Some(popi_uid)).unwrap();
    assert_eq!(ct.volume.dims(), [512, 512, 3]);
    assert!(ct.warnings.iter().any(|w| w.contains("other series")));
    let e = read_dicom_series(tmp.path(), Some("1.2.3")).unwrap_err();
    assert_one_line_naming(&e, "no DICOM series with SeriesInstanceUID 1.2.3");
}

#[test]
fn truncated_dicom_file_is_one_line_naming_it() {
    let Some(file) = shared("dicom/CT_small.dcm") else {
        return;
    };
    let bytes = std::fs::read(&file).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("half.dcm"), &bytes[..bytes.len() / 2]).unwrap();
    let e = read_dicom_series(tmp.path(), None).unwrap_err();
    assert_one_line_naming(&e, "half.dcm");
    // Cut inside the header too.
    std::fs::write(tmp.path().join("half.dcm"), &bytes[..400]).unwrap();
    let e = read_dicom_series(tmp.path(), None).unwrap_err();
    assert_one_line_naming(&e, "half.dcm");
}

#[test]
fn folders_without_dicom_and_missing_folders_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("a.txt"), "hello").unwrap();
    std::fs::write(tmp.path().join("b.bin"), [0u8; 500]).unwrap();
    let e = read_dicom_series(tmp.path(), None).unwrap_err();
    assert!(matches!(e, IoError::NoDicom { skipped: 2, .. }), "{e}");
    assert_one_line_naming(&e, "holds no DICOM files (2 other files skipped)");
    let e = list_dicom_series(tmp.path()).unwrap_err();
    assert!(matches!(e, IoError::NoDicom { .. }));
    let missing = tmp.path().join("no-such-folder");
    let e = read_dicom_series(&missing, None).unwrap_err();
    assert!(matches!(e, IoError::Read { .. }));
    assert_one_line_naming(&e, "no-such-folder");
}

#[test]
fn chest_nifti_and_its_masks_are_lps_on_one_grid() {
    let Some(dir) = shared("ct/chest-contrast-crop") else {
        return;
    };
    let ct = read_nifti(dir.join("ct.nii.gz")).unwrap();
    assert_eq!(ct.dims(), [120, 126, 164]);
    assert_eq!(ct.spacing_mm(), [1.5, 1.5, 1.5]);
    // sform (code 2): diag(-1.5, -1.5, 1.5) with offset (71.66, 255.66, 540.2) in RAS, that is
    // the voxel axes run along L, P, S: in LPS the direction is the identity.
    let dir_m = ct.direction();
    assert!((dir_m.x_axis - DVec3::X).length() < 1e-9, "{dir_m:?}");
    assert!((dir_m.y_axis - DVec3::Y).length() < 1e-9, "{dir_m:?}");
    assert!((dir_m.z_axis - DVec3::Z).length() < 1e-9, "{dir_m:?}");
    let o = ct.origin_mm();
    assert!(
        (o - DVec3::new(-71.658203125, -255.658203125, 540.2)).length() < 1e-3,
        "{o}"
    );
    let (lo, hi) = range(ct.data());
    println!("chest CT HU {lo} .. {hi}");
    assert!(
        (-1100.0..=-1000.0).contains(&lo) && hi > 1500.0,
        "{lo} {hi}"
    );
    for mask in [
        "subclavian_artery_left",
        "brachiocephalic_trunk",
        "common_carotid_artery_left",
        "aorta",
    ] {
        let m = read_nifti(dir.join(format!("{mask}.nii.gz"))).unwrap();
        assert_eq!(m.dims(), ct.dims(), "{mask}");
        assert_eq!(m.spacing_mm(), ct.spacing_mm(), "{mask}");
        assert_eq!(m.origin_mm(), ct.origin_mm(), "{mask}");
        assert_eq!(m.direction(), ct.direction(), "{mask}");
        let ones = m.data().iter().filter(|&&x| x == 1.0).count();
        assert!(
            m.data().iter().all(|&x| x == 0.0 || x == 1.0),
            "{mask} not binary"
        );
        assert!(ones > 100, "{mask}: {ones}");
        // The vessels are contrast-filled: bright in the CT.
        let mean_hu: f64 = m
            .data()
            .iter()
            .zip(ct.data())
            .filter(|(mm, _)| **mm == 1.0)
            .map(|(_, h)| f64::from(*h))
            .sum::<f64>()
            / ones as f64;
        println!("{mask}: {ones} voxels, mean CT {mean_hu:.0} HU");
        assert!(mean_hu > 150.0, "{mask}: {mean_hu}");
    }
}

#[test]
fn headsq_nifti_geometry() {
    let Some(file) = shared("ct/headsq/headsq.nii.gz") else {
        return;
    };
    let v = read_nifti(&file).unwrap();
    assert_eq!(v.dims(), [64, 64, 93]);
    let s = v.spacing_mm();
    assert!((s[0] - 3.2).abs() < 1e-6 && (s[1] - 3.2).abs() < 1e-6 && (s[2] - 1.5).abs() < 1e-9);
    // sform (code 2) diag(3.2, 3.2, 1.5) in RAS: i along +R, j along +A, that is -x, -y in LPS.
    let d = v.direction();
    assert!(
        (d.x_axis - DVec3::new(-1.0, 0.0, 0.0)).length() < 1e-9,
        "{d:?}"
    );
    assert!(
        (d.y_axis - DVec3::new(0.0, -1.0, 0.0)).length() < 1e-9,
        "{d:?}"
    );
    assert!((d.z_axis - DVec3::Z).length() < 1e-9, "{d:?}");
    assert!(v.origin_mm().length() < 1e-9);
    let (lo, hi) = range(v.data());
    println!("headsq values {lo} .. {hi}");
    assert!(lo >= 0.0 && hi > 1150.0);
}

#[test]
fn damaged_nifti_files_are_one_line_naming_them() {
    let Some(file) = shared("ct/headsq/headsq.nii.gz") else {
        return;
    };
    let bytes = std::fs::read(&file).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let cut = tmp.path().join("cut.nii.gz");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = read_nifti(&cut).unwrap_err();
    assert_one_line_naming(&e, "cut.nii.gz");
    // A header cut short, and a file that is not NIfTI at all.
    std::fs::write(&cut, &bytes[..100]).unwrap();
    assert_one_line_naming(&read_nifti(&cut).unwrap_err(), "cut.nii.gz");
    let junk = tmp.path().join("junk.nii");
    std::fs::write(&junk, vec![7u8; 600]).unwrap();
    assert_one_line_naming(&read_nifti(&junk).unwrap_err(), "junk.nii");
    assert_one_line_naming(
        &read_nifti(tmp.path().join("absent.nii")).unwrap_err(),
        "absent.nii",
    );
}

#[test]
fn an_unknown_transfer_syntax_is_named() {
    let Some(file) = shared("dicom/CT_small.dcm") else {
        return;
    };
    let mut bytes = std::fs::read(&file).unwrap();
    let from = b"1.2.840.10008.1.2.1\0";
    let at = bytes
        .windows(from.len())
        .position(|w| w == from)
        .expect("CT_small.dcm is Explicit VR Little Endian");
    bytes[at..at + from.len()].copy_from_slice(b"1.2.840.10008.1.2.9\0");
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("odd.dcm"), &bytes).unwrap();
    let e = read_dicom_series(tmp.path(), None).unwrap_err();
    assert_one_line_naming(&e, "odd.dcm");
    assert!(e.to_string().contains("1.2.840.10008.1.2.9"), "{e}");
}

/// Rewrites `CT_small.dcm` (Explicit VR Little Endian) as if its pixel data were JPEG-LS
/// compressed: the transfer syntax becomes JPEG-LS Lossless and the pixel data an encapsulated
/// sequence (an empty offset table and one fragment). This build has no JPEG-LS decoder.
fn as_jpeg_ls(bytes: &[u8]) -> Vec<u8> {
    let find = |pat: &[u8]| bytes.windows(pat.len()).position(|w| w == pat).unwrap();
    let old_ts = b"1.2.840.10008.1.2.1\0";
    let new_ts = b"1.2.840.10008.1.2.4.80";
    let ts_at = find(old_ts);
    let pixel_at = find(&[0xE0, 0x7F, 0x10, 0x00, b'O', b'W']);
    let mut out = bytes[..ts_at].to_vec();
    // The TS element's 2-byte length precedes its value; the group length is at 140..144.
    out[ts_at - 2..ts_at].copy_from_slice(&(new_ts.len() as u16).to_le_bytes());
    let group = u32::from_le_bytes(out[140..144].try_into().unwrap()) + 2;
    out[140..144].copy_from_slice(&group.to_le_bytes());
    out.extend_from_slice(new_ts);
    out.extend_from_slice(&bytes[ts_at + old_ts.len()..pixel_at]);
    out.extend_from_slice(&[
        0xE0, 0x7F, 0x10, 0x00, b'O', b'B', 0, 0, 0xFF, 0xFF, 0xFF, 0xFF,
    ]);
    out.extend_from_slice(&[0xFE, 0xFF, 0x00, 0xE0, 0, 0, 0, 0]);
    out.extend_from_slice(&[0xFE, 0xFF, 0x00, 0xE0]);
    out.extend_from_slice(&1000u32.to_le_bytes());
    out.extend_from_slice(&[0x55; 1000]);
    out.extend_from_slice(&[0xFE, 0xFF, 0xDD, 0xE0, 0, 0, 0, 0]);
    out
}

#[test]
fn an_undecodable_compressed_syntax_is_named() {
    let Some(file) = shared("dicom/CT_small.dcm") else {
        return;
    };
    let bytes = std::fs::read(&file).unwrap();
    assert_eq!(
        &bytes[132..136],
        &[0x02, 0x00, 0x00, 0x00],
        "group length first"
    );
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("jls.dcm"), as_jpeg_ls(&bytes)).unwrap();
    // The header still lists.
    assert_eq!(list_dicom_series(tmp.path()).unwrap()[0].slices, 1);
    let e = read_dicom_series(tmp.path(), None).unwrap_err();
    assert!(
        matches!(e, IoError::UnsupportedTransferSyntax { .. }),
        "{e}"
    );
    assert_one_line_naming(&e, "jls.dcm");
    assert!(e.to_string().contains("JPEG-LS"), "{e}");
    assert!(e.to_string().contains("1.2.840.10008.1.2.4.80"), "{e}");
}

#[test]
fn two_slices_at_one_position_are_refused() {
    let Some(popi) = shared("ct/popi-thorax-00") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    std::fs::copy(popi.join("00-slice000.dcm"), tmp.path().join("a.dcm")).unwrap();
    std::fs::copy(popi.join("00-slice000.dcm"), tmp.path().join("b.dcm")).unwrap();
    std::fs::copy(popi.join("00-slice001.dcm"), tmp.path().join("c.dcm")).unwrap();
    let e = read_dicom_series(tmp.path(), None).unwrap_err();
    assert!(matches!(e, IoError::Series { .. }), "{e}");
    assert_one_line_naming(&e, "same position");
}

#[test]
fn an_absurd_declared_slice_size_is_refused_before_reading_pixels() {
    let Some(file) = shared("dicom/CT_small.dcm") else {
        return;
    };
    let mut bytes = std::fs::read(&file).unwrap();
    for tag in [[0x28u8, 0x00, 0x10, 0x00], [0x28, 0x00, 0x11, 0x00]] {
        let mut head = tag.to_vec();
        head.extend_from_slice(b"US\x02\x00");
        let at = bytes.windows(8).position(|w| w == head.as_slice()).unwrap();
        bytes[at + 8..at + 10].copy_from_slice(&[0xFF, 0xFF]);
    }
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("huge.dcm"), &bytes).unwrap();
    let e = read_dicom_series(tmp.path(), None).unwrap_err();
    assert!(matches!(e, IoError::TooLarge { .. }), "{e}");
    assert_one_line_naming(&e, "declare 4294836225 voxels, more than the limit");
}
