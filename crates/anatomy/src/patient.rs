//! The patient generator: a different upper chest for every seed, shaped like a chest and
//! drawn from published subclavian anatomy, with its landmarks placed on the anatomy and its
//! measurements taken on the generated geometry.
//!
//! **Frame.** Patient LPS millimetres (x to the patient's left, y posterior, z superior), the
//! origin at the sternal notch's level on the midline. A right-sided patient is built with the
//! procedure side at negative x; a left-sided one is its mirror image in x, except where the
//! two sides differ (below). The modelled region spans the midline, the procedure side's neck
//! base, shoulder and upper chest: x ∈ [−185, 60] (right; mirrored for the left),
//! y ∈ [−45, 150], z ∈ [−130, 60] mm. Its cut faces (back, sides, top and bottom) are planes
//! seen edge-on from the front.
//!
//! **Body.** The skin is a height field y = S(x, z) (the body is everything behind it): an
//! elliptic torso across the chest and shoulders (half width 190 mm + 3 mm per BMI unit above
//! 25, at least 188 mm: past the acromion, the clavicle's lateral end, with the deltoid over
//! it; the mean adult biacromial breadth is about 365 mm in women and 415 mm in men,
//! Gordon et al., ANSUR II 2012; depth
//! 100 mm; chosen for an adult upper chest), tilted forward below the notch (0.15 mm/mm,
//! chosen), receding 30 mm above the clavicles into the neck base and the supraclavicular
//! fossae (chosen), with a ridge over each clavicle (the skin follows the bone's S-curve) and
//! the suprasternal notch a dip between the clavicular heads (4 mm, chosen). The depth below
//! the skin is the analytic first-order distance `(y − S) / |∇(y − S)|`, the approach of the
//! phantom's skin; every tissue under it is the zero level of its region's distance built from
//! the same analytic shapes ([`Patient::region_volumes`]), so no surface has voxel terraces.
//!
//! **Layers** below the skin, by depth: skin 2 mm (typical of the chest, Gray's Anatomy),
//! subcutaneous fat rising with BMI (3 mm at BMI 18, +0.6 mm per BMI unit, ±1.5 mm; chosen:
//! subcutaneous fat is known to thicken with BMI, no single published slope for the
//! infraclavicular site was at hand), pectoralis major (below the clavicle) and minor
//! (lateral), the chest wall with ribs 1–3 (flat bands 14 × 7 mm, chosen) and the
//! intercostal muscles between them (labelled muscle), the lung inside the cage whose pleural
//! dome rises above the first rib behind the clavicle's medial third (2–3 cm above the
//! clavicle, Moore's Clinically Oriented Anatomy): a capsule of radius 45 mm ending at the
//! midline, placed behind the vein so that the textbook line, continued past the vein's back
//! wall, meets it the drawn vein-to-pleura gap further on (more where the vein would
//! otherwise come nearer the lung), its dome as near behind the junction of the clavicle's
//! medial and middle thirds as that allows.
//!
//! **Drawn from published distributions** (Roger et al. 2017, ultrasound in volunteers, as
//! quoted in issue 12): subclavian vein depth 20 ± 6 mm (the vein's wall below the skin;
//! the part the fat's BMI dependence does not explain is drawn as the muscle cover),
//! transverse diameter 9 ± 2 mm, vein-to-pleura 6 ± 2 mm; the axillary vein (the lateral
//! continuation) 10 ± 2 mm across, 1 mm deeper. The artery lies posterior and superior to the
//! vein (Gray's Anatomy), its lumen 7 ± 1 mm (chosen: adult subclavian artery), the walls
//! 8 ± 2 mm apart (chosen: the anterior scalene between them). The clavicle is 145 ± 10 mm
//! long and 12 ± 1 mm thick (chosen, adult), its medial two thirds convex forward and the
//! lateral third concave (Gray's Anatomy); the subclavius keeps the vein 7 ± 1.5 mm below
//! its lower surface (chosen). BMI, when not given, is drawn from 25 ± 4 (17–40; chosen,
//! adult population). Every draw is truncated to a plausible range.
//!
//! **Left and right differ** (Gray's Anatomy): on the right the brachiocephalic vein is short
//! and runs almost vertically behind the sternoclavicular joint, on the left it is longer and
//! crosses the midline obliquely behind the manubrium; the right subclavian artery rises from
//! the brachiocephalic trunk behind the sternoclavicular joint, the left from the aortic arch,
//! deeper and more vertical.
//!
//! **The textbook line** (`textbook_lines`) is found before the lung and the artery are
//! placed: the insertion site 1–2 cm below the clavicle at the junction of its medial and
//! middle thirds (up to 10 mm lower and 20 mm more lateral where the vein is too deep for a
//! flat line, as one enters further out on a deep vein), the vein target the most medial
//! point of the vein that a straight needle from there reaches clear of bone within
//! [`TEXTBOOK_MAX_SKIN_ANGLE_DEG`] of the skin and heading within
//! [`TEXTBOOK_MAX_NOTCH_HEADING_DEG`] of the notch along it (Braner et al. 2007: aimed at
//! the notch, kept flat); so the score's angle rules (docs/scoring.md) never deduct on it.
//!
//! **Landmarks** are placed by walking straight lines through the anatomy
//! (`first_reached`): a patient where one cannot be placed, where the vein is not clear of
//! bone, or where a needle overshooting the vein's back wall on the textbook line would not
//! reach the lung within [`OVERSHOOT_TO_LUNG_MM`], is rejected and redrawn from the same
//! seed's stream; the number of redraws is reported. The artery target is a point in the
//! artery that a straight needle reaches clear of the vein, bone and lung; the pleura target
//! the nearest point of the lung a straight needle reaches clear of vessels and bone and
//! goes on into for 3 mm (`PLEURA_ENTRY_MM`).
//!
//! **Measurements** ([`Measurements`]) are taken on the generated geometry: the skin's and
//! vessels' surfaces, the lung's boundary and the labels, never the drawn numbers.
//!
//! **Known limits.** The subclavian vein is modelled just below the clavicle (the subclavius
//! between them), not behind its medial third, so the textbook line meets it 3–5 cm in at
//! 32–42° to the skin (seeds 1–12), steeper than the 10–30° a needle passing under the
//! clavicle takes in life. The lung reaches the midline (no trachea or mediastinum). The
//! manubrium and sternum are not modelled as bone; the
//! pectoralis minor, intercostals, scalenes and pleura are labelled muscle. The artery–vein
//! gap is drawn but measures about 2–3 mm less than drawn where the artery's medial origin
//! comes near the vein.

use crate::AnatomyError;
use crate::phantom::{
    LABEL_AIR, LABEL_ARTERY, LABEL_CLAVICLE, LABEL_FAT, LABEL_FIRST_RIB, LABEL_LUNG, LABEL_MUSCLE,
    LABEL_SKIN, LABEL_VEIN, RIB_HALF_MM, nearest_on_polyline, rib_distance, skin_point_over,
};
use crate::rng::Rng;
use clem_geom::{DVec3, Volume};
use clem_scene::landmark;
use rayon::prelude::*;

/// Which side the procedure is on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Side {
    /// The patient's right (negative x).
    #[default]
    Right,
    /// The patient's left (positive x).
    Left,
}

impl Side {
    /// `right` or `left`.
    pub fn name(self) -> &'static str {
        match self {
            Side::Right => "right",
            Side::Left => "left",
        }
    }

    /// Parses `right` or `left`.
    pub fn parse(text: &str) -> Result<Side, AnatomyError> {
        match text {
            "right" => Ok(Side::Right),
            "left" => Ok(Side::Left),
            other => Err(AnatomyError::BadOption(format!(
                "side must be right or left, got '{other}'"
            ))),
        }
    }
}

/// What to generate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PatientOptions {
    /// The seed: the same seed gives the same patient.
    pub seed: u64,
    /// Body mass index, kg/m² (17–45); drawn when `None`.
    pub bmi: Option<f64>,
    /// The procedure side.
    pub side: Side,
}

