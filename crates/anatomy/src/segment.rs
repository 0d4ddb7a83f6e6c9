use crate::{AnatomyError, components, decimate, marching_cubes, taubin_smooth};
use crate::{TAUBIN_LAMBDA, TAUBIN_MU};
use clem_geom::{DVec3, TriMesh, Volume};
use rayon::prelude::*;

/// How a mask becomes a surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceOptions {
    /// Taubin λ/μ iterations (0: the raw marching-cubes staircase).
    pub smooth_iterations: usize,
    /// Decimate to at most this many triangles (meshopt); `None` keeps every triangle.
    pub target_triangles: Option<usize>,
}

impl Default for SurfaceOptions {
    fn default() -> Self {
        Self {
            smooth_iterations: 10,
            target_triangles: None,
        }
    }
}

/// `true` where `lo <= value < hi`.
pub fn threshold(volume: &Volume<f32>, lo: f64, hi: f64) -> Volume<bool> {
    let mut mask = volume.filled_like(false);
    mask.data_mut()
        .par_iter_mut()
        .zip(volume.data().par_iter())
        .for_each(|(m, &v)| *m = f64::from(v) >= lo && f64::from(v) < hi);
    mask
}

/// Keeps the 6-connected components of `mask` that have at least `min_voxels` voxels and
/// satisfy `keep(component_label)`; returns the mask and how many components were kept.
fn filter_components(
    mask: &Volume<bool>,
    min_voxels: usize,
    keep: impl Fn(u32) -> bool,
) -> (Volume<bool>, usize) {
    let (labels, sizes) = components(mask);
    let wanted: Vec<bool> = std::iter::once(false)
        .chain(
            sizes
                .iter()
                .enumerate()
                .map(|(c, &s)| s >= min_voxels && keep(c as u32 + 1)),
        )
        .collect();
    let mut out = mask.filled_like(false);
    out.data_mut()
        .par_iter_mut()
        .zip(labels.data().par_iter())
        .for_each(|(o, &l)| *o = wanted[l as usize]);
    (out, wanted.iter().filter(|&&w| w).count())
}

/// The number of voxels in `volume_mm3` at this volume's voxel size (at least 1).
pub fn voxels_in(volume: &Volume<bool>, volume_mm3: f64) -> usize {
    let [sx, sy, sz] = volume.spacing_mm();
    ((volume_mm3 / (sx * sy * sz)).ceil() as usize).max(1)
}

/// Bone by hysteresis: the components of `low_hu <= HU` inside `inside` that contain cortical
/// bone (`HU >= seed_hu`) and are at least `min_voxels` large. Contrast-filled vessels reach
/// 150–400 HU but not the 700–1500 HU of cortex, so a vessel that does not touch bone is left
/// out (the paper separated them by hand); a vessel touching bone is removed by giving its
/// label mask as `exclude`.
pub fn bone_mask(
    ct: &Volume<f32>,
    inside: &Volume<bool>,
    low_hu: f64,
    seed_hu: f64,
    min_voxels: usize,
    exclude: Option<&Volume<bool>>,
) -> (Volume<bool>, usize) {
    let mut candidate = threshold(ct, low_hu, f64::INFINITY);
    and_in_place(&mut candidate, inside);
    if let Some(exclude) = exclude {
        candidate
            .data_mut()
            .par_iter_mut()
            .zip(exclude.data().par_iter())
            .for_each(|(c, &e)| *c = *c && !e);
    }
    let (labels, _) = components(&candidate);
    let mut seeded = vec![false; labels.data().iter().max().map_or(0, |&m| m as usize) + 1];
    for (&l, &hu) in labels.data().iter().zip(ct.data()) {
        if l != 0 && f64::from(hu) >= seed_hu {
            seeded[l as usize] = true;
        }
    }
    filter_components(&candidate, min_voxels, |c| seeded[c as usize])
}

/// Lung: air (`HU < air_hu`) inside the filled body mask, in components of at least
/// `min_voxels` (the two lungs and the large airways).
pub fn lung_mask(
    ct: &Volume<f32>,
    body: &Volume<bool>,
    air_hu: f64,
    min_voxels: usize,
) -> (Volume<bool>, usize) {
    let mut air = threshold(ct, f64::NEG_INFINITY, air_hu);
    and_in_place(&mut air, body);
    filter_components(&air, min_voxels, |_| true)
}

