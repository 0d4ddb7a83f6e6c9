//! A point cloud as a surface: where a line meets it, from a local least-squares fit of a
//! quadratic height field to the cloud points around the line.

use super::error::{DropReason, ScanError, ScanRole};
use super::lsq::{smallest_eigenvector, solve_spd};
use super::robust::median;
use clem_geom::{DVec3, GeomError, SpatialGrid};

/// The fewest points a local fit uses (it has 6 unknowns).
const MIN_FIT_POINTS: usize = 10;

/// The points a fit's cylinder holds when its radius follows the density (and that a ball
/// around a cloud point holds, for the typical radius): 3 × [`MIN_FIT_POINTS`], so that the
/// weights, which fade to 0 at the radius, leave enough.
const FIT_NEIGHBOURS: usize = 30;

/// Points whose neighbourhoods set the default fit radius.
const RADIUS_PROBES: usize = 512;

/// How far along the line, in fit radii, from the first points found the fit looks for the
/// rest of the surface (a surface of slope 3 still fits within it).
const WINDOW_PER_RADIUS: f64 = 3.0;

/// The largest distance, in fit radii, of the points' weighted centroid from the line: beyond
/// it the points lie on one side (the line passes the edge of the scan) and the fit would
/// extrapolate.
const MAX_CENTROID_OFFSET: f64 = 0.25;

/// Tukey's biweight constant, in robust standard deviations of the residuals: points beyond
/// it get no weight.
const TUKEY_C: f64 = 4.685;

/// Reweighting passes of the local fit at most.
const ROBUST_ITERATIONS: usize = 6;

/// The smallest residual scale the reweighting uses, mm (below any scanner's noise), so that
/// an exact fit does not cut points for rounding.
const MIN_RESIDUAL_SCALE_MM: f64 = 1e-4;

/// Where a line meets a surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LineHit {
    /// Signed distance along the line's unit direction, mm.
    pub t_mm: f64,
    /// The point, mm.
    pub point: DVec3,
    /// The surface's unit normal there (its side is arbitrary for a cloud).
    pub normal: DVec3,
}

/// A point cloud indexed for local fits.
#[derive(Debug, Clone)]
pub(crate) struct CloudSurface {
    grid: SpatialGrid,
    /// The fit radius given, or the typical one of the cloud.
    fit_radius_mm: f64,
    /// Whether each fit takes its own radius from the local density.
    adaptive: bool,
}

impl CloudSurface {
    /// Indexes `points`; the fit radius is `fit_radius_mm`, or, when `None`, that of the
    /// cylinder around each line that holds 30 points (so it follows the density of an uneven
    /// cloud); [`Self::fit_radius_mm`] is then the typical radius of a ball around a cloud
    /// point holding 30 others.
    pub fn new(
        points: &[DVec3],
        fit_radius_mm: Option<f64>,
        role: ScanRole,
    ) -> Result<Self, ScanError> {
        if points.is_empty() {
            return Err(ScanError::EmptyScan { scan: role });
        }
        if points.len() < MIN_FIT_POINTS {
            return Err(ScanError::TooFewPoints {
                scan: role,
                points: points.len(),
                min: MIN_FIT_POINTS,
            });
        }
        let invalid = |source| ScanError::InvalidScan { scan: role, source };
        if let Some((vertex, p)) = points.iter().enumerate().find(|(_, p)| !p.is_finite()) {
            return Err(invalid(GeomError::NonFinite {
                vertex,
                x: p.x,
                y: p.y,
                z: p.z,
            }));
        }
        let given = fit_radius_mm;
        let fit_radius_mm = match given {
            Some(r) => r,
            None => default_fit_radius(points, role)?,
        };
        let grid = SpatialGrid::new(points, fit_radius_mm).map_err(invalid)?;
        Ok(Self {
            grid,
            fit_radius_mm,
            adaptive: given.is_none(),
        })
    }

    /// The radius of the local fits (the median one when they adapt), mm.
    pub fn fit_radius_mm(&self) -> f64 {
        self.fit_radius_mm
    }

