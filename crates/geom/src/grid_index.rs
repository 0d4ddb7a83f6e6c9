//! A uniform spatial hash grid over points, for radius queries.

use crate::GeomError;
use glam::DVec3;
use rustc_hash::FxHashMap;
use std::ops::Range;
use std::sync::Arc;

/// Buckets points into cubic cells of side `cell_mm`, stored as one array sorted by cell (the
/// indices and a copy of the points, so a cell is scanned contiguously) with a range per
/// occupied cell. The points in their own order are shared with the caller when it hands over
/// an `Arc` (a mesh's [`crate::TriMesh::shared_positions`]), not copied.
///
/// A query for all points within `r` of `c` looks up the cells of the `(2⌈r/cell⌉+1)³` block
/// around `c` that the sphere reaches and tests only the points in them, so with `cell` a
/// fraction of `r` its cost is proportional to the number of points near `c` and independent
/// of how many points the set holds elsewhere.
#[derive(Debug, Clone)]
pub struct SpatialGrid {
    cell_mm: f64,
    cells: FxHashMap<[i32; 3], (u32, u32)>,
    /// Point indices sorted by cell.
    order: Vec<u32>,
    /// `points[order[k]]`, in the same order.
    sorted: Vec<DVec3>,
    points: Arc<[DVec3]>,
}

impl SpatialGrid {
    /// Indexes `points` (mm) with cells of side `cell_mm`; a slice is copied, an `Arc` shared.
    pub fn new(points: impl Into<Arc<[DVec3]>>, cell_mm: f64) -> Result<Self, GeomError> {
        let points: Arc<[DVec3]> = points.into();
        if !(cell_mm.is_finite() && cell_mm > 0.0) {
            return Err(GeomError::BadLength {
                name: "spatial grid cell size",
                value: cell_mm,
            });
        }
        crate::error::check_points(&points)?;
        let mut keyed: Vec<([i32; 3], u32)> = points
            .iter()
            .enumerate()
            // Fits in u32: checked above.
            .map(|(i, &p)| (cell_of(p, cell_mm), i as u32))
            .collect();
        keyed.sort_unstable();
        let mut cells = FxHashMap::default();
        let mut start = 0usize;
        while start < keyed.len() {
            let key = keyed[start].0;
            let end = start + keyed[start..].partition_point(|(k, _)| *k == key);
            cells.insert(key, (start as u32, end as u32));
            start = end;
        }
        let order: Vec<u32> = keyed.into_iter().map(|(_, i)| i).collect();
        Ok(Self {
            cell_mm,
            cells,
            sorted: order.iter().map(|&i| points[i as usize]).collect(),
            order,
            points,
        })
    }

    /// Cell side, mm.
    pub fn cell_mm(&self) -> f64 {
        self.cell_mm
    }

    /// The indexed points, mm, in their own order (shared).
    pub fn points(&self) -> &Arc<[DVec3]> {
        &self.points
    }

    /// Appends to `out` the index of every point `p` with [`SpatialGrid::reaches`]`(center,
    /// radius_mm, p)` (in no particular order). A non-finite or negative radius finds nothing.
    pub fn within(&self, center: DVec3, radius_mm: f64, out: &mut Vec<u32>) {
        self.visit_cells(center, radius_mm, |range, all_inside| {
            if all_inside {
                out.extend_from_slice(&self.order[range]);
            } else {
                for (&p, &i) in self.sorted[range.clone()].iter().zip(&self.order[range]) {
                    if Self::reaches(center, radius_mm, p) {
                        out.push(i);
                    }
                }
            }
        });
    }

    /// As [`SpatialGrid::within`], appending each point found to `points` beside its index in
    /// `ids` (read from a copy of the points kept in cell order, so mostly contiguous copies).
    pub fn within_points(
        &self,
        center: DVec3,
        radius_mm: f64,
        ids: &mut Vec<u32>,
        points: &mut Vec<DVec3>,
    ) {
        self.visit_cells(center, radius_mm, |range, all_inside| {
            if all_inside {
                ids.extend_from_slice(&self.order[range.clone()]);
                points.extend_from_slice(&self.sorted[range]);
            } else {
                for (&p, &i) in self.sorted[range.clone()].iter().zip(&self.order[range]) {
                    if Self::reaches(center, radius_mm, p) {
                        ids.push(i);
                        points.push(p);
                    }
                }
            }
        });
    }

    /// Whether a query at `center` with `radius_mm` finds a point at `p`: the one predicate
    /// every query uses, `|p − center|² ≤ radius²`, for callers that must agree with it exactly.
    #[inline]
    pub fn reaches(center: DVec3, radius_mm: f64, p: DVec3) -> bool {
        p.distance_squared(center) <= radius_mm * radius_mm
    }