/// `a &= b`, voxel by voxel (same grid).
fn and_in_place(a: &mut Volume<bool>, b: &Volume<bool>) {
    a.data_mut()
        .par_iter_mut()
        .zip(b.data().par_iter())
        .for_each(|(x, &y)| *x = *x && y);
}

/// One 6-neighbour erosion (`grow = false`) or dilation restricted to `limit` (`grow = true`).
fn step(mask: &Volume<bool>, grow: bool, limit: Option<&Volume<bool>>) -> Volume<bool> {
    let [nx, ny, nz] = mask.dims();
    let d = mask.data();
    let mut out = mask.filled_like(false);
    out.data_mut()
        .par_chunks_mut(nx * ny)
        .enumerate()
        .for_each(|(k, slice)| {
            for j in 0..ny {
                for i in 0..nx {
                    let v = i + nx * (j + ny * k);
                    let nbrs = [
                        (i > 0).then(|| v - 1),
                        (i + 1 < nx).then(|| v + 1),
                        (j > 0).then(|| v - nx),
                        (j + 1 < ny).then(|| v + nx),
                        (k > 0).then(|| v - nx * ny),
                        (k + 1 < nz).then(|| v + nx * ny),
                    ];
                    slice[i + nx * j] = if grow {
                        (d[v] || nbrs.iter().flatten().any(|&w| d[w]))
                            && limit.is_none_or(|l| l.data()[v])
                    } else {
                        // Beyond the volume's edge counts as inside, so the body is not eaten
                        // away where the scan cuts it.
                        d[v] && nbrs.iter().flatten().all(|&w| d[w])
                    };
                }
            }
        });
    out
}

/// Detaches what touches the body through a bridge thinner than about `2 × radius_voxels`
/// (the scanner table, a cushion, an arm resting on the side): erode `radius_voxels` times,
/// keep the largest component, then dilate as often again without leaving `mask`.
pub fn open_largest(mask: &Volume<bool>, radius_voxels: usize) -> Volume<bool> {
    let mut core = mask.clone();
    for _ in 0..radius_voxels {
        core = step(&core, false, None);
    }
    let (labels, sizes) = components(&core);
    let Some(largest) = sizes
        .iter()
        .enumerate()
        .max_by_key(|&(_, &s)| s)
        .map(|(c, _)| c as u32 + 1)
    else {
        return mask.filled_like(false);
    };
    for (c, &l) in core.data_mut().iter_mut().zip(labels.data()) {
        *c = l == largest;
    }
    for _ in 0..radius_voxels {
        core = step(&core, true, Some(mask));
    }
    core
}

/// The voxel of `mask` deepest inside it (the last to survive repeated erosion), nearest the
/// mask's centroid among those; `None` for an empty mask. A point inside a vessel's lumen.
pub fn deepest_point(mask: &Volume<bool>) -> Option<DVec3> {
    let [nx, ny, _] = mask.dims();
    let mut current = mask.clone();
    loop {
        let next = step(&current, false, None);
        if !next.data().iter().any(|&b| b) {
            break;
        }
        current = next;
    }
    let voxels: Vec<DVec3> = current
        .data()
        .iter()
        .enumerate()
        .filter(|&(_, &b)| b)
        .map(|(v, _)| {
            current.index_to_world(
                (v % nx) as f64,
                ((v / nx) % ny) as f64,
                (v / (nx * ny)) as f64,
            )
        })
        .collect();
    let centroid = voxels.iter().sum::<DVec3>() / voxels.len().max(1) as f64;
    voxels.into_iter().min_by(|a, b| {
        a.distance_squared(centroid)
            .total_cmp(&b.distance_squared(centroid))
    })
}