    /// Where the line through `origin` along the unit `dir` meets the cloud's surface, nearest
    /// to `origin` first, within `|t| ≤ max_mm`.
    ///
    /// The line is walked outwards from `origin` both ways in steps of the fit radius; at the
    /// first cloud points found within it of the line, the points of the cylinder around the
    /// line near them (its radius ρ the given fit radius, or the one that holds 30 points) are
    /// fitted (weights `(1 − d²/ρ²)²` by distance d from the line, times
    /// Tukey's biweight of the residuals in a few reweighting passes) with a quadratic height
    /// field `z = a + bx + cy + dx² + exy + fy²` in a frame whose z axis is the line; the line
    /// meets it at `z = a`. When that fit is refused the walk goes on, so stray points before
    /// the surface do not hide it.
    pub fn intersect_line(
        &self,
        origin: DVec3,
        dir: DVec3,
        max_mm: f64,
    ) -> Result<LineHit, DropReason> {
        let rho = self.fit_radius_mm;
        let window = WINDOW_PER_RADIUS * rho;
        let steps = ((max_mm + rho) / rho).ceil().min(1e6) as i64;
        let (mut ids, mut found) = (Vec::new(), Vec::new());
        let mut tried: Vec<f64> = Vec::new();
        let mut failure = DropReason::NoHit;
        for k in 0..=steps {
            for sign in [1.0, -1.0] {
                if k == 0 && sign < 0.0 {
                    continue;
                }
                let t_centre = sign * k as f64 * rho;
                ids.clear();
                found.clear();
                self.grid.within_points(
                    origin + t_centre * dir,
                    rho * std::f64::consts::SQRT_2,
                    &mut ids,
                    &mut found,
                );
                // The seed: the axial position of the point nearest to the line.
                let seed = found
                    .iter()
                    .map(|&p| {
                        let d = p - origin;
                        let t = d.dot(dir);
                        ((d - t * dir).length_squared(), t)
                    })
                    .filter(|&(perp2, _)| perp2 < rho * rho)
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                    .map(|(_, t)| t);
                let Some(seed) = seed else { continue };
                if tried.iter().any(|&s| (s - seed).abs() < window) {
                    continue;
                }
                tried.push(seed);
                match self.fit(origin, dir, seed) {
                    Ok(hit) if hit.t_mm.abs() <= max_mm => return Ok(hit),
                    Ok(_) => {}
                    Err(reason) => failure = failure.max(reason),
                }
            }
        }
        Err(failure)
    }

    /// The surface point nearest to `p`, its normal, and its distance from `p` (mm); on
    /// failure the reason and the distance to the nearest cloud point. When no cloud point is
    /// within `limit_mm` + the fit radius, no fit is tried.
    pub fn locate(&self, p: DVec3, limit_mm: f64) -> Result<(LineHit, f64), (DropReason, f64)> {
        let rho = self.fit_radius_mm;
        let points = self.grid.points();
        let Some(q) = self.grid.nearest(p).map(|i| points[i as usize]) else {
            return Err((DropReason::NoHit, f64::INFINITY));
        };
        let nearest_mm = q.distance(p);
        let fail = |reason| (reason, nearest_mm);
        if nearest_mm > limit_mm + rho {
            return Err(fail(DropReason::NoHit));
        }
        // A first normal from the covariance of the points around the nearest one, then the
        // line through p along it, then once more along the fitted normal.
        let mut ids = Vec::new();
        let mut near = Vec::new();
        self.grid.within_points(q, rho, &mut ids, &mut near);
        if near.len() < 3 {
            return Err(fail(DropReason::TooFewPoints));
        }
        let mut normal = principal_normal(&near);
        let reach = nearest_mm + 2.0 * rho;
        let mut hit = self.intersect_line(p, normal, reach).map_err(fail)?;
        for _ in 0..2 {
            normal = hit.normal;
            hit = self.intersect_line(p, normal, reach).map_err(fail)?;
        }
        Ok((hit, hit.t_mm.abs()))
    }