/// The numbers drawn for one patient (mm unless named otherwise). What the patient's anatomy
/// measures is [`Measurements`]; these are the generator's inputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PatientParams {
    /// Body mass index, kg/m².
    pub bmi: f64,
    /// Subcutaneous fat thickness, mm.
    pub fat_mm: f64,
    /// Depth of the subclavian vein's wall below the skin, mm.
    pub vein_depth_mm: f64,
    /// Subclavian vein diameter, mm.
    pub vein_diameter_mm: f64,
    /// Axillary vein diameter, mm.
    pub axillary_diameter_mm: f64,
    /// Gap between the vein's wall and the lung, mm.
    pub vein_pleura_mm: f64,
    /// Subclavian artery diameter, mm.
    pub artery_diameter_mm: f64,
    /// Gap between the artery's and the vein's walls, mm.
    pub artery_vein_gap_mm: f64,
    /// Clavicle length (sternoclavicular to acromioclavicular joint), mm.
    pub clavicle_length_mm: f64,
    /// Clavicle diameter, mm.
    pub clavicle_diameter_mm: f64,
    /// Gap between the clavicle's lower surface and the vein (the subclavius), mm.
    pub subclavius_mm: f64,
    /// The insertion site's distance below the clavicle's lower edge, mm.
    pub insertion_below_mm: f64,
    /// Height of the pleural dome's top above the clavicle's axis, mm.
    pub dome_above_clavicle_mm: f64,
}

/// The anatomy measured on the generated geometry, mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurements {
    /// Shortest distance from the skin within 30 mm of the insertion site to the vein.
    pub vein_depth_mm: f64,
    /// The vein's equivalent diameter (√(4A/π) of its cross-section at the vein target,
    /// perpendicular to its axis).
    pub vein_diameter_mm: f64,
    /// Shortest distance between the vein and the lung (the lung's boundary within 30 mm of
    /// the vein target).
    pub vein_pleura_mm: f64,
    /// Shortest distance between the artery's and the vein's walls (the vein's within 30 mm of
    /// the vein target).
    pub artery_vein_gap_mm: f64,
    /// Fat thickness at the insertion site, along the skin's inward normal.
    pub fat_thickness_mm: f64,
}

/// A generated patient: its drawn numbers, its landmarks and measurements, and its anatomy
/// as a label function ([`Patient::label_at`]) and a body distance ([`Patient::depth_mm`]).
#[derive(Debug, Clone)]
pub struct Patient {
    /// What was asked.
    pub options: PatientOptions,
    /// What was drawn (for the patient that was kept).
    pub params: PatientParams,
    /// How many drawn patients were rejected before this one.
    pub redraws: u32,
    /// The landmarks, LPS mm: every one of [`landmark::ALL`].
    pub landmarks: Vec<(String, DVec3)>,
    /// The measured anatomy.
    pub measurements: Measurements,
    body: Body,
}

/// Skin thickness, mm (Gray's Anatomy: 1–3 mm on the chest).
pub const SKIN_MM: f64 = 2.0;
/// How far past the vein's back wall the textbook line must reach the lung, mm (issue 12).
pub const OVERSHOOT_TO_LUNG_MM: f64 = 30.0;
/// Drawn patients tried per seed before giving up.
pub const MAX_DRAWS: u32 = 50;
/// The modelled box for a right-sided patient, mm: min and max corners (mirrored in x for a
/// left-sided one).
const BOX_MIN_MM: [f64; 3] = [-185.0, -45.0, -130.0];
/// The box's maximum corner, mm.
const BOX_MAX_MM: [f64; 3] = [60.0, 150.0, 60.0];
/// Depth of the torso's ellipse (front to its centre), mm (chosen).
const TORSO_DEPTH_MM: f64 = 100.0;
/// Forward tilt of the chest below the notch, mm per mm of height (chosen).
const CHEST_TILT: f64 = 0.15;
/// How far the neck base and supraclavicular fossae lie behind the clavicles, mm (chosen).
const NECK_RECESS_MM: f64 = 30.0;
/// Depth of the suprasternal notch's dip, mm (chosen).
const NOTCH_DIP_MM: f64 = 4.0;
/// Thickness of the pectoralis minor where it lies (lateral of x = −75), mm (chosen).
const PECTORALIS_MINOR_MM: f64 = 8.0;
/// The lung's radius, mm: a capsule, its apex a dome of this radius (chosen: an adult upper
/// lobe, whose apex rounds over within about 4 cm of its top, Moore's Clinically Oriented
/// Anatomy).
const LUNG_RADIUS_MM: f64 = 45.0;
/// How far the lung's capsule runs down from its dome's centre, mm (past the modelled box).
const LUNG_LENGTH_MM: f64 = 200.0;
/// The least gap between the lung and the vein anywhere, mm (chosen).
const LUNG_CLEAR_OF_VEIN_MM: f64 = 2.0;
/// How near the vein target the lung's boundary is taken for the vein-to-pleura gap, mm (the
/// gap at the puncture site, as an ultrasound probe over it sees it).
const VEIN_PLEURA_REACH_MM: f64 = 30.0;
/// How far medial of the insertion site the textbook line's vein target is first sought, mm
/// (chosen: the needle meets the vein 3–4 cm in).
const TEXTBOOK_REACH_MM: f64 = 30.0;
/// How far the insertion site moves laterally, per step, when no flat line reaches the vein
/// from the junction of the clavicle's thirds, mm (two steps; chosen: the needle enters
/// further out on a deep vein, for a longer flat path).
const INSERTION_LATERAL_STEP_MM: f64 = 10.0;
/// The steepest textbook line to the skin, degrees: below the score's 45° rule
/// (docs/scoring.md), the technique keeping the needle flat (Braner et al. 2007).
pub const TEXTBOOK_MAX_SKIN_ANGLE_DEG: f64 = 42.0;
/// How far the textbook line may head off the notch along the skin, degrees: below the
/// score's 30° rule.
pub const TEXTBOOK_MAX_NOTCH_HEADING_DEG: f64 = 20.0;
/// Clearance kept around a landmark's needle path, mm (meshes are smoothed, needles wander).
const PATH_CLEARANCE_MM: f64 = 2.0;
/// How far the pleura target's line must go on inside the lung, mm (chosen: three voxels of
/// the patient's 1 mm scene, more than the smoothing moves a surface).
const PLEURA_ENTRY_MM: f64 = 3.0;
/// Medial end of the clavicle's axis (the sternoclavicular joint), |x| mm (chosen).
const CLAVICLE_MEDIAL_X_MM: f64 = 20.0;

/// An axis-aligned box a structure lies in (grown by a margin): points outside it are not
/// tested against the structure, which keeps the label function cheap.
#[derive(Debug, Clone, Copy)]
struct Reach {
    lo: DVec3,
    hi: DVec3,
}

impl Reach {
    /// The box that reaches everything.
    const ALL: Reach = Reach {
        lo: DVec3::splat(f64::NEG_INFINITY),
        hi: DVec3::splat(f64::INFINITY),
    };

    /// The box of `points` grown by `margin` mm.
    fn of(points: impl Iterator<Item = DVec3>, margin: f64) -> Reach {
        let (lo, hi) = points.fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(p), hi.max(p)),
        );
        Reach {
            lo: lo - DVec3::splat(margin),
            hi: hi + DVec3::splat(margin),
        }
    }

    /// Whether `p` lies in the box grown by `margin` mm.
    fn holds_within(&self, p: DVec3, margin: f64) -> bool {
        p.cmpge(self.lo - DVec3::splat(margin)).all()
            && p.cmple(self.hi + DVec3::splat(margin)).all()
    }
}

/// Signed distance from the wall of the tube through `knots` (axis point, radius), mm
/// (negative inside); the radius varies linearly between knots.
pub(crate) fn tube_distance(knots: &[(DVec3, f64)], p: DVec3) -> f64 {
    knots
        .windows(2)
        .map(|w| {
            let ((a, ra), (b, rb)) = (w[0], w[1]);
            let ab = b - a;
            let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
            (p - (a + ab * t)).length() - (ra + (rb - ra) * t)
        })
        .fold(f64::INFINITY, f64::min)
}

/// A tube: a polyline with a radius per knot.
#[derive(Debug, Clone, Default)]
struct Tube {
    knots: Vec<(DVec3, f64)>,
}

