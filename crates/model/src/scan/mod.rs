//! A raw radial displacement profile from two scans of the skin, one at rest and one pressed by
//! an indenter at a known contact point, in one frame (mm) and sampled differently.
//!
//! [`profile_from_scans`] finds the rest-scan point nearest to the contact and the rest normal
//! there, places sample points on the rest scan (along a line through the contact, or on
//! rings around it), measures at each how far the pressed scan lies along the normal, drops
//! what cannot be measured or does not fit its neighbours, and returns displacement against
//! rest distance r. Normalising it (dividing by the displacement at the contact) is the
//! fitter's job.
//!
//! A scan is a [`ScanSurface`]: a triangle mesh, intersected exactly (a BVH, see
//! [`clem_geom::RayCaster`]), or a point cloud, intersected through local least-squares fits of
//! a quadratic height field around each line.

mod cloud;
mod error;
mod lsq;
mod raw_profile;
mod robust;
mod surface;

pub use error::{DropReason, ScanError, ScanRole};
pub use raw_profile::{RawSample, ScanProfile};

use crate::profile::DEFAULT_RADIUS_MM;
use clem_geom::{DVec3, TriMesh};
use rayon::prelude::*;
use robust::{Measured, Measurement, OutlierRule, median};
use surface::Surface;

/// The smallest displacement at the contact that makes a profile, mm: below it the scans are
/// taken as identical (scanner noise is of the order of 0.02–0.1 mm).
pub const MIN_CONTACT_DISPLACEMENT_MM: f64 = 0.05;

/// Measurements larger than this multiple of the contact displacement are dropped as
/// implausible (a fitted weight may not exceed 1.5).
const TOO_LARGE_FACTOR: f64 = 3.0;

/// The outlier rule's floor: this fraction of the contact displacement plus
/// [`OUTLIER_FLOOR_MM`]; deviations below it are never outliers.
const OUTLIER_FLOOR_FRACTION: f64 = 0.05;

/// See [`OUTLIER_FLOOR_FRACTION`], mm.
const OUTLIER_FLOOR_MM: f64 = 0.02;

/// The most sample steps per radius accepted (radial mode takes about π (R/step)² samples).
const MAX_STEPS_PER_RADIUS: f64 = 1000.0;

/// The fewest angles on a ring of radial sampling.
const MIN_RING_ANGLES: usize = 8;

/// One scan: a mesh or a point cloud, in mm.
#[derive(Debug, Clone, PartialEq)]
pub enum ScanSurface {
    /// A triangle mesh (one without faces is used as the point cloud of its vertices).
    Mesh(TriMesh),
    /// A point cloud (e.g. what `clem_io::read_points` returns); the surface is fitted
    /// locally wherever it is needed.
    Points(Vec<DVec3>),
}

impl From<TriMesh> for ScanSurface {
    fn from(mesh: TriMesh) -> Self {
        Self::Mesh(mesh)
    }
}

impl From<Vec<DVec3>> for ScanSurface {
    fn from(points: Vec<DVec3>) -> Self {
        Self::Points(points)
    }
}

/// Where on the rest scan the profile is sampled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sampling {
    /// Along the line through the contact in `direction` (projected onto the tangent plane),
    /// both sides, every step out to the radius: one sample per point.
    Line {
        /// The line's direction, any length; it must not be along the normal.
        direction: DVec3,
    },
    /// Every direction: rings every step out to the radius, with about one sample per step
    /// along each ring (at least 8), averaged in radial bins one step wide.
    Radial,
}

/// Which direction displacements are measured along.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MeasureAlong {
    /// The rest normal at each sample point. On a curved surface this differs from the
    /// direction eq. 17 moves points in, by the angle between the sample's normal and the
    /// contact's: the profile is then biased by about `w(r) w'(r) U θ(r)` (4.7 % of the
    /// indentation U near r = 3 mm on a chest-like 80 mm radius).
    SampleNormal,
    /// The rest normal at the contact, for every sample: the direction an indenter pressing
    /// along the normal moves the skin in eq. 17, so it measures eq. 17's weight without the
    /// curvature bias. The default.
    #[default]
    ContactNormal,
}

