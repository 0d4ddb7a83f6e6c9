//! Resampling a stack of parallel image slices onto a regular grid: plain numerics on arrays,
//! in the slices' own plane coordinates (`u` along a row, `v` down a column, `depth` along the
//! normal, all mm), knowing nothing of DICOM.
//!
//! The grid covers the in-plane union of all slices and contains the first slice's pixels
//! exactly; its first and last planes pass through the first and last slices, with a spacing no
//! larger than the smallest gap. Each grid plane interpolates linearly between the two slices
//! around it, each sampled bilinearly; a voxel outside either slice keeps the fill value.

use rayon::prelude::*;

/// How far (in pixels or grid steps) a coordinate may lie past an edge and still count as on it.
const EPS: f64 = 1e-6;

/// Parallel slices of one size, placed in common plane coordinates.
#[derive(Debug, Clone, Copy)]
pub(super) struct Stack<'a> {
    /// Pixels per row.
    pub cols: usize,
    /// Rows per slice.
    pub rows: usize,
    /// Spacing between columns (along `u`) and between rows (along `v`), mm.
    pub spacing_mm: [f64; 2],
    /// Each slice's pixels, `cols × rows`, `u` fastest.
    pub images: &'a [Vec<f32>],
    /// Each slice's first pixel in the plane, `[u, v]`, mm.
    pub corners_mm: &'a [[f64; 2]],
    /// Each slice's position along the normal, mm, strictly ascending; at least two.
    pub depths_mm: &'a [f64],
}

/// A regular grid in plane coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Grid {
    /// Voxels along `u`, `v` and the normal.
    pub dims: [usize; 3],
    /// `[u, v, depth]` of voxel `(0, 0, 0)`, mm.
    pub origin_mm: [f64; 3],
    /// Spacing along `u`, `v` and the normal, mm.
    pub spacing_mm: [f64; 3],
}

impl Grid {
    /// Number of voxels.
    pub fn voxels(&self) -> usize {
        self.dims.iter().product()
    }
}

/// The smallest and largest gap between neighbouring depths, mm (`(∞, 0)` for fewer than two).
pub(super) fn gap_range(depths_mm: &[f64]) -> (f64, f64) {
    depths_mm
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold((f64::INFINITY, 0.0), |(lo, hi), g| (lo.min(g), hi.max(g)))
}

/// The grid for `stack` (see the module docs), or, when it would have more than `max_voxels`
/// voxels (or its size is not a number, from coordinates beyond `f64`), its voxel counts along
/// `u`, `v` and the normal as `f64` (they may be beyond any `usize`).
pub(super) fn grid_for(stack: &Stack, max_voxels: f64) -> Result<Grid, [f64; 3]> {
    let [sx, sy] = stack.spacing_mm;
    let corners = stack.corners_mm;
    let d = stack.depths_mm;
    let (u0, v0) = (corners[0][0], corners[0][1]);
    let lowest = |axis: usize| {
        corners
            .iter()
            .map(|p| p[axis])
            .fold(f64::INFINITY, f64::min)
    };
    let highest = |axis: usize| {
        corners
            .iter()
            .map(|p| p[axis])
            .fold(f64::NEG_INFINITY, f64::max)
    };
    // Start at or before every slice, a whole number of pixels before the first slice's.
    let u_min = u0 - ((u0 - lowest(0)) / sx - EPS).ceil().max(0.0) * sx;
    let v_min = v0 - ((v0 - lowest(1)) / sy - EPS).ceil().max(0.0) * sy;
    let u_max = highest(0) + (stack.cols - 1) as f64 * sx;
    let v_max = highest(1) + (stack.rows - 1) as f64 * sy;
    // Counted in f64 and checked before they become sizes: slices far apart, or a tiny gap
    // beside a large one, give counts beyond any usize (or NaN).
    let nx = ((u_max - u_min) / sx - EPS).ceil().max(0.0) + 1.0;
    let ny = ((v_max - v_min) / sy - EPS).ceil().max(0.0) + 1.0;
    let length = d[d.len() - 1] - d[0];
    let (min_gap, _) = gap_range(d);
    let steps = (length / min_gap - EPS).ceil().max(1.0);
    let nz = steps + 1.0;
    let total = nx * ny * nz;
    if total.is_nan() || total > max_voxels {
        return Err([nx, ny, nz]);
    }
    // Each count is a whole number ≥ 1 and their product is at most `max_voxels`.
    Ok(Grid {
        dims: [nx as usize, ny as usize, nz as usize],
        origin_mm: [u_min, v_min, d[0]],
        spacing_mm: [sx, sy, length / steps],
    })
}