    /// Calls `f(range, all_inside)` with the range (into the cell-ordered arrays) of every
    /// occupied cell a query at `center` with `radius_mm` may find points in; `all_inside` says
    /// that every point of the cell satisfies [`SpatialGrid::reaches`], so it needs no test.
    fn visit_cells(&self, center: DVec3, radius_mm: f64, mut f: impl FnMut(Range<usize>, bool)) {
        if !(radius_mm >= 0.0 && radius_mm.is_finite() && center.is_finite()) {
            return;
        }
        let reach = (radius_mm / self.cell_mm).ceil() as i32;
        let [cx, cy, cz] = cell_of(center, self.cell_mm);
        let side = 2.0 * f64::from(reach) + 1.0;
        if side * side * side > self.cells.len() as f64 {
            // A query wider than the occupied set: scanning everything is cheaper than
            // walking empty space (and bounded for any radius).
            f(0..self.sorted.len(), false);
            return;
        }
        // Cells are skipped only when clearly out of reach, and taken whole only when clearly
        // inside; the margins absorb the rounding of cell bounds and distances.
        let r2 = radius_mm * radius_mm;
        let (skip2, whole2) = (r2 * (1.0 + 1e-9), r2 * (1.0 - 1e-9));
        let h = self.cell_mm;
        // Squared distances from the centre to the nearest and farthest points of the slab
        // of cells [k·h, (k+1)·h) along one axis.
        let slab = |c: f64, k: i32| {
            let (lo, hi) = (f64::from(k) * h, f64::from(k + 1) * h);
            let near = (lo - c).max(c - hi).max(0.0);
            let far = (c - lo).abs().max((hi - c).abs());
            (near * near, far * far)
        };
        for x in cx.saturating_sub(reach)..=cx.saturating_add(reach) {
            let (nx, fx) = slab(center.x, x);
            if nx > skip2 {
                continue;
            }
            for y in cy.saturating_sub(reach)..=cy.saturating_add(reach) {
                let (ny, fy) = slab(center.y, y);
                if nx + ny > skip2 {
                    continue;
                }
                for z in cz.saturating_sub(reach)..=cz.saturating_add(reach) {
                    let (nz, fz) = slab(center.z, z);
                    if nx + ny + nz > skip2 {
                        continue;
                    }
                    if let Some(&(a, b)) = self.cells.get(&[x, y, z]) {
                        f(a as usize..b as usize, fx + fy + fz <= whole2);
                    }
                }
            }
        }
    }

    /// The index of the point nearest to `center`, searching outwards ring by ring; `None`
    /// when the set is empty.
    pub fn nearest(&self, center: DVec3) -> Option<u32> {
        if self.points.is_empty() || !center.is_finite() {
            return None;
        }
        let mut found = Vec::new();
        let mut radius = self.cell_mm;
        loop {
            self.within(center, radius, &mut found);
            if let Some(&best) = found.iter().min_by(|&&a, &&b| {
                let da = self.points[a as usize].distance_squared(center);
                let db = self.points[b as usize].distance_squared(center);
                da.total_cmp(&db).then(a.cmp(&b))
            }) {
                return Some(best);
            }
            radius *= 2.0;
            if !radius.is_finite() {
                return None;
            }
        }
    }
}

fn cell_of(p: DVec3, cell_mm: f64) -> [i32; 3] {
    // `as` saturates for points far outside the i32 range of cells; such points share the
    // outermost cells and are still found, only more slowly.
    let c = (p / cell_mm).floor();
    [c.x as i32, c.y as i32, c.z as i32]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radius_query_matches_brute_force() {
        let mut points = Vec::new();
        let mut s = 12345u64;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..5000 {
            points.push(DVec3::new(
                next() * 100.0 - 50.0,
                next() * 80.0,
                next() * 10.0,
            ));
        }
        let grid = SpatialGrid::new(points.as_slice(), 7.0).unwrap();
        for k in 0..50 {
            let c = points[k * 37];
            for r in [0.0, 3.0, 7.0, 15.0, 40.0] {
                let mut got = Vec::new();
                grid.within(c, r, &mut got);
                got.sort_unstable();
                let want: Vec<u32> = (0..points.len() as u32)
                    .filter(|&i| points[i as usize].distance_squared(c) <= r * r)
                    .collect();
                assert_eq!(got, want);
                let (mut ids, mut pts) = (Vec::new(), Vec::new());
                grid.within_points(c, r, &mut ids, &mut pts);
                for (&i, &p) in ids.iter().zip(&pts) {
                    assert_eq!(points[i as usize], p);
                }
                ids.sort_unstable();
                assert_eq!(ids, want);
            }
            let q = c + DVec3::new(0.3, -0.2, 0.1);
            let best = (0..points.len() as u32)
                .min_by(|&a, &b| {
                    points[a as usize]
                        .distance_squared(q)
                        .total_cmp(&points[b as usize].distance_squared(q))
                })
                .unwrap();
            assert_eq!(grid.nearest(q), Some(best));
        }
    }

    #[test]
    fn refuses_bad_cell_and_handles_bad_queries() {
        assert!(SpatialGrid::new([DVec3::ZERO].as_slice(), 0.0).is_err());
        assert!(SpatialGrid::new([DVec3::ZERO].as_slice(), f64::NAN).is_err());
        let g = SpatialGrid::new([DVec3::ZERO].as_slice(), 1.0).unwrap();
        let mut out = Vec::new();
        g.within(DVec3::ZERO, f64::NAN, &mut out);
        g.within(DVec3::splat(f64::INFINITY), 1.0, &mut out);
        assert!(out.is_empty());
        assert_eq!(
            SpatialGrid::new(Vec::new(), 1.0)
                .unwrap()
                .nearest(DVec3::ZERO),
            None
        );
    }
}