    /// The local fit around the line through `origin` along `dir`, near `origin + seed · dir`:
    /// of the given radius, or of the radius of the cylinder around the line there that holds
    /// [`FIT_NEIGHBOURS`] points (a quarter to four times the typical radius).
    fn fit(&self, origin: DVec3, dir: DVec3, seed: f64) -> Result<LineHit, DropReason> {
        let typical = self.fit_radius_mm;
        let (u, v) = dir.any_orthonormal_pair();
        let centre = origin + seed * dir;
        let (mut ids, mut found) = (Vec::new(), Vec::new());
        // Points near the line as (x, y, z) in the line's frame, z from the seed, mm.
        let mut near_line: Vec<[f64; 3]> = Vec::new();
        let mut reach = typical;
        let rho = loop {
            let window = WINDOW_PER_RADIUS * reach;
            ids.clear();
            found.clear();
            self.grid.within_points(
                centre,
                (reach * reach + window * window).sqrt(),
                &mut ids,
                &mut found,
            );
            near_line.clear();
            near_line.extend(found.iter().filter_map(|&p| {
                let d = p - centre;
                let (x, y, z) = (d.dot(u), d.dot(v), d.dot(dir));
                (x * x + y * y < reach * reach && z.abs() <= window).then_some([x, y, z])
            }));
            if !self.adaptive {
                break typical;
            }
            if near_line.len() > FIT_NEIGHBOURS {
                let mut perp: Vec<f64> = near_line.iter().map(|p| p[0].hypot(p[1])).collect();
                let (_, &mut r, _) = perp.select_nth_unstable_by(FIT_NEIGHBOURS, f64::total_cmp);
                break r.max(0.25 * typical);
            }
            if reach >= 4.0 * typical {
                break reach;
            }
            reach *= 2.0;
        };
        let window = WINDOW_PER_RADIUS * rho;
        // x and y in units of ρ, and the weights by distance from the line.
        let (local, near): (Vec<[f64; 3]>, Vec<f64>) = near_line
            .iter()
            .filter_map(|&[x, y, z]| {
                let (x, y) = (x / rho, y / rho);
                let q = x * x + y * y;
                (q < 1.0 && z.abs() <= window).then_some(([x, y, z], (1.0 - q) * (1.0 - q)))
            })
            .unzip();
        // Iteratively reweighted: Tukey's biweight on the residuals, scaled by their MAD.
        let mut weights = near.clone();
        let mut coeffs = solve_height_field(&local, &weights)?;
        for _ in 0..ROBUST_ITERATIONS {
            let residuals: Vec<f64> = local
                .iter()
                .map(|p| p[2] - height(&coeffs, p[0], p[1]))
                .collect();
            let used: Vec<f64> = residuals
                .iter()
                .zip(&weights)
                .filter(|(_, w)| **w > 0.0)
                .map(|(r, _)| r.abs())
                .collect();
            let scale = (1.4826 * median(used).unwrap_or(0.0)).max(MIN_RESIDUAL_SCALE_MM);
            let cut = TUKEY_C * scale;
            for ((w, &n), r) in weights.iter_mut().zip(&near).zip(&residuals) {
                let u = r / cut;
                *w = if u.abs() < 1.0 {
                    n * (1.0 - u * u) * (1.0 - u * u)
                } else {
                    0.0
                };
            }
            let next = solve_height_field(&local, &weights)?;
            let moved = (next[0] - coeffs[0]).abs();
            coeffs = next;
            if moved < 1e-9 {
                break;
            }
        }
        let t_mm = seed + coeffs[0];
        let normal = (dir - (coeffs[1] / rho) * u - (coeffs[2] / rho) * v).normalize_or(dir);
        Ok(LineHit {
            t_mm,
            point: origin + t_mm * dir,
            normal,
        })
    }
}

/// The weighted least-squares quadratic height field through local points `[x, y, z]` with
/// `weights`: coefficients of `[1, x, y, x², xy, y²]`.
fn solve_height_field(local: &[[f64; 3]], weights: &[f64]) -> Result<[f64; 6], DropReason> {
    let weighted = weights.iter().filter(|&&w| w > 0.0).count();
    if weighted < MIN_FIT_POINTS {
        return Err(DropReason::TooFewPoints);
    }
    let total: f64 = weights.iter().sum();
    let (cx, cy) = local
        .iter()
        .zip(weights)
        .fold((0.0, 0.0), |(cx, cy), (p, w)| {
            (cx + w * p[0] / total, cy + w * p[1] / total)
        });
    if (cx * cx + cy * cy).sqrt() > MAX_CENTROID_OFFSET {
        return Err(DropReason::IllConditioned);
    }
    let mut a = [[0.0; 6]; 6];
    let mut b = [0.0; 6];
    for (&[x, y, z], &w) in local.iter().zip(weights) {
        let phi = [1.0, x, y, x * x, x * y, y * y];
        for i in 0..6 {
            for j in 0..=i {
                a[i][j] += w * phi[i] * phi[j];
            }
            b[i] += w * phi[i] * z;
        }
    }
    // Only the lower triangle is filled: all that solve_spd reads.
    let coeffs = solve_spd(&a, &b).ok_or(DropReason::IllConditioned)?;
    if coeffs.iter().all(|c| c.is_finite()) {
        Ok(coeffs)
    } else {
        Err(DropReason::IllConditioned)
    }
}

