//! A uniform spatial hash grid over points, for radius queries.

use crate::GeomError;
use glam::DVec3;
use std::collections::HashMap;

/// Buckets points into cubic cells of side `cell_mm`, stored as one sorted index array with
/// a range per occupied cell.
///
/// A query for all points within `r` of `c` visits the `(2⌈r/cell⌉+1)³` cells around `c` and
/// tests only the points in them, so with `cell ≈ r` its cost is proportional to the number of
/// points near `c` and independent of how many points the set holds elsewhere.
#[derive(Debug, Clone)]
pub struct SpatialGrid {
    cell_mm: f64,
    cells: HashMap<[i32; 3], (u32, u32)>,
    order: Vec<u32>,
    points: Vec<DVec3>,
}

impl SpatialGrid {
    /// Indexes `points` (mm) with cells of side `cell_mm`.
    pub fn new(points: &[DVec3], cell_mm: f64) -> Result<Self, GeomError> {
        if !(cell_mm.is_finite() && cell_mm > 0.0) {
            return Err(GeomError::BadLength {
                name: "spatial grid cell size",
                value: cell_mm,
            });
        }
        if u32::try_from(points.len()).is_err() {
            return Err(GeomError::TooManyVertices(points.len()));
        }
        if let Some((vertex, p)) = points.iter().enumerate().find(|(_, p)| !p.is_finite()) {
            return Err(GeomError::NonFinite {
                vertex,
                x: p.x,
                y: p.y,
                z: p.z,
            });
        }
        let mut keyed: Vec<([i32; 3], u32)> = points
            .iter()
            .enumerate()
            // Fits in u32: checked above.
            .map(|(i, &p)| (cell_of(p, cell_mm), i as u32))
            .collect();
        keyed.sort_unstable();
        let mut cells = HashMap::new();
        let mut start = 0usize;
        while start < keyed.len() {
            let key = keyed[start].0;
            let end = start + keyed[start..].partition_point(|(k, _)| *k == key);
            cells.insert(key, (start as u32, end as u32));
            start = end;
        }
        Ok(Self {
            cell_mm,
            cells,
            order: keyed.into_iter().map(|(_, i)| i).collect(),
            points: points.to_vec(),
        })
    }

    /// Cell side, mm.
    pub fn cell_mm(&self) -> f64 {
        self.cell_mm
    }

    /// The indexed points, mm.
    pub fn points(&self) -> &[DVec3] {
        &self.points
    }

    /// Appends to `out` the index of every point `p` with `|p − center| ≤ radius_mm`
    /// (in no particular order). A non-finite or negative radius finds nothing.
    pub fn within(&self, center: DVec3, radius_mm: f64, out: &mut Vec<u32>) {
        if !(radius_mm >= 0.0 && radius_mm.is_finite() && center.is_finite()) {
            return;
        }
        let reach = (radius_mm / self.cell_mm).ceil() as i32;
        let [cx, cy, cz] = cell_of(center, self.cell_mm);
        let r2 = radius_mm * radius_mm;
        let side = 2.0 * f64::from(reach) + 1.0;
        if side * side * side > self.cells.len() as f64 {
            // A query wider than the occupied set: walking the occupied cells is cheaper
            // than walking empty space (and bounded for any radius).
            out.extend(
                (0..self.points.len() as u32)
                    .filter(|&i| self.points[i as usize].distance_squared(center) <= r2),
            );
            return;
        }
        for x in cx.saturating_sub(reach)..=cx.saturating_add(reach) {
            for y in cy.saturating_sub(reach)..=cy.saturating_add(reach) {
                for z in cz.saturating_sub(reach)..=cz.saturating_add(reach) {
                    let Some(&(a, b)) = self.cells.get(&[x, y, z]) else {
                        continue;
                    };
                    out.extend(
                        self.order[a as usize..b as usize]
                            .iter()
                            .copied()
                            .filter(|&i| self.points[i as usize].distance_squared(center) <= r2),
                    );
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
        let grid = SpatialGrid::new(&points, 7.0).unwrap();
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
        assert!(SpatialGrid::new(&[DVec3::ZERO], 0.0).is_err());
        assert!(SpatialGrid::new(&[DVec3::ZERO], f64::NAN).is_err());
        let g = SpatialGrid::new(&[DVec3::ZERO], 1.0).unwrap();
        let mut out = Vec::new();
        g.within(DVec3::ZERO, f64::NAN, &mut out);
        g.within(DVec3::splat(f64::INFINITY), 1.0, &mut out);
        assert!(out.is_empty());
        assert_eq!(
            SpatialGrid::new(&[], 1.0).unwrap().nearest(DVec3::ZERO),
            None
        );
    }
}