/// The voxel of `mask` furthest along `direction` (e.g. +z: the most superior point, the lung
/// apex), in world mm; `None` for an empty mask.
pub fn extreme_point(mask: &Volume<bool>, direction: DVec3) -> Option<DVec3> {
    let [nx, ny, _] = mask.dims();
    mask.data()
        .iter()
        .enumerate()
        .filter(|&(_, &b)| b)
        .map(|(v, _)| {
            mask.index_to_world(
                (v % nx) as f64,
                ((v / nx) % ny) as f64,
                (v / (nx * ny)) as f64,
            )
        })
        .max_by(|a, b| a.dot(direction).total_cmp(&b.dot(direction)))
}

/// Resamples a mask from another grid onto `like`'s grid (nearest voxel; outside is `false`).
pub fn resample_nearest(mask: &Volume<bool>, like: &Volume<bool>) -> Volume<bool> {
    let [nx, ny, _] = like.dims();
    let [mx, my, mz] = mask.dims();
    let mut out = like.filled_like(false);
    out.data_mut()
        .par_iter_mut()
        .enumerate()
        .for_each(|(v, o)| {
            let p = like.index_to_world(
                (v % nx) as f64,
                ((v / nx) % ny) as f64,
                (v / (nx * ny)) as f64,
            );
            let q = mask.world_to_index(p).round();
            if q.min_element() >= 0.0 && q.x < mx as f64 && q.y < my as f64 && q.z < mz as f64 {
                *o = mask.data()[q.x as usize + mx * (q.y as usize + my * q.z as usize)];
            }
        });
    out
}

/// The closed surface of a mask: padded by one empty voxel on every side (so a mask touching
/// the volume's edge still gives a closed surface), blurred with a small binomial kernel (so
/// that the 0.5 level crosses between voxels and the surface has no voxel terraces), marched
/// at 0.5, Taubin-smoothed and decimated as `options` say. World coordinates, outward normals.
///
/// Voxel masks for tissues: thresholds, hysteresis for bone, air inside the body for lung,
/// morphological opening for the body, and the surface of a mask as a smooth, decimated mesh.
pub fn mask_surface(
    mask: &Volume<bool>,
    options: &SurfaceOptions,
) -> Result<TriMesh, AnatomyError> {
    if !mask.data().iter().any(|&b| b) {
        return Err(AnatomyError::BadOption("the mask is empty".to_owned()));
    }
    let [nx, ny, nz] = mask.dims();
    let (px, py) = (nx + 2, ny + 2);
    let mut levels = vec![0.0f32; px * py * (nz + 2)];
    for (v, &m) in mask.data().iter().enumerate() {
        if m {
            let (i, j, k) = (v % nx, (v / nx) % ny, v / (nx * ny));
            levels[(i + 1) + px * ((j + 1) + py * (k + 1))] = 1.0;
        }
    }
    blur_binomial(&mut levels, [px, py, nz + 2]);
    let origin = mask.index_to_world(-1.0, -1.0, -1.0);
    let padded = Volume::with_direction(
        [px, py, nz + 2],
        mask.spacing_mm(),
        origin,
        mask.direction(),
        levels,
    )?;
    let mut mesh = marching_cubes(&padded, 0.5)?;
    if options.smooth_iterations > 0 {
        mesh = taubin_smooth(&mesh, options.smooth_iterations, TAUBIN_LAMBDA, TAUBIN_MU)?;
    }
    if let Some(target) = options.target_triangles {
        mesh = decimate(&mesh, target)?;
    }
    Ok(mesh)
}

