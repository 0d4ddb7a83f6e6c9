//! Connected components of voxel masks, and the body mask whose surface is the skin.

use clem_geom::Volume;
use rayon::prelude::*;

/// Labels the 6-connected components of `mask` (voxels that are `true`): `0` outside the mask,
/// `1..=n` inside, numbered in scan order. Returns the labels and each component's voxel count
/// (`sizes[c - 1]` for label `c`).
pub fn components(mask: &Volume<bool>) -> (Volume<u32>, Vec<usize>) {
    let [nx, ny, nz] = mask.dims();
    let data = mask.data();
    let mut labels = mask.filled_like(0u32);
    let mut sizes = Vec::new();
    let mut stack = Vec::new();
    for start in 0..data.len() {
        if !data[start] || labels.data()[start] != 0 {
            continue;
        }
        // Fits: more than u32::MAX components would take more voxels than memory holds.
        let label = sizes.len() as u32 + 1;
        let mut size = 0usize;
        labels.data_mut()[start] = label;
        stack.push(start);
        while let Some(v) = stack.pop() {
            size += 1;
            let (i, j, k) = (v % nx, (v / nx) % ny, v / (nx * ny));
            let mut visit = |w: usize| {
                if data[w] && labels.data()[w] == 0 {
                    labels.data_mut()[w] = label;
                    stack.push(w);
                }
            };
            if i > 0 {
                visit(v - 1);
            }
            if i + 1 < nx {
                visit(v + 1);
            }
            if j > 0 {
                visit(v - nx);
            }
            if j + 1 < ny {
                visit(v + nx);
            }
            if k > 0 {
                visit(v - nx * ny);
            }
            if k + 1 < nz {
                visit(v + nx * ny);
            }
        }
        sizes.push(size);
    }
    (labels, sizes)
}

/// The body of a CT: the voxels above `level_hu` (−300 HU separates tissue from air), reduced to
/// the largest connected component (which drops the scanner table, clothing and other objects
/// not touching the body), with every cavity that the body encloses in its axial (k) slice filled
/// (lungs, airways, bowel gas). Its surface is the skin (open where the scan cuts the body).
pub fn body_mask(ct: &Volume<f32>, level_hu: f64) -> Volume<bool> {
    let tissue = ct.filled_like(false);
    let mut tissue = tissue;
    for (t, &hu) in tissue.data_mut().iter_mut().zip(ct.data()) {
        *t = f64::from(hu) > level_hu;
    }
    let (labels, sizes) = components(&tissue);
    let largest = sizes
        .iter()
        .enumerate()
        .max_by_key(|&(_, &s)| s)
        .map(|(c, _)| c as u32 + 1);
    let mut body = ct.filled_like(false);
    if let Some(largest) = largest {
        for (b, &l) in body.data_mut().iter_mut().zip(labels.data()) {
            *b = l == largest;
        }
    }
    // Fill, slice by slice, the air not connected to the slice's border: the lungs and airways
    // are enclosed by the body in every axial slice, even where a scan's field of view cuts
    // them at its first or last slice (which a 3D fill would take for outside air).
    let [nx, ny, nz] = body.dims();
    let plane = nx * ny;
    body.data_mut()
        .par_chunks_mut(plane)
        .for_each(|slice| fill_enclosed_2d(slice, nx, ny));
    debug_assert_eq!(body.len(), plane * nz);
    body
}

/// Sets to `true` every `false` pixel of an `nx × ny` slice that is not 4-connected to the
/// slice's border through `false` pixels.
fn fill_enclosed_2d(slice: &mut [bool], nx: usize, ny: usize) {
    let mut outside = vec![false; slice.len()];
    let mut stack: Vec<usize> = (0..slice.len())
        .filter(|&v| {
            let (i, j) = (v % nx, v / nx);
            (i == 0 || j == 0 || i + 1 == nx || j + 1 == ny) && !slice[v]
        })
        .collect();
    for &v in &stack {
        outside[v] = true;
    }
    while let Some(v) = stack.pop() {
        let (i, j) = (v % nx, v / nx);
        let mut visit = |w: usize| {
            if !slice[w] && !outside[w] {
                outside[w] = true;
                stack.push(w);
            }
        };
        if i > 0 {
            visit(v - 1);
        }
        if i + 1 < nx {
            visit(v + 1);
        }
        if j > 0 {
            visit(v - nx);
        }
        if j + 1 < ny {
            visit(v + nx);
        }
    }
    for (p, &o) in slice.iter_mut().zip(&outside) {
        *p = *p || !o;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clem_geom::DVec3;

    fn ball(n: usize, centre: DVec3, r: f64) -> impl Fn(usize) -> bool {
        move |v| {
            let p = DVec3::new((v % n) as f64, ((v / n) % n) as f64, (v / (n * n)) as f64);
            p.distance(centre) <= r
        }
    }

    #[test]
    fn counts_separate_blobs() {
        let n = 30;
        let a = ball(n, DVec3::splat(8.0), 5.0);
        let b = ball(n, DVec3::new(22.0, 22.0, 20.0), 4.0);
        let data: Vec<bool> = (0..n * n * n).map(|v| a(v) || b(v)).collect();
        let expected_a = (0..n * n * n).filter(|&v| a(v)).count();
        let mask = Volume::new([n, n, n], [1.0; 3], DVec3::ZERO, data).unwrap();
        let (labels, sizes) = components(&mask);
        assert_eq!(sizes.len(), 2);
        assert_eq!(sizes[0], expected_a);
        assert_eq!(labels.data()[8 + n * (8 + n * 8)], 1);
        assert_eq!(labels.data()[22 + n * (22 + n * 20)], 2);
    }

    #[test]
    fn body_drops_the_table_and_fills_the_lungs() {
        // A 'body' ball of tissue (40 HU) with an air 'lung' inside, and a separate 'table'
        // slab below it.
        let n = 40;
        let body = ball(n, DVec3::splat(20.0), 12.0);
        let lung = ball(n, DVec3::new(20.0, 20.0, 22.0), 5.0);
        let data: Vec<f32> = (0..n * n * n)
            .map(|v| {
                let k = v / (n * n);
                if lung(v) {
                    -850.0
                } else if body(v) || k <= 2 {
                    40.0
                } else {
                    -1000.0
                }
            })
            .collect();
        let ct = Volume::new([n, n, n], [1.0; 3], DVec3::ZERO, data).unwrap();
        let mask = body_mask(&ct, -300.0);
        for v in 0..n * n * n {
            assert_eq!(mask.data()[v], body(v), "voxel {v}");
        }
    }
}