fn height(c: &[f64; 6], x: f64, y: f64) -> f64 {
    c[0] + c[1] * x + c[2] * y + c[3] * x * x + c[4] * x * y + c[5] * y * y
}

/// The normal of a point set: the direction of least spread of its covariance.
fn principal_normal(points: &[DVec3]) -> DVec3 {
    let mean = points.iter().copied().sum::<DVec3>() / points.len() as f64;
    let mut m = [[0.0; 3]; 3];
    for p in points {
        let d = (*p - mean).to_array();
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += d[i] * d[j];
            }
        }
    }
    smallest_eigenvector(m)
}

/// The default fit radius: the median, over up to [`RADIUS_PROBES`] points spread through the
/// cloud, of the radius of the ball around a point that holds [`FIT_NEIGHBOURS`] other points.
/// It follows the local density whatever the sampling's pattern (on a square grid of spacing h
/// it is √10 h ≈ 3.2 h).
fn default_fit_radius(points: &[DVec3], role: ScanRole) -> Result<f64, ScanError> {
    let degenerate = ScanError::DegenerateCloud { scan: role };
    let (lo, hi) = points.iter().fold((points[0], points[0]), |(lo, hi), &p| {
        (lo.min(p), hi.max(p))
    });
    let mut extent = (hi - lo).to_array();
    extent.sort_by(|a, b| b.total_cmp(a));
    if !(extent[0] > 0.0 && extent[0].is_finite()) {
        return Err(degenerate);
    }
    // A first guess, as if the points covered the bounding box's largest face evenly.
    let n = points.len() as f64;
    let area = extent[0] * extent[1].max(extent[0] / n);
    let guess = (area * FIT_NEIGHBOURS as f64 / (std::f64::consts::PI * n)).sqrt();
    let grid = SpatialGrid::new(points, guess)
        .map_err(|source| ScanError::InvalidScan { scan: role, source })?;
    let stride = points.len().div_ceil(RADIUS_PROBES);
    let mut found = Vec::new();
    let mut distances = Vec::new();
    let mut radii = Vec::new();
    for &p in points.iter().step_by(stride) {
        let mut radius = guess;
        while radius <= 2.0 * extent[0] {
            found.clear();
            grid.within(p, radius, &mut found);
            if found.len() > FIT_NEIGHBOURS {
                distances.clear();
                distances.extend(found.iter().map(|&i| points[i as usize].distance(p)));
                distances.sort_by(f64::total_cmp);
                // distances[0] is the point itself.
                radii.push(distances[FIT_NEIGHBOURS]);
                break;
            }
            radius *= 1.5;
        }
    }
    median(radii).filter(|&r| r > 0.0).ok_or(degenerate)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A square grid of `n × n` points at `h` mm on the height field `z = f(x, y)`, centred.
    fn cloud(n: usize, h: f64, f: impl Fn(f64, f64) -> f64) -> Vec<DVec3> {
        let half = (n - 1) as f64 * h / 2.0;
        (0..n * n)
            .map(|k| {
                let (x, y) = ((k % n) as f64 * h - half, (k / n) as f64 * h - half);
                DVec3::new(x, y, f(x, y))
            })
            .collect()
    }

    #[test]
    fn recovers_a_paraboloid_exactly() {
        // A quadratic surface is fitted exactly: z = 1 + 0.1x - 0.05y + 0.02x² + 0.01xy.
        let f = |x: f64, y: f64| 1.0 + 0.1 * x - 0.05 * y + 0.02 * x * x + 0.01 * x * y;
        let s = CloudSurface::new(&cloud(41, 0.5, f), None, ScanRole::Rest).unwrap();
        // √10 times the spacing (a little over 0.5 mm on the slope).
        let r = s.fit_radius_mm();
        assert!((10f64.sqrt() * 0.5..1.6).contains(&r), "{r}");
        for (x, y) in [(0.0, 0.0), (1.3, -2.2), (4.1, 3.7)] {
            let hit = s
                .intersect_line(DVec3::new(x, y, -3.0), DVec3::Z, 10.0)
                .unwrap();
            assert!((hit.t_mm - (f(x, y) + 3.0)).abs() < 1e-9, "{hit:?}");
            // The normal is (-∂z/∂x, -∂z/∂y, 1), normalised.
            let n = DVec3::new(-(0.1 + 0.04 * x + 0.01 * y), 0.05 - 0.01 * x, 1.0).normalize();
            assert!((hit.normal - n).length() < 1e-9);
            // Along a slanted line too, from above (the nearest hit is behind). Tilted, the
            // paraboloid is no longer a quadratic height field: nearly exact only.
            let d = DVec3::new(0.3, 0.2, 1.0).normalize();
            let o = DVec3::new(x, y, f(x, y)) + 2.0 * d;
            let hit = s.intersect_line(o, d, 10.0).unwrap();
            assert!((hit.t_mm + 2.0).abs() < 1e-3, "{hit:?}");
        }
        // The nearest surface point to a point above the origin.
        let (near, dist) = s.locate(DVec3::new(0.0, 0.0, 2.0), 3.0).unwrap();
        let foot = near.point;
        // Tilted fits again: nearly exact.
        assert!(
            (foot.z - f(foot.x, foot.y)).abs() < 1e-4,
            "{foot} {}",
            f(foot.x, foot.y)
        );
        assert!((dist - foot.distance(DVec3::new(0.0, 0.0, 2.0))).abs() < 1e-12);
        // The foot is where the surface normal points back at the query point.
        let n = DVec3::new(
            -(0.1 + 0.04 * foot.x + 0.01 * foot.y),
            0.05 - 0.01 * foot.x,
            1.0,
        );
        let angle = n
            .normalize()
            .cross((DVec3::new(0.0, 0.0, 2.0) - foot).normalize())
            .length();
        assert!(angle < 1e-3, "{angle}");
    }

    #[test]
    fn refuses_lines_off_the_edge_and_with_too_few_points() {
        let flat = cloud(21, 0.5, |_, _| 0.0);
        let s = CloudSurface::new(&flat, None, ScanRole::Pressed).unwrap();
        // Beyond the edge (the patch ends at ±5 mm): nothing around the line.
        assert_eq!(
            s.intersect_line(DVec3::new(9.0, 0.0, 1.0), DVec3::Z, 5.0),
            Err(DropReason::NoHit)
        );
        // Just past the edge: all the points lie on one side.
        assert_eq!(
            s.intersect_line(DVec3::new(5.5, 0.0, 1.0), DVec3::Z, 5.0),
            Err(DropReason::IllConditioned)
        );
        // Out of reach.
        assert_eq!(
            s.intersect_line(DVec3::new(0.0, 0.0, 8.0), DVec3::Z, 5.0),
            Err(DropReason::NoHit)
        );
        // A sparse cloud with a given small radius: too few points per fit.
        let sparse = CloudSurface::new(&flat, Some(0.6), ScanRole::Pressed).unwrap();
        assert_eq!(
            sparse.intersect_line(DVec3::new(0.0, 0.0, 1.0), DVec3::Z, 5.0),
            Err(DropReason::TooFewPoints)
        );
        assert!(matches!(
            CloudSurface::new(&[], None, ScanRole::Rest),
            Err(ScanError::EmptyScan { .. })
        ));
        assert!(matches!(
            CloudSurface::new(&flat[..5], None, ScanRole::Rest),
            Err(ScanError::TooFewPoints { points: 5, .. })
        ));
        assert!(matches!(
            CloudSurface::new(&[DVec3::ONE; 20], None, ScanRole::Rest),
            Err(ScanError::DegenerateCloud { .. })
        ));
    }

    #[test]
    fn a_stray_point_before_the_surface_does_not_hide_it() {
        let mut points = cloud(21, 0.5, |_, _| 0.0);
        points.push(DVec3::new(0.1, 0.0, 2.0));
        let s = CloudSurface::new(&points, None, ScanRole::Pressed).unwrap();
        let hit = s
            .intersect_line(DVec3::new(0.0, 0.0, 2.5), -DVec3::Z, 5.0)
            .unwrap();
        assert!((hit.t_mm - 2.5).abs() < 1e-9, "{hit:?}");
    }
}