/// How [`profile_from_scans`] samples and measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanOptions {
    /// Where the samples are placed.
    pub sampling: Sampling,
    /// Distance between samples (line mode) or rings and bin width (radial mode), mm.
    pub step_mm: f64,
    /// How far from the contact to sample, mm.
    pub radius_mm: f64,
    /// How far along its line each sample looks for the pressed scan, both ways, mm.
    pub max_displacement_mm: f64,
    /// The measuring direction.
    pub measure_along: MeasureAlong,
    /// The radius of the local fits on point clouds, mm; `None`: each fit takes the radius of
    /// the cylinder around its line that holds 30 cloud points (about 3.1 × the spacing of a
    /// square grid), so it follows the local density of an uneven cloud.
    pub fit_radius_mm: Option<f64>,
    /// The outlier rule's k. Line mode: a measurement whose residual from a quadratic in r
    /// through the others within 2 steps is more than k robust standard deviations (1.4826 ×
    /// MAD) of all residuals is dropped, worst first (not the contact itself). Radial mode: a
    /// measurement more than k robust standard deviations of its bin from the bin's median.
    /// Either way deviations below 5 % of the contact displacement + 0.02 mm stay. Infinite
    /// turns the rule off.
    pub outlier_k: f64,
}

impl Default for ScanOptions {
    /// Radial sampling every 0.5 mm out to 15 mm, measured along the contact normal within
    /// 20 mm, automatic cloud fit radius, outliers beyond 6 robust standard deviations.
    fn default() -> Self {
        Self {
            sampling: Sampling::Radial,
            step_mm: 0.5,
            radius_mm: DEFAULT_RADIUS_MM,
            max_displacement_mm: 20.0,
            measure_along: MeasureAlong::ContactNormal,
            fit_radius_mm: None,
            outlier_k: 6.0,
        }
    }
}

impl ScanOptions {
    /// Checks every field's range.
    fn validate(&self) -> Result<(), ScanError> {
        let bad = |name, expected, value| {
            Err(ScanError::BadOption {
                name,
                expected,
                value,
            })
        };
        let positive = "a positive finite number of mm";
        if !(self.step_mm.is_finite() && self.step_mm > 0.0) {
            return bad("step", positive, self.step_mm);
        }
        if !(self.radius_mm.is_finite() && self.radius_mm > 0.0) {
            return bad("radius", positive, self.radius_mm);
        }
        if self.radius_mm / self.step_mm > MAX_STEPS_PER_RADIUS {
            return bad("step", "at least radius / 1000", self.step_mm);
        }
        if !(self.max_displacement_mm.is_finite() && self.max_displacement_mm > 0.0) {
            return bad("max-displacement", positive, self.max_displacement_mm);
        }
        if let Some(r) = self.fit_radius_mm
            && !(r.is_finite() && r > 0.0)
        {
            return bad("fit-radius", positive, r);
        }
        if self.outlier_k.is_nan() || self.outlier_k <= 0.0 {
            return bad(
                "outlier-k",
                "a positive number (or infinite)",
                self.outlier_k,
            );
        }
        Ok(())
    }
}