impl Tube {
    /// Signed distance from the tube's wall (negative inside), mm.
    fn distance(&self, p: DVec3) -> f64 {
        tube_distance(&self.knots, p)
    }

    fn axis(&self) -> Vec<DVec3> {
        self.knots.iter().map(|k| k.0).collect()
    }

    /// Points on the wall of the part of the tube within `reach` of `centre`: every 0.5 mm
    /// along the axis, 32 around.
    fn wall_points(&self, centre: DVec3, reach: f64) -> Vec<DVec3> {
        let mut out = Vec::new();
        for w in self.knots.windows(2) {
            let ((a, ra), (b, rb)) = (w[0], w[1]);
            let len = a.distance(b);
            let Some(dir) = (b - a).try_normalize() else {
                continue;
            };
            let (u, v) = dir.any_orthonormal_pair();
            let steps = (len / 0.5).ceil().max(1.0) as usize;
            for s in 0..=steps {
                let t = s as f64 / steps as f64;
                let c = a + (b - a) * t;
                if c.distance(centre) > reach {
                    continue;
                }
                let r = ra + (rb - ra) * t;
                for k in 0..32 {
                    let phi = f64::from(k) * std::f64::consts::TAU / 32.0;
                    out.push(c + (u * phi.cos() + v * phi.sin()) * r);
                }
            }
        }
        out
    }
}

/// The anatomy of one patient in the right-sided frame (procedure side at negative x).
#[derive(Debug, Clone)]
struct Body {
    torso_half_width: f64,
    fat: f64,
    pectoralis: f64,
    clavicle_length: f64,
    clavicle_radius: f64,
    clavicle_cover: f64,
    clavicle: Vec<DVec3>,
    ribs: [Vec<DVec3>; 3],
    vein: Tube,
    artery: Tube,
    lung_centre: DVec3,
    /// The insertion site on the skin, mm.
    insertion: DVec3,
    /// The vein target: the point of the vein's axis the textbook line aims at, mm.
    vein_target: DVec3,
    /// Where the clavicle, the ribs, the vein and the artery lie.
    reach: [Reach; 6],
}