/// Two passes of the [1, 2, 1] / 4 filter along each axis (a binomial approximation of a
/// Gaussian of σ = 1 voxel), in place on an x-fastest grid. Edges are clamped.
fn blur_binomial(data: &mut [f32], dims: [usize; 3]) {
    let [nx, ny, nz] = dims;
    let strides = [1, nx, nx * ny];
    let mut line = Vec::new();
    for (axis, &stride) in strides.iter().enumerate() {
        let n = dims[axis];
        if n < 3 {
            continue;
        }
        let starts: Vec<usize> = (0..nx * ny * nz)
            .filter(|&v| (v / stride) % n == 0)
            .collect();
        for _ in 0..2 {
            for &start in &starts {
                line.clear();
                line.extend((0..n).map(|k| data[start + k * stride]));
                for k in 0..n {
                    let a = line[k.saturating_sub(1)];
                    let c = line[(k + 1).min(n - 1)];
                    data[start + k * stride] = 0.25 * a + 0.5 * line[k] + 0.25 * c;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize, f: impl Fn(DVec3) -> bool) -> Volume<bool> {
        let data = (0..n * n * n)
            .map(|v| {
                f(DVec3::new(
                    (v % n) as f64,
                    ((v / n) % n) as f64,
                    (v / (n * n)) as f64,
                ))
            })
            .collect();
        Volume::new([n; 3], [1.0; 3], DVec3::ZERO, data).unwrap()
    }

    #[test]
    fn opening_detaches_a_table_touching_the_body() {
        // A body ball resting on a table slab through a 2-voxel neck.
        let body = |p: DVec3| p.distance(DVec3::new(20.0, 20.0, 22.0)) <= 12.0;
        let neck = |p: DVec3| (p.x - 20.0).abs() < 1.0 && (p.y - 20.0).abs() < 1.0 && p.z < 12.0;
        let table = |p: DVec3| p.z <= 2.0 && p.x > 4.0 && p.x < 40.0;
        let mask = grid(44, |p| body(p) || neck(p) || table(p));
        let opened = open_largest(&mask, 3);
        let expected = grid(44, body);
        let wrong = opened
            .data()
            .iter()
            .zip(expected.data())
            .filter(|(a, b)| a != b)
            .count();
        let table_left = (0..44 * 44 * 3).filter(|&v| opened.data()[v]).count();
        assert_eq!(table_left, 0);
        // The ball comes back except for a few voxels at its surface and the neck's stub.
        let ball = expected.data().iter().filter(|&&b| b).count();
        assert!(wrong * 100 < ball * 2, "{wrong} of {ball} voxels differ");
    }

    #[test]
    fn hysteresis_keeps_bone_and_drops_a_contrast_vessel() {
        // A bone rod (cortex 1200 HU, marrow 300 HU) and a separate vessel at 250 HU.
        let n = 40;
        let ct_data: Vec<f32> = (0..n * n * n)
            .map(|v| {
                let p = DVec3::new((v % n) as f64, ((v / n) % n) as f64, (v / (n * n)) as f64);
                let rod = ((p.y - 10.0).powi(2) + (p.z - 20.0).powi(2)).sqrt();
                let vessel = ((p.y - 28.0).powi(2) + (p.z - 20.0).powi(2)).sqrt();
                if rod < 3.0 {
                    300.0
                } else if rod < 5.0 {
                    1200.0
                } else if vessel < 4.0 {
                    250.0
                } else {
                    40.0
                }
            })
            .collect();
        let ct = Volume::new([n; 3], [1.0; 3], DVec3::ZERO, ct_data).unwrap();
        let inside = ct.filled_like(true);
        let (bone, kept) = bone_mask(&ct, &inside, 200.0, 600.0, 10, None);
        assert_eq!(kept, 1);
        let at = |x: usize, y: usize, z: usize| bone.data()[x + n * (y + n * z)];
        assert!(at(20, 10, 20), "marrow kept");
        assert!(!at(20, 28, 20), "vessel dropped");
    }

    #[test]
    fn deepest_point_is_on_the_axis_of_a_tube() {
        let tube = grid(30, |p| {
            ((p.y - 15.0).powi(2) + (p.z - 12.0).powi(2)).sqrt() <= 5.0 && p.x > 3.0 && p.x < 26.0
        });
        let p = deepest_point(&tube).unwrap();
        assert!(
            (p.y - 15.0).abs() <= 1.0 && (p.z - 12.0).abs() <= 1.0,
            "{p}"
        );
    }

    #[test]
    fn surface_of_a_mask_touching_the_edge_is_closed() {
        let ball = grid(20, |p| p.distance(DVec3::new(0.0, 10.0, 10.0)) <= 7.0);
        let mesh = mask_surface(&ball, &SurfaceOptions::default()).unwrap();
        // Closed: every edge is shared by exactly two triangles.
        let mut edges = std::collections::HashMap::new();
        for t in mesh.triangles() {
            for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        assert!(edges.values().all(|&c| c == 2));
    }
}