/// Bilinear sample of slice `s` at plane coordinates `(u, v)` mm; `None` outside it.
fn sample(stack: &Stack, s: usize, u: f64, v: f64) -> Option<f32> {
    let (cols, rows) = (stack.cols, stack.rows);
    let x = (u - stack.corners_mm[s][0]) / stack.spacing_mm[0];
    let y = (v - stack.corners_mm[s][1]) / stack.spacing_mm[1];
    let (x_end, y_end) = ((cols - 1) as f64, (rows - 1) as f64);
    if !(x >= -EPS && y >= -EPS && x <= x_end + EPS && y <= y_end + EPS) {
        return None;
    }
    let (x, y) = (x.clamp(0.0, x_end), y.clamp(0.0, y_end));
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(cols - 1), (y0 + 1).min(rows - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let img = &stack.images[s];
    let at = |i: usize, j: usize| img[i + cols * j];
    let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
    let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
    Some(top * (1.0 - fy) + bottom * fy)
}

/// Samples `stack` on `grid` (planes in parallel), `u` fastest; voxels outside the slices
/// around their plane are `fill`. Returns the samples and how many voxels were filled.
pub(super) fn resample(stack: &Stack, grid: &Grid, fill: f32) -> (Vec<f32>, usize) {
    let [nx, ny, _] = grid.dims;
    let [u_min, v_min, d0] = grid.origin_mm;
    let [sx, sy, dz] = grid.spacing_mm;
    let d = stack.depths_mm;
    let mut data = vec![fill; grid.voxels()];
    let filled = data
        .par_chunks_mut(nx * ny)
        .enumerate()
        .map(|(k, plane)| {
            let dk = d0 + k as f64 * dz;
            // Neighbouring slices a ≤ dk ≤ a + 1.
            let a = d
                .partition_point(|&x| x <= dk)
                .saturating_sub(1)
                .min(d.len() - 2);
            let t = ((dk - d[a]) / (d[a + 1] - d[a])).clamp(0.0, 1.0);
            let t32 = t as f32;
            let mut filled = 0;
            for j in 0..ny {
                let v = v_min + j as f64 * sy;
                for i in 0..nx {
                    let u = u_min + i as f64 * sx;
                    // A slice with no weight need not cover the voxel.
                    let va = if t < 1.0 - 1e-9 {
                        sample(stack, a, u, v)
                    } else {
                        Some(0.0)
                    };
                    let vb = if t > 1e-9 {
                        sample(stack, a + 1, u, v)
                    } else {
                        Some(0.0)
                    };
                    match (va, vb) {
                        (Some(x), Some(y)) => plane[i + nx * j] = x * (1.0 - t32) + y * t32,
                        _ => filled += 1,
                    }
                }
            }
            filled
        })
        .sum();
    (data, filled)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    /// Three 2×1 slices, 1 mm pixels, at depths 0, 1 and 3 mm (uneven); the last shifted by
    /// half a pixel along `u`. Worked by hand:
    /// - grid: `u` from 0 to 1.5 mm needs 3 columns (0, 1, 2 mm), 1 row, and the 3 mm depth
    ///   at the 1 mm smallest gap 4 planes (0, 1, 2, 3 mm);
    /// - depth 0 and 1: slices 0 and 1 as they are (`u` = 2 lies outside both);
    /// - depth 2, halfway between slices 1 and 2: only `u` = 1 lies in both (slice 2 covers
    ///   0.5 to 1.5 mm, where it reads 40 + 0.5·(60 − 40) = 50 at `u` = 1): (30 + 50) / 2 = 40;
    /// - depth 3: slice 2 alone, 50 at `u` = 1.
    #[test]
    fn an_uneven_shifted_stack_matches_the_hand_computed_grid() {
        let images = [vec![0.0, 10.0], vec![20.0, 30.0], vec![40.0, 60.0]];
        let stack = Stack {
            cols: 2,
            rows: 1,
            spacing_mm: [1.0, 1.0],
            images: &images,
            corners_mm: &[[0.0, 0.0], [0.0, 0.0], [0.5, 0.0]],
            depths_mm: &[0.0, 1.0, 3.0],
        };
        assert_eq!(gap_range(stack.depths_mm), (1.0, 2.0));
        let grid = grid_for(&stack, 1e6).unwrap();
        assert_eq!(
            grid,
            Grid {
                dims: [3, 1, 4],
                origin_mm: [0.0, 0.0, 0.0],
                spacing_mm: [1.0, 1.0, 1.0],
            }
        );
        const F: f32 = -1.0;
        let (data, filled) = resample(&stack, &grid, F);
        #[rustfmt::skip]
        let want = [
            0.0, 10.0, F,
            20.0, 30.0, F,
            F, 40.0, F,
            F, 50.0, F,
        ];
        assert_eq!(data, want);
        assert_eq!(filled, 6);
        // 12 voxels do not fit a limit of 11.
        assert_eq!(grid_for(&stack, 11.0), Err([3.0, 1.0, 4.0]));
    }
}