/// Measures the raw radial displacement profile of an indentation from a rest scan and a
/// pressed scan, in one frame (mm), pressed at `contact_mm`.
///
/// 1. The contact is moved to the nearest rest-scan point (refused when that is farther than
///    2 mm or 2 steps); the rest normal there is the mesh's interpolated vertex normal or the
///    cloud's local fit normal.
/// 2. Sample points are laid in the tangent plane at the contact ([`Sampling`]) and each is
///    projected onto the rest scan along the contact normal.
/// 3. At each, the line along the measuring direction ([`MeasureAlong`]) is intersected with
///    the pressed scan (both ways, nearest hit, within `max_displacement_mm`): its signed
///    distance is the displacement, and r is the rest point's Euclidean distance from the
///    contact (as the Deformer uses).
/// 4. The normal is oriented so that the displacement at the contact (the median of the
///    measurements within one step of the smallest r) is negative. Measurements larger than 3 ×
///    it and outliers by [`ScanOptions::outlier_k`] are dropped; radial mode then averages
///    each bin.
///
/// Refused: empty or tiny scans, bad options, a contact off the rest scan, scans that do not
/// overlap ([`ScanError::NoOverlap`]), and a contact displacement below
/// [`MIN_CONTACT_DISPLACEMENT_MM`] ([`ScanError::NoDisplacement`]).
///
/// ```
/// use clem_geom::{DVec3, TriMesh};
/// use clem_model::scan::{ScanOptions, profile_from_scans};
/// use clem_model::{ClemProfile, Deformer};
///
/// // A flat patch of skin, and the same patch pressed 3 mm at its centre by eq. 17.
/// let rest = TriMesh::planar_grid(81, 81, 0.5)?;
/// let centre = DVec3::new(20.0, 20.0, 0.0);
/// let weight = ClemProfile::new(0.0008, 0.25, 0.0, 15.0)?;
/// let mut deformer = Deformer::new(rest.positions(), weight)?;
/// deformer.apply(centre, centre - 3.0 * DVec3::Z);
/// let pressed = rest.with_positions(deformer.positions().to_vec())?;
///
/// let measured =
///     profile_from_scans(&rest.into(), &pressed.into(), centre, &ScanOptions::default())?;
/// assert_eq!(measured.samples.len(), 31); // bins at r = 0, 0.5, ... 15 mm
/// let d0 = measured.contact_displacement_mm().unwrap_or(0.0);
/// assert!((d0 + 3.0).abs() < 1e-9);
/// println!("{}", measured.summary()); // 2938 measurements used in 31 radial bins, none dropped
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn profile_from_scans(
    rest: &ScanSurface,
    pressed: &ScanSurface,
    contact_mm: DVec3,
    options: &ScanOptions,
) -> Result<ScanProfile, ScanError> {
    options.validate()?;
    let rest_surface = Surface::new(rest, ScanRole::Rest, options.fit_radius_mm)?;
    let pressed_surface = Surface::new(pressed, ScanRole::Pressed, options.fit_radius_mm)?;
    let limit_mm = (2.0 * options.step_mm).max(2.0);
    let located = rest_surface.locate(contact_mm, limit_mm)?;
    let (contact, mut normal) = (located.point, located.normal);
    let (u, v) = tangent_frame(options.sampling, normal)?;
    let rest_reach_mm = options.radius_mm.max(limit_mm);
    let mut measurements: Vec<Measurement> = sample_offsets(options, u, v)
        .par_iter()
        .map(|&offset| {
            measure(
                &rest_surface,
                &pressed_surface,
                contact,
                offset,
                normal,
                rest_reach_mm,
                options,
            )
        })
        .collect();
    let valid: Vec<Measured> = measurements.iter().filter_map(|m| m.ok()).collect();
    let Some(r_min) = valid.iter().map(|m| m.r_mm).min_by(f64::total_cmp) else {
        return Err(ScanError::NoOverlap {
            samples: measurements.len(),
            max_mm: options.max_displacement_mm,
        });
    };
    let near_contact: Vec<f64> = valid
        .iter()
        .filter(|m| m.r_mm <= r_min + options.step_mm * (1.0 + 1e-9))
        .map(|m| m.d_mm)
        .collect();
    // Not empty: it holds the measurement at r_min.
    let mut contact_d = median(near_contact).unwrap_or(0.0);
    if contact_d > 0.0 {
        normal = -normal;
        contact_d = -contact_d;
        for m in measurements.iter_mut().flatten() {
            m.d_mm = -m.d_mm;
        }
    }
    let largest_mm = valid.iter().map(|m| m.d_mm.abs()).fold(0.0, f64::max);
    if contact_d.abs() < MIN_CONTACT_DISPLACEMENT_MM {
        return Err(ScanError::NoDisplacement {
            contact_mm: contact_d.abs(),
            largest_mm,
            min_mm: MIN_CONTACT_DISPLACEMENT_MM,
        });
    }
    for m in &mut measurements {
        if matches!(m, Ok(x) if x.d_mm.abs() > TOO_LARGE_FACTOR * contact_d.abs()) {
            *m = Err(DropReason::TooLarge);
        }
    }
    let rule = OutlierRule {
        k: options.outlier_k,
        floor_mm: OUTLIER_FLOOR_FRACTION * contact_d.abs() + OUTLIER_FLOOR_MM,
    };
    let samples = match options.sampling {
        Sampling::Line { .. } => {
            robust::mark_line_outliers(&mut measurements, options.step_mm, rule);
            let mut samples: Vec<RawSample> = measurements
                .iter()
                .filter_map(|m| m.ok())
                .map(|m| RawSample {
                    r_mm: m.r_mm,
                    displacement_mm: m.d_mm,
                    count: 1,
                    spread_mm: 0.0,
                })
                .collect();
            samples.sort_by(|a, b| a.r_mm.total_cmp(&b.r_mm));
            samples
        }
        Sampling::Radial => {
            robust::mark_bin_outliers(&mut measurements, options.step_mm, rule);
            robust::radial_bins(&measurements, options.step_mm)
        }
    };
    let dropped = DropReason::ALL
        .iter()
        .map(|&reason| {
            let n = measurements.iter().filter(|m| **m == Err(reason)).count();
            (reason, n)
        })
        .filter(|&(_, n)| n > 0)
        .collect();
    Ok(ScanProfile {
        used: measurements.iter().filter(|m| m.is_ok()).count(),
        samples,
        contact_on_surface_mm: contact,
        contact_offset_mm: contact.distance(contact_mm),
        normal,
        sampling: options.sampling,
        dropped,
        rest_fit_radius_mm: rest_surface.fit_radius_mm(),
        pressed_fit_radius_mm: pressed_surface.fit_radius_mm(),
    })
}