fn smoothstep(lo: f64, hi: f64, x: f64) -> f64 {
    let t = ((x - lo) / (hi - lo)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

impl Body {
    /// Height of the clavicle's axis at |x| = `u` mm (rising laterally, Gray's Anatomy:
    /// the acromial end lies higher than the sternal end; 0.12 mm/mm chosen).
    fn clavicle_z(&self, u: f64) -> f64 {
        -2.0 + 0.12 * (u - CLAVICLE_MEDIAL_X_MM).max(0.0)
    }

    /// The clavicle's S-curve at |x| = `u`: how far forward of its mean line it lies, mm
    /// (the medial two thirds convex forward, the lateral third concave; 5 mm chosen).
    fn clavicle_bow(&self, u: f64) -> f64 {
        let t = ((u - CLAVICLE_MEDIAL_X_MM) / self.clavicle_length).clamp(0.0, 1.0);
        if t < 2.0 / 3.0 {
            5.0 * (std::f64::consts::PI * t * 1.5).sin()
        } else {
            -3.0 * (std::f64::consts::PI * (t - 2.0 / 3.0) * 3.0).sin()
        }
    }

    /// The skin without the clavicles' ridges.
    fn skin_base(&self, x: f64, z: f64) -> f64 {
        let u = x.abs();
        let w = (u / self.torso_half_width).min(0.995);
        let torso = TORSO_DEPTH_MM * (1.0 - (1.0 - w * w).sqrt());
        // Forward below the notch (smoothly from 10 mm down).
        let below = -z - 10.0;
        let tilt = -CHEST_TILT * (below + (below * below + 100.0).sqrt()) / 2.0;
        let zc = self.clavicle_z(u.max(CLAVICLE_MEDIAL_X_MM));
        let neck = NECK_RECESS_MM * smoothstep(zc + 2.0, zc + 40.0, z);
        let notch =
            NOTCH_DIP_MM * (-(x / 12.0).powi(2) / 2.0 - ((z - 2.0) / 10.0).powi(2) / 2.0).exp();
        torso + tilt + neck + notch
    }

    /// How far the skin stands out over the clavicle at |x| = `u` (follows the S-curve), mm.
    fn ridge(&self, u: f64) -> f64 {
        let ends = smoothstep(CLAVICLE_MEDIAL_X_MM - 6.0, CLAVICLE_MEDIAL_X_MM + 4.0, u)
            * (1.0
                - smoothstep(
                    CLAVICLE_MEDIAL_X_MM + self.clavicle_length - 10.0,
                    CLAVICLE_MEDIAL_X_MM + self.clavicle_length + 10.0,
                    u,
                ));
        (4.0 + 0.6 * self.clavicle_bow(u)).max(0.0) * ends
    }

    /// The skin: y of the body's front surface at (x, z), mm.
    fn skin(&self, x: f64, z: f64) -> f64 {
        let u = x.abs();
        let zc = self.clavicle_z(u);
        let width = self.clavicle_radius + 4.0;
        self.skin_base(x, z) - self.ridge(u) * (-((z - zc) / width).powi(2) / 2.0).exp()
    }

    /// Depth below the skin, mm (negative outside), to first order.
    fn depth(&self, p: DVec3) -> f64 {
        const H: f64 = 0.25;
        let s = self.skin(p.x, p.z);
        let sx = (self.skin(p.x + H, p.z) - self.skin(p.x - H, p.z)) / (2.0 * H);
        let sz = (self.skin(p.x, p.z + H) - self.skin(p.x, p.z - H)) / (2.0 * H);
        (p.y - s) / (1.0 + sx * sx + sz * sz).sqrt()
    }

    /// The point `depth` mm behind the skin at (x, z), along y.
    fn under(&self, x: f64, z: f64, depth: f64) -> DVec3 {
        DVec3::new(x, self.skin(x, z) + depth, z)
    }

    /// Depth of the chest wall's outer surface (the ribs' front) below the skin, mm.
    fn wall_depth(&self, x: f64) -> f64 {
        SKIN_MM + self.fat + self.pectoralis + PECTORALIS_MINOR_MM * smoothstep(60.0, 90.0, x.abs())
    }

    /// How far `p` lies inside the lung's boundary, mm (negative outside): the capsule's
    /// distance, the lung ending at the midline (the mediastinum between the lungs).
    fn lung_inside_mm(&self, p: DVec3) -> f64 {
        let top = self.lung_centre;
        let below = (top.z - p.z).clamp(0.0, LUNG_LENGTH_MM);
        (LUNG_RADIUS_MM - p.distance(DVec3::new(top.x, top.y, top.z - below))).min(-p.x)
    }

    /// A point on the lung's boundary: `polar` radians from the dome's top over the dome (to
    /// π/2), then down the side by the same arc length; `azimuth` around the vertical.
    fn lung_surface(&self, polar: f64, azimuth: f64) -> DVec3 {
        let around = DVec3::new(azimuth.cos(), azimuth.sin(), 0.0);
        if polar <= std::f64::consts::FRAC_PI_2 {
            self.lung_centre + (around * polar.sin() + DVec3::Z * polar.cos()) * LUNG_RADIUS_MM
        } else {
            let down = LUNG_RADIUS_MM * (polar - std::f64::consts::FRAC_PI_2);
            self.lung_centre + around * LUNG_RADIUS_MM - DVec3::Z * down
        }
    }

    /// The skin's unit inward normal over `p` (the gradient of the depth).
    fn inward_normal(&self, p: DVec3) -> DVec3 {
        const H: f64 = 0.25;
        let g = |d: DVec3| (self.depth(p + d * H) - self.depth(p - d * H)) / (2.0 * H);
        DVec3::new(g(DVec3::X), g(DVec3::Y), g(DVec3::Z)).normalize_or(DVec3::Y)
    }

    /// How far `p` lies inside structure `label` (one of [`STRUCTURES`]), mm, negative
    /// outside (the ribs' scaled band distance times their half height, the rest exact
    /// distances); `depth` is [`Body::depth`] at `p`. Outside a structure's reach box grown
    /// by `margin` mm the value is only known to be below `-margin` and is returned as
    /// `-margin.max(1)`.
    fn structure_in(&self, label: u8, p: DVec3, depth: f64, margin: f64) -> f64 {
        // The skeleton lies on both sides of the midline.
        let m = DVec3::new(-p.x.abs(), p.y, p.z);
        let far = -margin.max(1.0);
        let [clavicle, rib1, rib2, rib3, vein, artery] = self.reach;
        let within = |reach: Reach, q: DVec3| reach.holds_within(q, margin);
        match label {
            LABEL_CLAVICLE if within(clavicle, m) => {
                self.clavicle_radius - crate::phantom::polyline_distance_to(m, &self.clavicle)
            }
            LABEL_FIRST_RIB => [rib1, rib2, rib3]
                .iter()
                .zip(&self.ribs)
                .filter(|(reach, _)| within(**reach, m))
                .map(|(_, rib)| {
                    (1.0 - rib_distance(m, rib.windows(2).map(|w| [w[0], w[1]]))) * RIB_HALF_MM[0]
                })
                .fold(far, f64::max),
            // The vessels and the lung on the procedure side of x = 25 mm only.
            LABEL_VEIN if within(vein, p) => (-self.vein.distance(p)).min(25.0 - p.x),
            LABEL_ARTERY if within(artery, p) => (-self.artery.distance(p)).min(25.0 - p.x),
            LABEL_LUNG => self
                .lung_inside_mm(p)
                .min(depth - (self.wall_depth(p.x) + 2.0 * RIB_HALF_MM[0] + 1.0)),
            _ => far,
        }
    }

    /// The label at `p` in the right-sided frame.
    fn label(&self, p: DVec3) -> u8 {
        let depth = self.depth(p);
        if depth < 0.0 {
            return LABEL_AIR;
        }
        if depth < SKIN_MM {
            return LABEL_SKIN;
        }
        if let Some(&structure) = STRUCTURES
            .iter()
            .find(|&&l| self.structure_in(l, p, depth, 0.0) >= 0.0)
        {
            return structure;
        }
        if depth < SKIN_MM + self.fat {
            return LABEL_FAT;
        }
        LABEL_MUSCLE
    }

    /// How far `p` lies inside the region of each tissue under the skin ([`REGIONS`]), mm,
    /// negative outside, to first order: a structure's own distance cut by the body under the
    /// skin and by the structures before it in [`STRUCTURES`]; fat and muscle are their layers
    /// cut by every structure. Exact to within 3 mm of a region's boundary (further out it is
    /// only known to be outside), which is what its zero level needs.
    fn regions_in(&self, p: DVec3) -> [f64; REGIONS.len()] {
        const MARGIN: f64 = 3.0;
        let depth = self.depth(p);
        let under = depth - SKIN_MM;
        let mut out = [0.0; REGIONS.len()];
        let mut before = f64::NEG_INFINITY;
        for (n, &structure) in STRUCTURES.iter().enumerate() {
            let inside = self.structure_in(structure, p, depth, MARGIN);
            out[n] = inside.min(under).min(-before);
            before = before.max(inside);
        }
        out[STRUCTURES.len()] = under.min(SKIN_MM + self.fat - depth).min(-before);
        out[STRUCTURES.len() + 1] = (depth - SKIN_MM - self.fat).min(-before);
        out
    }
}

/// The structures under the skin in the order they take a point: a point inside two is the
/// first's.
const STRUCTURES: [u8; 5] = [
    LABEL_CLAVICLE,
    LABEL_FIRST_RIB,
    LABEL_VEIN,
    LABEL_ARTERY,
    LABEL_LUNG,
];

/// The tissues under the skin whose regions [`Patient::region_volumes`] gives: the structures,
/// then fat and muscle.
pub const REGIONS: [u8; 7] = [
    LABEL_CLAVICLE,
    LABEL_FIRST_RIB,
    LABEL_VEIN,
    LABEL_ARTERY,
    LABEL_LUNG,
    LABEL_FAT,
    LABEL_MUSCLE,
];

/// Draws one patient's numbers.
fn draw(rng: &mut Rng, bmi: Option<f64>) -> PatientParams {
    let bmi = bmi.unwrap_or_else(|| rng.normal(25.0, 4.0, 17.0, 40.0));
    let fat_mm = (3.0 + 0.6 * (bmi - 18.0) + rng.normal(0.0, 1.5, -3.0, 3.0)).max(1.5);
    // The vein's depth: 20 ± 6 mm over the population (Roger et al. 2017). The fat explains
    // part of its spread (BMI sd 4 × 0.6 and ±1.5 mm: about 2.9 mm); the muscle cover over
    // the vein is drawn for the rest, 9.5 ± 6 mm truncated at 3 mm (chosen so that the
    // measured depths of the kept patients match the published mean and spread: the
    // truncation raises the mean by about 1 mm and narrows the spread, and patients whose
    // shallow vein leaves no clear needle path are redrawn).
    let cover = rng.normal(9.5, 6.0, 3.0, 30.0);
    PatientParams {
        bmi,
        fat_mm,
        vein_depth_mm: SKIN_MM + fat_mm + cover,
        vein_diameter_mm: rng.normal(9.0, 2.0, 5.0, 14.0),
        axillary_diameter_mm: rng.normal(10.0, 2.0, 6.0, 15.0),
        vein_pleura_mm: rng.normal(6.0, 2.0, 2.0, 12.0),
        artery_diameter_mm: rng.normal(7.0, 1.0, 5.0, 9.5),
        artery_vein_gap_mm: rng.normal(8.0, 2.0, 4.0, 14.0),
        clavicle_length_mm: rng.normal(145.0, 10.0, 125.0, 165.0),
        clavicle_diameter_mm: rng.normal(12.0, 1.0, 10.0, 14.0),
        subclavius_mm: rng.normal(7.0, 1.5, 5.5, 10.0),
        insertion_below_mm: rng.uniform(10.0, 20.0),
        dome_above_clavicle_mm: rng.uniform(20.0, 30.0),
    }
}

/// Builds the body from drawn numbers; `None` when the pieces do not fit together (the vein
/// not clear of bone, the lung not placeable at the drawn gap).
fn build(params: &PatientParams, side: Side) -> Option<Body> {
    let mut body = Body::unplaced(params);
    body.clavicle = body.clavicle_axis();
    // The pectoralis major: what the drawn vein depth leaves under the fat (at least 4 mm),
    // less the subclavius and clavipectoral fascia in front of the vein (3 mm, chosen).
    body.pectoralis = (params.vein_depth_mm - SKIN_MM - params.fat_mm - 3.0).max(4.0);
    body.vein = Tube {
        knots: body.vein_knots(params, side),
    };
    // The vein must clear the clavicle (the subclavius between them).
    if !body.clear_of_clavicle(&body.vein, 1.5) {
        return None;
    }
    body.ribs = body.rib_axes()?;
    // The textbook line and the lung behind it, chosen before the artery is placed (nothing
    // is lung yet): the first candidate line whose lung can be placed.
    let (insertion, vein_target, lung_centre) = textbook_lines(&body, params)
        .into_iter()
        .find_map(|(insertion, vein_target)| {
            let mut trial = body.clone();
            trial.insertion = insertion;
            trial.vein_target = vein_target;
            place_lung(&trial, params).map(|lung| (insertion, vein_target, lung))
        })?;
    body.insertion = insertion;
    body.vein_target = vein_target;
    body.lung_centre = lung_centre;
    body.artery = Tube {
        knots: body.artery_knots(params, side)?,
    };
    body.reach = body.reaches();
    let clear = body.clear_of_clavicle(&body.artery, 1.0)
        && body
            .artery
            .knots
            .iter()
            .all(|(c, r)| -body.lung_inside_mm(*c) >= r + 1.5);
    clear.then_some(body)
}

impl Body {
    /// The body of `params` with nothing placed yet: its layers and the clavicle's size, no
    /// bones, vessels or lung.
    fn unplaced(params: &PatientParams) -> Body {
        Body {
            // At least 188 mm, so the skin stays curved to the modelled box's lateral face
            // (185 mm) and no flat shelf of body shows beside the chest.
            torso_half_width: (190.0 + 3.0 * (params.bmi - 25.0)).clamp(188.0, 235.0),
            fat: params.fat_mm,
            pectoralis: 0.0,
            clavicle_length: params.clavicle_length_mm,
            clavicle_radius: params.clavicle_diameter_mm / 2.0,
            // Skin, half the fat (it thins over the bone, chosen) and 2 mm of periosteum and
            // platysma over the clavicle (chosen).
            clavicle_cover: SKIN_MM + 0.5 * params.fat_mm + 2.0,
            clavicle: Vec::new(),
            ribs: [Vec::new(), Vec::new(), Vec::new()],
            vein: Tube::default(),
            artery: Tube::default(),
            // Nowhere until placed: nothing is lung before the lung is built.
            lung_centre: DVec3::splat(1e6),
            insertion: DVec3::ZERO,
            vein_target: DVec3::ZERO,
            reach: [Reach::ALL; 6],
        }
    }

    /// The clavicle's axis, medial to lateral: its centre behind the skin's ridge by the
    /// cover and the radius.
    fn clavicle_axis(&self) -> Vec<DVec3> {
        (0..=16)
            .map(|n| {
                let u = CLAVICLE_MEDIAL_X_MM + self.clavicle_length * f64::from(n) / 16.0;
                let z = self.clavicle_z(u);
                let top = self.skin_base(-u, z) - self.ridge(u);
                DVec3::new(-u, top + self.clavicle_cover + self.clavicle_radius, z)
            })
            .collect()
    }

    /// The vein's knots: the subclavian under the clavicle's medial and middle thirds, the
    /// vein's wall `vein_depth_mm` below the skin, its top `subclavius_mm` below the
    /// clavicle's lower surface; the axillary vein laterally, descending; the brachiocephalic
    /// vein medially (short and vertical on the right, oblique across the midline on the
    /// left).
    fn vein_knots(&self, params: &PatientParams, side: Side) -> Vec<(DVec3, f64)> {
        let r_v = params.vein_diameter_mm / 2.0;
        let r_ax = params.axillary_diameter_mm / 2.0;
        let vein_at = |x: f64, depth: f64, r: f64, dz: f64| {
            let u = x.abs();
            let z = self.clavicle_z(u) - self.clavicle_radius - params.subclavius_mm - r + dz;
            let s = self.under(x, z, 0.0);
            (s + self.inward_normal(s) * (depth + r), r)
        };
        let d = params.vein_depth_mm;
        let mut vein = match side {
            Side::Right => vec![
                vein_at(-12.0, d, r_v, -60.0),
                vein_at(-16.0, d, r_v, -30.0),
                vein_at(-24.0, d, r_v, -6.0),
            ],
            Side::Left => vec![
                vein_at(15.0, d, r_v, -28.0),
                vein_at(-4.0, d, r_v, -14.0),
                vein_at(-24.0, d, r_v, -4.0),
            ],
        };
        for x in [-35.0, -50.0, -65.0, -80.0, -95.0] {
            vein.push(vein_at(x, d, r_v, 0.0));
        }
        let lateral = -(CLAVICLE_MEDIAL_X_MM + self.clavicle_length);
        vein.push(vein_at(-110.0, d + 1.0, r_ax, -6.0));
        vein.push(vein_at(lateral.max(-180.0), d + 1.0, r_ax, -30.0));
        vein
    }

    /// Whether every knot of `tube` keeps `gap` mm from the clavicle's surface.
    fn clear_of_clavicle(&self, tube: &Tube, gap: f64) -> bool {
        tube.knots.iter().all(|(c, r)| {
            crate::phantom::polyline_distance_to(*c, &self.clavicle) - self.clavicle_radius - r
                >= gap
        })
    }

    /// The axes of ribs 1–3. Rib 1: under the subclavian vein (it lies on the rib's upper
    /// surface), from the manubrium to the rib's lateral border, then back towards T1. Ribs
    /// 2 and 3: on the chest wall, their anterior ends 50 and 80 mm below the notch, rising
    /// laterally (chosen).
    fn rib_axes(&self) -> Option<[Vec<DVec3>; 3]> {
        let knots = &self.vein.knots;
        let (c, r) = *knots.get(3)?;
        let mut rib1 = vec![DVec3::new(-26.0, c.y - 6.0, c.z - r - RIB_HALF_MM[0] - 8.0)];
        for &(c, r) in knots.get(3..8)? {
            rib1.push(c + DVec3::new(0.0, 4.0, -(r + RIB_HALF_MM[0] + 0.8)));
        }
        let last = *rib1.last()?;
        rib1.push(last + DVec3::new(-14.0, 18.0, 2.0));
        rib1.push(last + DVec3::new(-10.0, 40.0, 10.0));
        rib1.push(last + DVec3::new(10.0, 60.0, 18.0));
        let wall_rib = |z0: f64| -> Vec<DVec3> {
            (0..=10)
                .map(|n| {
                    let x = -25.0 - 12.0 * f64::from(n);
                    let z = z0 + 0.25 * (-25.0 - x).abs();
                    self.under(x, z, self.wall_depth(x) + RIB_HALF_MM[0])
                })
                .collect()
        };
        Some([rib1, wall_rib(-50.0), wall_rib(-80.0)])
    }

    /// The artery's knots: posterior and superior to the vein, the anterior scalene between
    /// their walls; its origin kept medial of the lung, and raised over the pleural dome
    /// where it would come within 2 mm of the lung (the lung is placed).
    fn artery_knots(&self, params: &PatientParams, side: Side) -> Option<Vec<(DVec3, f64)>> {
        let r_a = params.artery_diameter_mm / 2.0;
        let up = 65f64.to_radians();
        let offset = DVec3::new(0.0, up.cos(), up.sin());
        // Laterally the axillary artery stays higher while the vein descends into the axilla
        // (Gray's Anatomy): the lateral knots rise 8 and 20 mm over the vein's offset (chosen).
        let rise = [0.0, 0.0, 0.0, 0.0, 0.0, 8.0, 20.0];
        let mut artery: Vec<(DVec3, f64)> = self
            .vein
            .knots
            .get(3..)?
            .iter()
            .zip(rise)
            .map(|(&(c, r), up)| {
                (
                    c + offset * (r + params.artery_vein_gap_mm + r_a) + DVec3::Z * up,
                    r_a,
                )
            })
            .collect();
        let first = artery.first()?.0;
        let origin = match side {
            Side::Right => vec![
                (first + DVec3::new(14.0, 18.0, -45.0), r_a + 1.0),
                (first + DVec3::new(8.0, 10.0, -18.0), r_a),
            ],
            Side::Left => vec![
                (first + DVec3::new(8.0, 35.0, -60.0), r_a + 1.0),
                (first + DVec3::new(4.0, 20.0, -25.0), r_a),
            ],
        };
        artery.splice(0..0, origin);
        // The origin stays medial of the lung (in the mediastinum): moved towards the midline
        // where it would come within 2 mm of it; further out the artery arches over the
        // pleural dome (Gray's Anatomy): moved out from the lung's axis.
        for (i, knot) in artery.iter_mut().enumerate() {
            let c = self.lung_centre;
            let out = (knot.0 - DVec3::new(c.x, c.y, knot.0.z.min(c.z))).normalize_or(DVec3::Z);
            let step = if i < 2 { DVec3::X } else { out };
            let mut moved = 0.0;
            while -self.lung_inside_mm(knot.0) < knot.1 + 2.0 && moved < 40.0 {
                knot.0 += step;
                moved += 1.0;
            }
        }
        Some(artery)
    }

    /// The boxes the clavicle, the ribs, the vein and the artery lie in (their radii and
    /// 0.5 mm beyond).
    fn reaches(&self) -> [Reach; 6] {
        let tube_reach = |t: &Tube| {
            let r = t.knots.iter().map(|k| k.1).fold(0.0, f64::max);
            Reach::of(t.knots.iter().map(|k| k.0), r + 0.5)
        };
        let rib_reach = |rib: &[DVec3]| Reach::of(rib.iter().copied(), RIB_HALF_MM[1] + 0.5);
        [
            Reach::of(self.clavicle.iter().copied(), self.clavicle_radius + 0.5),
            rib_reach(&self.ribs[0]),
            rib_reach(&self.ribs[1]),
            rib_reach(&self.ribs[2]),
            tube_reach(&self.vein),
            tube_reach(&self.artery),
        ]
    }
}

/// Walks from `from` along `direction` in 0.5 mm steps (up to 150 mm) and returns the unit
/// direction and the first point labelled `target`, if every point before it, and every point
/// [`PATH_CLEARANCE_MM`] beside the path, is skin, fat, muscle or air (what a needle may
/// cross) or the target.
fn first_reached(body: &Body, from: DVec3, direction: DVec3, target: u8) -> Option<(DVec3, DVec3)> {
    let dir = direction.try_normalize()?;
    let (u, v) = dir.any_orthonormal_pair();
    for step in 1..=300 {
        let p = from + dir * (0.5 * f64::from(step));
        if body.label(p) == target {
            return Some((dir, p));
        }
        let beside = (0..8).map(|k| {
            let a = f64::from(k) * std::f64::consts::FRAC_PI_4;
            p + (u * a.cos() + v * a.sin()) * PATH_CLEARANCE_MM
        });
        for q in std::iter::once(p).chain(beside) {
            let l = body.label(q);
            if l != target && !matches!(l, LABEL_SKIN | LABEL_FAT | LABEL_MUSCLE | LABEL_AIR) {
                return None;
            }
        }
    }
    None
}

/// The candidate textbook lines of a body without its artery and lung, in the order they
/// are tried: the insertion site and the vein target.
///
/// The insertion site lies `insertion_below_mm` (then up to 10 mm further) below the
/// clavicle's lower edge at the junction of its medial and middle thirds, and the needle,
/// aimed at the suprasternal notch, is kept flat against the chest wall as it passes under
/// the clavicle (the infraclavicular landmark technique, Braner et al., N Engl J Med
/// 2007;357:e26). The vein targets are points of the subclavian vein's axis, from
/// [`TEXTBOOK_REACH_MM`] medial of the insertion site outwards, that a straight needle
/// reaches clear of bone, no steeper than [`TEXTBOOK_MAX_SKIN_ANGLE_DEG`] to the skin and
/// heading within [`TEXTBOOK_MAX_NOTCH_HEADING_DEG`] of the notch along the skin.
fn textbook_lines(body: &Body, params: &PatientParams) -> Vec<(DVec3, DVec3)> {
    let x_ins = -(CLAVICLE_MEDIAL_X_MM + params.clavicle_length_mm / 3.0);
    let notch = body.under(0.0, 2.0, 0.0);
    let axis = body.vein.axis();
    (0..=2)
        .flat_map(|lateral| (0..=4).map(move |k| (lateral, k)))
        .flat_map(|(lateral, k)| {
            let x_site = x_ins - INSERTION_LATERAL_STEP_MM * f64::from(lateral);
            let below = params.insertion_below_mm + 2.5 * f64::from(k);
            let z_ins = body.clavicle_z(x_site.abs()) - body.clavicle_radius - below;
            let insertion = body.under(x_site, z_ins, 0.0);
            let inward = body.inward_normal(insertion);
            let along_skin = move |d: DVec3| (d - inward * d.dot(inward)).normalize_or_zero();
            let axis = &axis;
            (0..=(TEXTBOOK_REACH_MM / 2.5) as u32)
                .map(move |n| {
                    let x = x_ins + TEXTBOOK_REACH_MM - 2.5 * f64::from(n);
                    let p = nearest_on_polyline(axis, DVec3::new(x, insertion.y + 25.0, z_ins));
                    // Exactly at this x on the subclavian part (which runs along x).
                    nearest_on_polyline(axis, DVec3::new(x, p.y, p.z))
                })
                .filter(move |&p| {
                    let d = (p - insertion).normalize_or_zero();
                    let to_skin = 90.0 - d.angle_between(inward).to_degrees();
                    let heading = along_skin(d)
                        .angle_between(along_skin(notch - insertion))
                        .to_degrees();
                    to_skin <= TEXTBOOK_MAX_SKIN_ANGLE_DEG
                        && heading <= TEXTBOOK_MAX_NOTCH_HEADING_DEG
                        && first_reached(body, insertion, p - insertion, LABEL_VEIN).is_some()
                })
                .map(move |p| (insertion, p))
        })
        .collect()
}

/// Where the lung's centre (its dome's centre) goes for a body's textbook line: its dome's
/// top `dome_above_clavicle_mm` above the clavicle's axis (the cupula, Moore's Clinically
/// Oriented Anatomy), its boundary `vein_pleura_mm` past the vein's back wall on the line, so
/// that a needle overshooting the vein meets the pleura (the complication the technique's
/// flat angle avoids). Of the centres that do both, behind the line, the one nearest behind
/// the junction of the clavicle's medial and middle thirds whose lung keeps
/// [`LUNG_CLEAR_OF_VEIN_MM`] from the whole vein and which the line meets no more than 60°
/// from the boundary's normal; `None` when none does.
fn place_lung(body: &Body, params: &PatientParams) -> Option<DVec3> {
    let d = (body.vein_target - body.insertion).try_normalize()?;
    // Out through the vein's back wall.
    let mut back = body.vein_target;
    while body.vein.distance(back) < 0.0 {
        back += d * 0.1;
    }
    let x_nominal = -(CLAVICLE_MEDIAL_X_MM + params.clavicle_length_mm / 4.0);
    let centre_z =
        body.clavicle_z(x_nominal.abs()) + params.dome_above_clavicle_mm - LUNG_RADIUS_MM;
    let near_vein = body.vein.wall_points(body.vein_target, 40.0);
    let whole_vein = body.vein.wall_points(body.vein_target, f64::INFINITY);
    let mut trial = body.clone();
    let mut clearance = |centre: DVec3, wall: &[DVec3]| {
        trial.lung_centre = centre;
        wall.iter()
            .map(|&p| -trial.lung_inside_mm(p))
            .fold(f64::INFINITY, f64::min)
    };
    // The line meets the lung the drawn gap past the back wall, or further where the vein
    // would come nearer than the drawn gap to the lung elsewhere.
    // In 1 mm steps, up to 2 mm short of the overshoot's limit.
    let steps = (OVERSHOOT_TO_LUNG_MM - 2.0 - params.vein_pleura_mm).max(0.0) as u32;
    (0..=steps).find_map(|k| {
        let hit = back + d * (params.vein_pleura_mm + f64::from(k));
        let rho2 = LUNG_RADIUS_MM.powi(2) - (centre_z - hit.z).powi(2);
        if rho2 <= 0.0 {
            return None;
        }
        let rho = rho2.sqrt();
        (0..=60)
            .map(|n| f64::from(3 * n).to_radians())
            .map(|phi| DVec3::new(hit.x + rho * phi.cos(), hit.y + rho * phi.sin(), centre_z))
            .filter(|c| (*c - hit).dot(d) >= 0.5 * LUNG_RADIUS_MM)
            .filter(|c| clearance(*c, &near_vein) >= params.vein_pleura_mm - 0.25)
            .min_by(|a, b| (a.x - x_nominal).abs().total_cmp(&(b.x - x_nominal).abs()))
            .filter(|c| clearance(*c, &whole_vein) >= LUNG_CLEAR_OF_VEIN_MM)
    })
}

/// The landmarks of a body in its right-sided frame, or `None` when one cannot be placed or
/// the textbook line (the artery now placed) is blocked or its overshoot misses the lung.
fn place_landmarks(body: &Body) -> Option<Vec<(&'static str, DVec3)>> {
    let depth = |p: DVec3| body.depth(p);
    let (insertion, vein_target) = (body.insertion, body.vein_target);
    let (x_ins, z_ins) = (insertion.x, insertion.z);
    if first_reached(body, insertion, vein_target - insertion, LABEL_VEIN).is_none()
        || !overshoot_reaches_lung(body, insertion, vein_target)
    {
        return None;
    }
    // The artery target: the point of the artery's axis nearest the insertion site's x that a
    // straight needle reaches clear of the vein, bone and lung (aiming too cephalad and
    // posterior).
    let artery_axis = body.artery.axis();
    let artery_target = (0..=40)
        .map(|n| x_ins - f64::from(n / 2) * 2.5 * if n % 2 == 0 { 1.0 } else { -1.0 })
        .flat_map(|x| {
            let near = nearest_on_polyline(
                &artery_axis,
                DVec3::new(x, insertion.y + 40.0, z_ins + 20.0),
            );
            let centre = nearest_on_polyline(&artery_axis, DVec3::new(x, near.y, near.z));
            // The axis, then points 0.6 of the radius off it, the side facing the needle
            // first.
            let r = 0.6 * body.artery.distance(centre).abs();
            let (u, v) = (centre - insertion)
                .normalize_or(DVec3::Y)
                .any_orthonormal_pair();
            std::iter::once(centre).chain((0..8).map(move |k| {
                let a = f64::from(k) * std::f64::consts::FRAC_PI_4;
                centre + (u * a.cos() + v * a.sin()) * r
            }))
        })
        .find(|&p| first_reached(body, insertion, p - insertion, LABEL_ARTERY).is_some());
    let artery_target = artery_target?;
    // The pleura target: the point over the lung nearest the insertion site that a straight
    // needle reaches clear of vessels and bone (a needle aimed too steeply), 0.75 mm before
    // the lung.
    let pleura_target = (0..=20)
        .flat_map(|polar| (0..24).map(move |azimuth| (polar, azimuth)))
        .filter_map(|(polar, azimuth)| {
            let aim = body.lung_surface(
                f64::from(polar) * 7.5f64.to_radians(),
                f64::from(azimuth) * 15f64.to_radians(),
            );
            first_reached(body, insertion, aim - insertion, LABEL_LUNG)
                // The line must go on into the lung for PLEURA_ENTRY_MM, not graze its
                // boundary, which the smoothed lung mesh would miss.
                .filter(|&(dir, lung)| {
                    (1..=(PLEURA_ENTRY_MM / 0.5) as u32)
                        .all(|k| body.label(lung + dir * (0.5 * f64::from(k))) == LABEL_LUNG)
                })
                .map(|(dir, lung)| lung - dir * 0.75)
        })
        .min_by(|a, b| a.distance(insertion).total_cmp(&b.distance(insertion)));
    let pleura_target = pleura_target?;
    // The sternal notch: where a line from the front on the midline at the notch's height
    // meets the skin.
    let sternal_notch = (0..400)
        .map(|n| DVec3::new(0.0, BOX_MIN_MM[1] + 0.25 * f64::from(n), 2.0))
        .find(|&p| body.label(p) != LABEL_AIR)?;
    let clavicle_point = skin_point_over(depth, nearest_on_polyline(&body.clavicle, insertion));
    Some(vec![
        (landmark::INSERTION_SITE, insertion),
        (landmark::VEIN_TARGET, vein_target),
        (landmark::ARTERY_TARGET, artery_target),
        (landmark::PLEURA_TARGET, pleura_target),
        (landmark::STERNAL_NOTCH, sternal_notch),
        (landmark::CLAVICLE_POINT, clavicle_point),
    ])
}

/// Whether the straight line from `insertion` through `target` (in the vein) reaches the
/// lung within [`OVERSHOOT_TO_LUNG_MM`] past the vein's back wall.
fn overshoot_reaches_lung(body: &Body, insertion: DVec3, target: DVec3) -> bool {
    let Some(dir) = (target - insertion).try_normalize() else {
        return false;
    };
    let mut p = target;
    // Out through the back wall.
    for _ in 0..200 {
        if body.label(p) != LABEL_VEIN {
            break;
        }
        p += dir * 0.25;
    }
    (0..=(OVERSHOOT_TO_LUNG_MM / 0.25) as usize)
        .any(|n| body.label(p + dir * (0.25 * n as f64)) == LABEL_LUNG)
}

/// Measures the anatomy on the generated geometry (right-sided frame).
fn measure(body: &Body, insertion: DVec3, vein_target: DVec3) -> Measurements {
    // Skin points within 30 mm of the insertion site (the surface is y = S(x, z)).
    let skin: Vec<DVec3> = (-60..=60)
        .flat_map(|i| (-60..=60).map(move |k| (i, k)))
        .map(|(i, k)| {
            let (x, z) = (
                insertion.x + 0.5 * f64::from(i),
                insertion.z + 0.5 * f64::from(k),
            );
            body.under(x, z, 0.0)
        })
        .filter(|p| p.distance(insertion) <= 30.0)
        .collect();
    // The distance to the vein is its tube's (the vein is the tube, clear of bone).
    let to_vein = |points: &[DVec3]| {
        points
            .par_iter()
            .map(|p| body.vein.distance(*p))
            .reduce(|| f64::INFINITY, f64::min)
    };
    let vein_depth_mm = to_vein(&skin);
    // The lung's boundary: points of its capsule (the dome and 80 mm of its side) where the
    // lung label holds 0.3 mm inside, near the vein target.
    let lung: Vec<DVec3> = (0..=220)
        .flat_map(|polar| (0..240).map(move |azimuth| (polar, azimuth)))
        .filter_map(|(polar, azimuth)| {
            let q = body.lung_surface(
                f64::from(polar) * 0.75f64.to_radians(),
                f64::from(azimuth) * 1.5f64.to_radians(),
            );
            let c = body.lung_centre;
            let inward = (DVec3::new(c.x, c.y, q.z.min(c.z)) - q).normalize_or_zero();
            (q.distance(vein_target) < VEIN_PLEURA_REACH_MM
                && body.label(q + inward * 0.3) == LABEL_LUNG)
                .then_some(q)
        })
        .collect();
    let vein_pleura_mm = to_vein(&lung);
    let artery_vein_gap_mm = to_vein(&body.artery.wall_points(vein_target, 40.0));
    // The vein's cross-section at the target, perpendicular to its axis: labels on a 0.2 mm
    // grid 16 mm across (the widest drawn vein is 14 mm).
    let axis = body.vein.axis();
    let along = (nearest_on_polyline(&axis, vein_target + DVec3::X * 1.0)
        - nearest_on_polyline(&axis, vein_target - DVec3::X * 1.0))
    .normalize_or_zero();
    let (u, v) = along.any_orthonormal_pair();
    let centre = nearest_on_polyline(&axis, vein_target);
    let inside = (-40..=40)
        .flat_map(|i| (-40..=40).map(move |j| (i, j)))
        .filter(|&(i, j)| {
            body.label(centre + u * (0.2 * f64::from(i)) + v * (0.2 * f64::from(j))) == LABEL_VEIN
        })
        .count();
    let area = inside as f64 * 0.04;
    let vein_diameter_mm = (4.0 * area / std::f64::consts::PI).sqrt();
    // Fat at the insertion site: the run of fat labels along the inward normal.
    let normal = body.inward_normal(insertion);
    let fat_steps = (0..800)
        .map(|n| body.label(insertion + normal * (0.05 * f64::from(n))))
        .filter(|&l| l == LABEL_FAT)
        .count();
    Measurements {
        vein_depth_mm,
        vein_diameter_mm,
        vein_pleura_mm,
        artery_vein_gap_mm,
        fat_thickness_mm: fat_steps as f64 * 0.05,
    }
}

/// Mirrors a point in x when `side` is left (the right-sided frame to the patient's).
fn to_side(side: Side, p: DVec3) -> DVec3 {
    match side {
        Side::Right => p,
        Side::Left => DVec3::new(-p.x, p.y, p.z),
    }
}

/// Generates the patient of `options` (deterministic per seed, BMI and side).
///
/// # Errors
/// [`AnatomyError::BadOption`] for a BMI outside 17–45 or not finite, or when no drawn patient
/// in [`MAX_DRAWS`] could be completed (never seen for seeds 1–200).
pub fn generate_patient(options: &PatientOptions) -> Result<Patient, AnatomyError> {
    if let Some(bmi) = options.bmi
        && !(bmi.is_finite() && (17.0..=45.0).contains(&bmi))
    {
        return Err(AnatomyError::BadOption(format!(
            "BMI must be 17 to 45 kg/m², got {bmi}"
        )));
    }
    let mut rng = Rng::new(options.seed);
    for redraws in 0..MAX_DRAWS {
        let params = draw(&mut rng, options.bmi);
        let Some(body) = build(&params, options.side) else {
            continue;
        };
        let Some(marks) = place_landmarks(&body) else {
            continue;
        };
        let at = |name: &str| marks.iter().find(|(n, _)| *n == name).map(|(_, p)| *p);
        let (Some(insertion), Some(vein_target)) =
            (at(landmark::INSERTION_SITE), at(landmark::VEIN_TARGET))
        else {
            continue;
        };
        let measurements = measure(&body, insertion, vein_target);
        return Ok(Patient {
            options: *options,
            params,
            redraws,
            landmarks: marks
                .into_iter()
                .map(|(n, p)| (n.to_owned(), to_side(options.side, p)))
                .collect(),
            measurements,
            body,
        });
    }
    Err(AnatomyError::BadOption(format!(
        "seed {}: no complete patient in {MAX_DRAWS} draws",
        options.seed
    )))
}

impl Patient {
    /// The landmark called `name`.
    pub fn landmark(&self, name: &str) -> Option<DVec3> {
        landmark::find(&self.landmarks, name)
    }

    /// The tissue label at `p` (LPS mm; the phantom's `LABEL_*` values).
    pub fn label_at(&self, p: DVec3) -> u8 {
        self.body.label(to_side(self.options.side, p))
    }

    /// Depth below the skin at `p`, mm (negative outside the body).
    pub fn depth_mm(&self, p: DVec3) -> f64 {
        self.body.depth(to_side(self.options.side, p))
    }

    /// The modelled box, min and max corners, mm.
    pub fn bounds_mm(&self) -> (DVec3, DVec3) {
        let (a, b) = (
            to_side(self.options.side, DVec3::from_array(BOX_MIN_MM)),
            to_side(self.options.side, DVec3::from_array(BOX_MAX_MM)),
        );
        (a.min(b), a.max(b))
    }

    /// The label map and the body's distance (mm, positive inside, capped half a voxel inside
    /// the box's faces so the cut faces close the skin) on a grid of `voxel_mm` over
    /// [`Patient::bounds_mm`]; the outermost voxel layer is air.
    ///
    /// # Errors
    /// [`AnatomyError::BadOption`] for a voxel size outside 0.5–5 mm.
    pub fn volumes(&self, voxel_mm: f64) -> Result<(Volume<u8>, Volume<f32>), AnatomyError> {
        let labels = self.sample(
            voxel_mm,
            |p, border, _| {
                if border { LABEL_AIR } else { self.label_at(p) }
            },
        )?;
        Ok((labels, self.body_distance_volume(voxel_mm)?))
    }

    /// The body's distance of [`Patient::volumes`] alone (mm, positive inside).
    ///
    /// # Errors
    /// [`AnatomyError::BadOption`] for a voxel size outside 0.5–5 mm.
    pub fn body_distance_volume(&self, voxel_mm: f64) -> Result<Volume<f32>, AnatomyError> {
        self.sample(voxel_mm, |p, _, faces| self.depth_mm(p).min(faces) as f32)
    }

    /// How far each voxel of the grid of [`Patient::volumes`] lies inside the region of each
    /// tissue under the skin, in the order of [`REGIONS`], mm, negative outside: smooth to
    /// first order where the label map has voxel steps, so their zero levels are surfaces
    /// without terraces. Capped a voxel and a half inside the box's faces, so where the
    /// modelled region is cut a tissue's cut face lies a voxel behind the skin's, not in its
    /// plane (coplanar faces z-fight in the view).
    ///
    /// # Errors
    /// [`AnatomyError::BadOption`] for a voxel size outside 0.5–5 mm.
    pub fn region_volumes(&self, voxel_mm: f64) -> Result<Vec<Volume<f32>>, AnatomyError> {
        let all = self.sample(voxel_mm, |p, _, faces| {
            let inside = self.body.regions_in(to_side(self.options.side, p));
            inside.map(|d| d.min(faces - voxel_mm) as f32)
        })?;
        (0..REGIONS.len())
            .map(|n| {
                let data = all.data().iter().map(|v| v[n]).collect();
                Volume::new(all.dims(), all.spacing_mm(), all.origin_mm(), data)
                    .map_err(AnatomyError::from)
            })
            .collect()
    }

    /// `f(point, on the grid's border, mm inside the box's faces less half a voxel)` on a grid
    /// of `voxel_mm` over [`Patient::bounds_mm`], z slabs in parallel.
    fn sample<T: Send + Copy + Default>(
        &self,
        voxel_mm: f64,
        f: impl Fn(DVec3, bool, f64) -> T + Sync,
    ) -> Result<Volume<T>, AnatomyError> {
        if !(voxel_mm.is_finite() && (0.5..=5.0).contains(&voxel_mm)) {
            return Err(AnatomyError::BadOption(format!(
                "patient voxel size must be 0.5 to 5 mm, got {voxel_mm}"
            )));
        }
        let (lo, hi) = self.bounds_mm();
        let size = hi - lo;
        let dims = [
            (size.x / voxel_mm).round() as usize,
            (size.y / voxel_mm).round() as usize,
            (size.z / voxel_mm).round() as usize,
        ];
        let origin = lo + DVec3::splat(voxel_mm / 2.0);
        let [nx, ny, nz] = dims;
        let inner_lo = origin;
        let inner_hi =
            origin + DVec3::new((nx - 1) as f64, (ny - 1) as f64, (nz - 1) as f64) * voxel_mm;
        let mut data = vec![T::default(); nx * ny * nz];
        data.par_chunks_mut(nx * ny)
            .enumerate()
            .for_each(|(k, slab)| {
                for j in 0..ny {
                    for i in 0..nx {
                        let p = origin + DVec3::new(i as f64, j as f64, k as f64) * voxel_mm;
                        let border =
                            i == 0 || j == 0 || k == 0 || i + 1 == nx || j + 1 == ny || k + 1 == nz;
                        let faces = (p - inner_lo).min(inner_hi - p).min_element() - voxel_mm / 2.0;
                        slab[i + nx * j] = f(p, border, faces);
                    }
                }
            });
        Volume::new(dims, [voxel_mm; 3], origin, data).map_err(AnatomyError::from)
    }

    /// A name for people: `patient-SEED-SIDE` (and the BMI when it was given).
    pub fn name(&self) -> String {
        match self.options.bmi {
            Some(bmi) => format!(
                "patient-{}-{}-bmi{bmi}",
                self.options.seed,
                self.options.side.name()
            ),
            None => format!("patient-{}-{}", self.options.seed, self.options.side.name()),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn one_patient_is_deterministic_and_complete() {
        let o = PatientOptions {
            seed: 3,
            ..PatientOptions::default()
        };
        let a = generate_patient(&o).unwrap();
        let b = generate_patient(&o).unwrap();
        assert_eq!(a.landmarks, b.landmarks);
        assert_eq!(a.measurements, b.measurements);
        for name in landmark::ALL {
            assert!(a.landmark(name).is_some(), "{name}");
        }
        // The left side: the procedure side at positive x, the same skin shape mirrored.
        let left = generate_patient(&PatientOptions {
            side: Side::Left,
            ..o
        })
        .unwrap();
        let ins = left.landmark(landmark::INSERTION_SITE).unwrap();
        assert!(ins.x > 40.0, "{ins}");
        let mirrored = DVec3::new(-ins.x, ins.y, ins.z);
        assert!(
            (left.depth_mm(ins) - a.depth_mm(mirrored)).abs() < 1e-9 || left.params != a.params
        );
        assert_eq!(left.label_at(ins + DVec3::Y * 0.5), LABEL_SKIN);
        // Bad options: one line naming the input.
        for bmi in [10.0, 50.0, f64::NAN] {
            let e = generate_patient(&PatientOptions {
                bmi: Some(bmi),
                ..o
            })
            .unwrap_err()
            .to_string();
            assert!(e.contains("BMI") && !e.contains('\n'), "{e}");
        }
        assert!(
            Side::parse("middle")
                .unwrap_err()
                .to_string()
                .contains("middle")
        );
    }
}