/// Two unit vectors spanning the tangent plane at a contact with unit `normal`: for a line,
/// the first along its direction.
fn tangent_frame(sampling: Sampling, normal: DVec3) -> Result<(DVec3, DVec3), ScanError> {
    match sampling {
        Sampling::Line { direction } => {
            let along = direction.reject_from_normalized(normal);
            let u = along
                .try_normalize()
                .filter(|_| along.length() > 1e-3 * direction.length())
                .ok_or(ScanError::BadDirection {
                    x: direction.x,
                    y: direction.y,
                    z: direction.z,
                })?;
            Ok((u, normal.cross(u)))
        }
        Sampling::Radial => Ok(normal.any_orthonormal_pair()),
    }
}

/// One measurement: the sample point `contact + offset` (in the tangent plane) projected onto
/// the rest scan along the contact `normal` (within `rest_reach_mm`), and the pressed scan
/// looked for from there along the measuring direction.
fn measure(
    rest: &Surface<'_>,
    pressed: &Surface<'_>,
    contact: DVec3,
    offset: DVec3,
    normal: DVec3,
    rest_reach_mm: f64,
    options: &ScanOptions,
) -> Measurement {
    let contact_side = |n: DVec3| if n.dot(normal) < 0.0 { -n } else { n };
    let on_rest = rest
        .intersect_line(contact + offset, normal, rest_reach_mm)
        .map_err(|_| DropReason::OffRestScan)?;
    let along = match options.measure_along {
        MeasureAlong::SampleNormal => contact_side(on_rest.normal),
        MeasureAlong::ContactNormal => normal,
    };
    let hit = pressed.intersect_line(on_rest.point, along, options.max_displacement_mm)?;
    Ok(Measured {
        r_mm: on_rest.point.distance(contact),
        d_mm: hit.t_mm,
    })
}

/// The sample points' offsets from the contact in its tangent plane (spanned by the unit `u`
/// and `v`): line mode along `u` from −R to R; radial mode the contact, then rings.
fn sample_offsets(options: &ScanOptions, u: DVec3, v: DVec3) -> Vec<DVec3> {
    let step = options.step_mm;
    // Bounded by MAX_STEPS_PER_RADIUS (checked by validate).
    let rings = (options.radius_mm / step * (1.0 + 1e-9)).floor() as usize;
    match options.sampling {
        Sampling::Line { .. } => (0..=2 * rings)
            .map(|k| (k as f64 - rings as f64) * step * u)
            .collect(),
        Sampling::Radial => {
            let mut out = vec![DVec3::ZERO];
            for k in 1..=rings {
                let r = k as f64 * step;
                let angles =
                    ((std::f64::consts::TAU * k as f64).ceil() as usize).max(MIN_RING_ANGLES);
                for j in 0..angles {
                    let phi = std::f64::consts::TAU * j as f64 / angles as f64;
                    out.push(r * (phi.cos() * u + phi.sin() * v));
                }
            }
            out
        }
    }
}
