//! The built-in synthetic CT phantom: the right upper chest and infraclavicular region, with
//! its ground-truth label map and named landmarks.
//!
//! **Frame.** Patient LPS millimetres (x to the patient's left, y posterior, z superior), with
//! the scene origin at the sternal notch on the skin: the right side, which the phantom shows,
//! has negative x. The volume spans x ∈ [−155, 5], y ∈ [−15, 105], z ∈ [−100, 40] mm
//! (160 × 120 × 140 mm; 160 × 120 × 140 voxels at the default 1 mm), identity direction.
//!
//! **Anatomy** (typical adult values from standard anatomy texts, e.g. Gray's Anatomy, and
//! standard CT attenuation tables; the phantom is plausible, not a particular patient):
//!
//! | tissue | label | shape | HU |
//! |---|---|---|---|
//! | air | [`LABEL_AIR`] | outside the body; the box's outermost voxel layer is air too, so the body surface is closed | −1000 |
//! | skin | [`LABEL_SKIN`] | outermost [`SKIN_MM`] (2 mm) of the body | 45 |
//! | subcutaneous fat | [`LABEL_FAT`] | the next [`FAT_MM`] (12 mm) | −100 |
//! | pectoralis major and deep soft tissue | [`LABEL_MUSCLE`] | the next [`PECTORALIS_MM`] (14 mm) below the clavicle at 50 HU; all deeper soft tissue (subclavius, scalenes, intercostals, mediastinum) and the pleura at 40 HU / 30 HU | 50 / 40 / 30 |
//! | clavicle | [`LABEL_CLAVICLE`] | an S-curved rod [`CLAVICLE_DIAMETER_MM`] (13 mm) thick from the sternoclavicular joint (x = −22) to beyond the box laterally (x = −155), rising 17 mm laterally, its centre 13–17 mm below the skin; cortex [`CORTEX_MM`] (2 mm) | 1200 cortex, 300 marrow |
//! | first rib | [`LABEL_FIRST_RIB`] | a flat curved band 14 mm wide and 7 mm thick from the manubrium (x = −25, 25 mm below the notch) laterally under the vein, then curving back towards T1 | 700 |
//! | subclavian vein | [`LABEL_VEIN`] | a tube [`VEIN_DIAMETER_MM`] (11 mm) across, 14 mm posterior and 9–10 mm inferior to the clavicle's centre under its middle and medial thirds, descending laterally into the axilla and medially behind the sternoclavicular joint (brachiocephalic vein) | 160 with contrast, 40 without |
//! | subclavian artery | [`LABEL_ARTERY`] | a tube [`ARTERY_DIAMETER_MM`] (8 mm) across, about 10 mm posterior and 14 mm superior to the vein under the clavicle's middle third (about 7 mm of anterior scalene between the walls), arching over the pleural dome and diving medially to the brachiocephalic trunk | 150 with contrast, 40 without |
//! | lung apex | [`LABEL_LUNG`] | an ellipsoidal dome (semi-axes 48, 40, 98 mm) whose top reaches 3 mm above the notch behind the clavicle, kept 38 mm below the skin and 3 mm from bone and vessels, inside a [`PLEURA_MM`] (1.5 mm) pleural layer (labelled muscle) | −850 |
//!
//! Contrast: the default is a venous-phase contrast CT ([`PhantomOptions::contrast`]), so the
//! vessels stand out from muscle at a threshold of about 100 HU while staying below 200 HU,
//! where only bone is. Noise: a deterministic, truncated (±3σ) Gaussian of
//! [`PhantomOptions::noise_hu`] (10 HU by default) added to every voxel, clamped at −1024 HU.

use crate::AnatomyError;
use crate::rng::{normal_from, splitmix};
use clem_geom::{DVec3, Volume};
use rayon::prelude::*;

/// Label of air and background (outside the body).
pub const LABEL_AIR: u8 = 0;
/// Label of the skin.
pub const LABEL_SKIN: u8 = 1;
/// Label of the subcutaneous fat.
pub const LABEL_FAT: u8 = 2;
/// Label of muscle (pectoralis major) and the other deep soft tissue, pleura included.
pub const LABEL_MUSCLE: u8 = 3;
/// Label of the clavicle.
pub const LABEL_CLAVICLE: u8 = 4;
/// Label of the first rib.
pub const LABEL_FIRST_RIB: u8 = 5;
/// Label of the subclavian vein (its lumen).
pub const LABEL_VEIN: u8 = 6;
/// Label of the subclavian artery (its lumen).
pub const LABEL_ARTERY: u8 = 7;
/// Label of the lung (the apex of the right lung).
pub const LABEL_LUNG: u8 = 8;

/// Every label with its tissue name, in label order.
pub const LABEL_NAMES: [(u8, &str); 9] = [
    (LABEL_AIR, "air"),
    (LABEL_SKIN, "skin"),
    (LABEL_FAT, "fat"),
    (LABEL_MUSCLE, "muscle"),
    (LABEL_CLAVICLE, "clavicle"),
    (LABEL_FIRST_RIB, "first_rib"),
    (LABEL_VEIN, "subclavian_vein"),
    (LABEL_ARTERY, "subclavian_artery"),
    (LABEL_LUNG, "lung"),
];

/// Skin thickness, mm.
pub const SKIN_MM: f64 = 2.0;
/// Subcutaneous fat thickness, mm.
pub const FAT_MM: f64 = 12.0;
/// Pectoralis major thickness, mm.
pub const PECTORALIS_MM: f64 = 14.0;
/// Clavicle diameter, mm.
pub const CLAVICLE_DIAMETER_MM: f64 = 13.0;
/// Thickness of the clavicle's cortical shell, mm.
pub const CORTEX_MM: f64 = 2.0;
/// Subclavian vein diameter, mm.
pub const VEIN_DIAMETER_MM: f64 = 11.0;
/// Subclavian artery diameter, mm.
pub const ARTERY_DIAMETER_MM: f64 = 8.0;
/// Thickness of the pleural soft-tissue layer around the lung, mm.
pub const PLEURA_MM: f64 = 1.5;

/// HU of air.
pub const HU_AIR: f32 = -1000.0;
/// HU of skin.
pub const HU_SKIN: f32 = 45.0;
/// HU of subcutaneous fat.
pub const HU_FAT: f32 = -100.0;
/// HU of the pectoralis major.
pub const HU_PECTORALIS: f32 = 50.0;
/// HU of the other deep soft tissue.
pub const HU_SOFT_TISSUE: f32 = 40.0;
/// HU of the pleura.
pub const HU_PLEURA: f32 = 30.0;
/// HU of cortical bone (the clavicle's shell).
pub const HU_CORTEX: f32 = 1200.0;
/// HU of the clavicle's marrow.
pub const HU_MARROW: f32 = 300.0;
/// HU of the first rib.
pub const HU_RIB: f32 = 700.0;
/// HU of venous blood with venous-phase contrast.
pub const HU_VEIN_CONTRAST: f32 = 160.0;
/// HU of arterial blood in the venous phase.
pub const HU_ARTERY_CONTRAST: f32 = 150.0;
/// HU of blood without contrast.
pub const HU_BLOOD: f32 = 40.0;
/// HU of aerated lung.
pub const HU_LUNG: f32 = -850.0;

/// Extent of the phantom box (voxel centres span `[min, max)`), mm, LPS.
const BOX_MIN_MM: [f64; 3] = [-155.0, -15.0, -100.0];
/// Size of the phantom box, mm.
const BOX_SIZE_MM: [f64; 3] = [160.0, 120.0, 140.0];

/// The anterior chest wall: an elliptic cylinder along z, semi-axes (x, y), centre y.
const TORSO_A_MM: f64 = 220.0;
/// Antero-posterior semi-axis of the torso, mm.
const TORSO_B_MM: f64 = 110.0;
/// The lung ellipsoid's centre and semi-axes, mm.
const LUNG_CENTRE_MM: [f64; 3] = [-72.0, 78.0, -95.0];
/// Semi-axes of the lung ellipsoid, mm.
const LUNG_SEMI_MM: [f64; 3] = [48.0, 40.0, 98.0];
/// The lung stays at least this far below the skin, mm.
const LUNG_MIN_DEPTH_MM: f64 = 38.0;
/// The lung stays at least this far from bone and vessels, mm.
const LUNG_MARGIN_MM: f64 = 3.0;
/// Half-height and half-width of a rib's flat cross-section, mm (chosen), for the phantom's
/// first rib and the generated patients' ribs.
pub(crate) const RIB_HALF_MM: [f64; 2] = [3.5, 7.0];

/// How to build the phantom.
#[derive(Debug, Clone, PartialEq)]
pub struct PhantomOptions {
    /// Voxel size (isotropic), mm; 0.4 to 5.
    pub voxel_mm: f64,
    /// Standard deviation of the added noise, HU (0 for none); 0 to 100.
    pub noise_hu: f64,
    /// Venous-phase contrast in the vessels (vein 160 HU, artery 150 HU); otherwise blood is
    /// 40 HU like muscle.
    pub contrast: bool,
    /// Seed of the deterministic noise.
    pub seed: u64,
}

impl Default for PhantomOptions {
    fn default() -> Self {
        Self {
            voxel_mm: 1.0,
            noise_hu: 10.0,
            contrast: true,
            seed: 0,
        }
    }
}

/// The synthetic CT with its ground truth.
#[derive(Debug, Clone)]
pub struct Phantom {
    /// The CT, HU, in patient LPS mm.
    pub ct: Volume<f32>,
    /// The label map on the same grid (values `LABEL_*`).
    pub labels: Volume<u8>,
    /// Named landmarks in the scene frame (LPS mm): `insertion_site`, `clavicle_point`,
    /// `vein_target`, `artery_target`, `pleura_target`, `sternal_notch`.
    pub landmarks: Vec<(String, DVec3)>,
}

impl Phantom {
    /// The body's signed distance on the phantom's grid, mm (positive inside): the analytic
    /// depth under the skin, capped half a voxel inside the box's faces (outside the caps of
    /// the labelled tissues, so they do not coincide). Its zero level is the skin without
    /// voxel terraces.
    pub fn body_distance(&self) -> Volume<f32> {
        let mut field = self.ct.filled_like(0.0f32);
        let [nx, ny, _] = field.dims();
        let voxel = self.ct.spacing_mm()[0];
        let lo = DVec3::from_array(BOX_MIN_MM) + DVec3::splat(voxel / 2.0);
        let hi = DVec3::from_array(BOX_MIN_MM) + DVec3::from_array(BOX_SIZE_MM)
            - DVec3::splat(voxel / 2.0);
        let grid = self.ct.clone();
        field
            .data_mut()
            .par_iter_mut()
            .enumerate()
            .for_each(|(v, out)| {
                let p = grid.index_to_world(
                    (v % nx) as f64,
                    ((v / nx) % ny) as f64,
                    (v / (nx * ny)) as f64,
                );
                let faces = (p - lo).min(hi - p).min_element();
                *out = depth_mm(p.x, p.y).min(faces) as f32;
            });
        field
    }

    /// The landmark called `name`, if there is one.
    pub fn landmark(&self, name: &str) -> Option<DVec3> {
        self.landmarks
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, p)| *p)
    }
}

/// The y of the anterior skin surface at `x` (mm).
fn skin_y(x: f64) -> f64 {
    let u = (x / TORSO_A_MM).clamp(-1.0, 1.0);
    TORSO_B_MM - TORSO_B_MM * (1.0 - u * u).sqrt()
}

/// Depth below the skin (mm; negative outside the body), to first order in the distance from
/// the elliptic torso surface.
fn depth_mm(x: f64, y: f64) -> f64 {
    let (a, b) = (TORSO_A_MM, TORSO_B_MM);
    let dy = y - b;
    let g = ((x / a).powi(2) + (dy / b).powi(2)).sqrt();
    if g < 1e-9 {
        return b;
    }
    let grad = ((x / (a * a)).powi(2) + (dy / (b * b)).powi(2)).sqrt() / g;
    (1.0 - g) / grad
}

/// Piecewise-linear interpolation of knots `(x, a, b)` sorted by decreasing x (clamped at
/// both ends): returns `(a, b)` at `x`.
fn interp(knots: &[(f64, f64, f64)], x: f64) -> (f64, f64) {
    let (Some(first), Some(last)) = (knots.first(), knots.last()) else {
        return (0.0, 0.0);
    };
    if x >= first.0 {
        return (first.1, first.2);
    }
    for w in knots.windows(2) {
        let ((x0, a0, b0), (x1, a1, b1)) = (w[0], w[1]);
        if x <= x0 && x >= x1 {
            let t = (x0 - x) / (x0 - x1);
            return (a0 + t * (a1 - a0), b0 + t * (b1 - b0));
        }
    }
    (last.1, last.2)
}

/// Clavicle centre depth below the skin and height, by x (medial to lateral).
const CLAVICLE_KNOTS: [(f64, f64, f64); 7] = [
    (-22.0, 15.0, -3.0),
    (-45.0, 13.0, 0.0),
    (-65.0, 13.0, 3.0),
    (-90.0, 14.0, 6.0),
    (-110.0, 16.0, 9.0),
    (-130.0, 17.0, 12.0),
    (-160.0, 17.0, 14.0),
];

/// The clavicle's centre at `x`.
fn clavicle_centre(x: f64) -> DVec3 {
    let (depth, z) = interp(&CLAVICLE_KNOTS, x);
    DVec3::new(x, skin_y(x) + depth, z)
}

/// A polyline through points placed relative to the clavicle's centre: `(x, dy, dz)`.
fn beside_clavicle(points: &[(f64, f64, f64)]) -> Vec<DVec3> {
    points
        .iter()
        .map(|&(x, dy, dz)| clavicle_centre(x) + DVec3::new(0.0, dy, dz))
        .collect()
}

/// The geometry of the phantom in mm.
struct Anatomy {
    clavicle: Vec<DVec3>,
    vein: Vec<DVec3>,
    artery: Vec<DVec3>,
    rib: Vec<DVec3>,
}

impl Anatomy {
    fn new() -> Self {
        // The clavicle from the sternoclavicular joint to beyond the box laterally.
        let clavicle = (0..=28)
            .map(|n| clavicle_centre(-22.0 - 5.0 * f64::from(n)))
            .collect();
        let vein = beside_clavicle(&[
            (-5.0, 22.0, -55.0),
            (-12.0, 20.0, -40.0),
            (-22.0, 16.0, -16.0),
            (-35.0, 14.0, -10.0),
            (-60.0, 14.0, -9.0),
            (-90.0, 14.0, -10.0),
            (-120.0, 14.0, -14.0),
            (-160.0, 12.0, -32.0),
        ]);
        let artery = beside_clavicle(&[
            (-8.0, 48.0, -50.0),
            (-15.0, 42.0, -30.0),
            (-25.0, 33.0, -8.0),
            (-40.0, 25.0, 3.0),
            (-60.0, 24.0, 5.0),
            (-90.0, 24.0, 4.0),
            (-120.0, 25.0, -2.0),
            (-160.0, 25.0, -26.0),
        ]);
        let rib = vec![
            DVec3::new(-25.0, 26.0, -25.0),
            DVec3::new(-45.0, 33.0, -20.0),
            DVec3::new(-70.0, 40.0, -17.0),
            DVec3::new(-95.0, 48.0, -19.0),
            DVec3::new(-112.0, 62.0, -17.0),
            DVec3::new(-117.0, 80.0, -11.0),
            DVec3::new(-108.0, 98.0, -3.0),
            DVec3::new(-90.0, 112.0, 4.0),
        ];
        Self {
            clavicle,
            vein,
            artery,
            rib,
        }
    }
}

/// How far from a polyline its distance still matters, mm: beyond this every structure is
/// far enough from the lung's margin and pleura (at most 8 mm vertically and 16 mm
/// horizontally for the rib band).
const REACH_MM: f64 = 20.0;

/// The segments of `line` whose bounding box, grown by [`REACH_MM`], holds `(y, z)`.
fn segments_near(line: &[DVec3], y: f64, z: f64) -> Vec<[DVec3; 2]> {
    line.windows(2)
        .filter(|w| {
            let (a, b) = (w[0], w[1]);
            y >= a.y.min(b.y) - REACH_MM
                && y <= a.y.max(b.y) + REACH_MM
                && z >= a.z.min(b.z) - REACH_MM
                && z <= a.z.max(b.z) + REACH_MM
        })
        .map(|w| [w[0], w[1]])
        .collect()
}

/// The phantom's polylines cut down to the segments near one row of voxels.
struct Near {
    clavicle: Vec<[DVec3; 2]>,
    vein: Vec<[DVec3; 2]>,
    artery: Vec<[DVec3; 2]>,
    rib: Vec<[DVec3; 2]>,
}

impl Near {
    fn row(anatomy: &Anatomy, y: f64, z: f64) -> Self {
        Self {
            clavicle: segments_near(&anatomy.clavicle, y, z),
            vein: segments_near(&anatomy.vein, y, z),
            artery: segments_near(&anatomy.artery, y, z),
            rib: segments_near(&anatomy.rib, y, z),
        }
    }
}

/// The point of a polyline nearest to `p` (`p` itself for an empty line).
pub(crate) fn nearest_on_polyline(line: &[DVec3], p: DVec3) -> DVec3 {
    line.windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let ab = b - a;
            let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
            a + ab * t
        })
        .min_by(|a, b| a.distance_squared(p).total_cmp(&b.distance_squared(p)))
        .or_else(|| line.first().copied())
        .unwrap_or(p)
}

/// The skin point over `p` (a point inside the body): `p` moved out along the gradient of the
/// body's depth `depth` (mm, positive inside) by its depth, repeated until it is on the skin
/// (the depth of these analytic bodies is first order, so a few steps suffice).
pub(crate) fn skin_point_over(depth: impl Fn(DVec3) -> f64, p: DVec3) -> DVec3 {
    const H: f64 = 1e-3;
    let mut q = p;
    for _ in 0..8 {
        let d = depth(q);
        if d.abs() < 1e-6 {
            break;
        }
        let gradient = DVec3::new(
            depth(q + DVec3::X * H) - depth(q - DVec3::X * H),
            depth(q + DVec3::Y * H) - depth(q - DVec3::Y * H),
            depth(q + DVec3::Z * H) - depth(q - DVec3::Z * H),
        ) / (2.0 * H);
        q -= gradient.normalize_or_zero() * d;
    }
    q
}

/// Distance from `p` to a polyline, mm (infinite for fewer than two points).
pub(crate) fn polyline_distance_to(p: DVec3, line: &[DVec3]) -> f64 {
    nearest_on_polyline(line, p).distance(p) + if line.len() < 2 { f64::INFINITY } else { 0.0 }
}

/// Distance from `p` to a set of segments (infinite for none).
fn polyline_distance(p: DVec3, segments: &[[DVec3; 2]]) -> f64 {
    segments
        .iter()
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let ab = b - a;
            let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
            (p - (a + ab * t)).length()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Scaled distance (1 on the surface) from `p` to a rib: a flat band of [`RIB_HALF_MM`]
/// around the `segments` of its centre line (the vertical offset against the half height, the
/// horizontal one against the half width). The phantom's first rib and the generated
/// patients' ribs 1–3 share it.
pub(crate) fn rib_distance(p: DVec3, segments: impl IntoIterator<Item = [DVec3; 2]>) -> f64 {
    segments
        .into_iter()
        .map(|[a, b]| {
            let ab = b - a;
            let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
            let d = p - (a + ab * t);
            let horizontal = (d.x * d.x + d.y * d.y).sqrt();
            ((d.z / RIB_HALF_MM[0]).powi(2) + (horizontal / RIB_HALF_MM[1]).powi(2)).sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Normalised ellipsoid radius of the lung at `p` (1 on its surface).
fn lung_radius(p: DVec3) -> f64 {
    let [cx, cy, cz] = LUNG_CENTRE_MM;
    let [ax, ay, az] = LUNG_SEMI_MM;
    (((p.x - cx) / ax).powi(2) + ((p.y - cy) / ay).powi(2) + ((p.z - cz) / az).powi(2)).sqrt()
}

/// Distance (mm, to first order) of `p` inside the lung ellipsoid, given its normalised radius.
fn lung_inside_mm(p: DVec3, radius: f64) -> f64 {
    let c = DVec3::from_array(LUNG_CENTRE_MM);
    let a = DVec3::from_array(LUNG_SEMI_MM);
    let grad = ((p - c) / (a * a)).length() / radius.max(1e-9);
    if grad < 1e-12 {
        return a.min_element();
    }
    (1.0 - radius) / grad
}

/// Tissue label and noise-free HU at `p` (mm).
fn tissue(p: DVec3, near: &Near, contrast: bool) -> (u8, f32) {
    let depth = depth_mm(p.x, p.y);
    if depth < 0.0 {
        return (LABEL_AIR, HU_AIR);
    }
    if depth < SKIN_MM {
        return (LABEL_SKIN, HU_SKIN);
    }
    let clavicle = polyline_distance(p, &near.clavicle);
    let r_clavicle = CLAVICLE_DIAMETER_MM / 2.0;
    if clavicle <= r_clavicle {
        let hu = if clavicle > r_clavicle - CORTEX_MM {
            HU_CORTEX
        } else {
            HU_MARROW
        };
        return (LABEL_CLAVICLE, hu);
    }
    let rib = rib_distance(p, near.rib.iter().copied());
    if rib <= 1.0 {
        return (LABEL_FIRST_RIB, HU_RIB);
    }
    let vein = polyline_distance(p, &near.vein);
    if vein <= VEIN_DIAMETER_MM / 2.0 {
        let hu = if contrast { HU_VEIN_CONTRAST } else { HU_BLOOD };
        return (LABEL_VEIN, hu);
    }
    let artery = polyline_distance(p, &near.artery);
    if artery <= ARTERY_DIAMETER_MM / 2.0 {
        let hu = if contrast {
            HU_ARTERY_CONTRAST
        } else {
            HU_BLOOD
        };
        return (LABEL_ARTERY, hu);
    }
    // The lung (inside its pleura), away from the chest wall, bone and vessels.
    let lung = lung_radius(p);
    if lung <= 1.0 && depth >= LUNG_MIN_DEPTH_MM {
        let bone_vessel = [
            clavicle - r_clavicle,
            (rib - 1.0) * RIB_HALF_MM[0],
            vein - VEIN_DIAMETER_MM / 2.0,
            artery - ARTERY_DIAMETER_MM / 2.0,
        ]
        .into_iter()
        .fold(f64::INFINITY, f64::min);
        if bone_vessel >= LUNG_MARGIN_MM {
            let clearance = (bone_vessel - LUNG_MARGIN_MM)
                .min(depth - LUNG_MIN_DEPTH_MM)
                .min(lung_inside_mm(p, lung));
            if clearance >= PLEURA_MM {
                return (LABEL_LUNG, HU_LUNG);
            }
            return (LABEL_MUSCLE, HU_PLEURA);
        }
    }
    if depth < SKIN_MM + FAT_MM {
        return (LABEL_FAT, HU_FAT);
    }
    let below_clavicle = p.z < clavicle_centre(p.x).z - r_clavicle;
    if below_clavicle && depth < SKIN_MM + FAT_MM + PECTORALIS_MM {
        return (LABEL_MUSCLE, HU_PECTORALIS);
    }
    (LABEL_MUSCLE, HU_SOFT_TISSUE)
}

/// A deterministic standard normal sample for voxel `n`, truncated to ±3.
fn noise(seed: u64, n: u64) -> f64 {
    // SplitMix64 of (seed, n): two independent uniforms, then Box–Muller.
    let h1 = splitmix(seed ^ splitmix(n.wrapping_mul(2)));
    let h2 = splitmix(seed ^ splitmix(n.wrapping_mul(2).wrapping_add(1)));
    normal_from(h1, h2).clamp(-3.0, 3.0)
}

/// Builds the phantom (see the module documentation for its anatomy and frame).
///
/// # Errors
/// [`AnatomyError::BadOption`] when the voxel size is not within 0.4–5 mm or the noise not
/// within 0–100 HU.
pub fn thorax_phantom(options: &PhantomOptions) -> Result<Phantom, AnatomyError> {
    let voxel = options.voxel_mm;
    if !(voxel.is_finite() && (0.4..=5.0).contains(&voxel)) {
        return Err(AnatomyError::BadOption(format!(
            "phantom voxel size must be 0.4 to 5 mm, got {voxel}"
        )));
    }
    let sigma = options.noise_hu;
    if !(sigma.is_finite() && (0.0..=100.0).contains(&sigma)) {
        return Err(AnatomyError::BadOption(format!(
            "phantom noise must be 0 to 100 HU, got {sigma}"
        )));
    }
    // The box sizes are whole millimetres and voxel ≥ 0.4 mm: at most 400 samples per axis.
    let dims = BOX_SIZE_MM.map(|s| ((s / voxel).round() as usize).max(2));
    let origin = DVec3::from_array(BOX_MIN_MM) + DVec3::splat(voxel / 2.0);
    let [nx, ny, nz] = dims;
    let anatomy = Anatomy::new();
    let mut ct = vec![0.0f32; nx * ny * nz];
    let mut labels = vec![0u8; nx * ny * nz];
    let (seed, contrast) = (options.seed, options.contrast);
    ct.par_chunks_mut(nx * ny)
        .zip(labels.par_chunks_mut(nx * ny))
        .enumerate()
        .for_each(|(k, (ct_slice, label_slice))| {
            let z = origin.z + voxel * k as f64;
            for j in 0..ny {
                let y = origin.y + voxel * j as f64;
                let near = Near::row(&anatomy, y, z);
                for i in 0..nx {
                    let x = origin.x + voxel * i as f64;
                    let border =
                        i == 0 || j == 0 || k == 0 || i + 1 == nx || j + 1 == ny || k + 1 == nz;
                    let (label, hu) = if border {
                        (LABEL_AIR, HU_AIR)
                    } else {
                        tissue(DVec3::new(x, y, z), &near, contrast)
                    };
                    let n = i + nx * j;
                    let flat = (n + nx * ny * k) as u64;
                    let noisy = if sigma > 0.0 {
                        f64::from(hu) + sigma * noise(seed, flat)
                    } else {
                        f64::from(hu)
                    };
                    ct_slice[n] = noisy.max(-1024.0) as f32;
                    label_slice[n] = label;
                }
            }
        });
    let spacing = [voxel; 3];
    let ct = Volume::new(dims, spacing, origin, ct)?;
    let labels = Volume::new(dims, spacing, origin, labels)?;
    Ok(Phantom {
        ct,
        labels,
        landmarks: landmarks(&anatomy),
    })
}

/// Clearance kept around a landmark's needle path, mm (meshes are smoothed, needles wander).
const PATH_CLEARANCE_MM: f64 = 2.5;

/// Walks from `from` along `direction` in 0.25 mm steps (up to 150 mm) and returns the unit
/// direction and the first point labelled `target`, if every point before it, and every point
/// [`PATH_CLEARANCE_MM`] beside the path, is skin, fat or muscle (soft tissue a needle may
/// cross) or the target.
fn first_reached(
    anatomy: &Anatomy,
    from: DVec3,
    direction: DVec3,
    target: u8,
) -> Option<(DVec3, DVec3)> {
    let dir = direction.try_normalize()?;
    let (u, v) = dir.any_orthonormal_pair();
    let label = |p: DVec3| tissue(p, &Near::row(anatomy, p.y, p.z), true).0;
    for step in 1..=600 {
        let p = from + dir * (0.25 * f64::from(step));
        if label(p) == target {
            return Some((dir, p));
        }
        let beside = (0..8).map(|k| {
            let a = f64::from(k) * std::f64::consts::FRAC_PI_4;
            p + (u * a.cos() + v * a.sin()) * PATH_CLEARANCE_MM
        });
        for q in std::iter::once(p).chain(beside) {
            let l = label(q);
            if l != target && !matches!(l, LABEL_SKIN | LABEL_FAT | LABEL_MUSCLE | LABEL_AIR) {
                return None;
            }
        }
    }
    None
}

/// The phantom's landmarks without building its volume (they do not depend on the voxel
/// size): what a cached phantom scene is checked against.
pub fn phantom_landmarks() -> Vec<(String, DVec3)> {
    landmarks(&Anatomy::new())
}

/// The landmarks of the phantom (independent of the voxel size).
fn landmarks(anatomy: &Anatomy) -> Vec<(String, DVec3)> {
    // The clavicle runs from x = −22 to the acromioclavicular joint at about x = −150: the
    // junction of its medial and middle thirds is at x ≈ −65.
    let junction_x = -22.0 - (150.0 - 22.0) / 3.0;
    let below = clavicle_centre(junction_x).z - CLAVICLE_DIAMETER_MM / 2.0 - 15.0;
    let insertion = DVec3::new(junction_x, skin_y(junction_x), below);
    let on_line = |line: &[DVec3], x: f64| {
        // The point of the polyline at this x (the lines run medial to lateral).
        line.windows(2)
            .find(|w| x <= w[0].x && x >= w[1].x)
            .map_or(line[0], |w| {
                let t = (w[0].x - x) / (w[0].x - w[1].x);
                w[0] + (w[1] - w[0]) * t
            })
    };
    // The vein target: the most medial point of the vein's axis (towards the sternal notch,
    // where the infraclavicular needle is aimed) that a straight needle from the insertion site
    // reaches without crossing bone, 2.5 mm clear of it.
    let vein_target = (0..=12)
        .map(|n| on_line(&anatomy.vein, -30.0 - 2.5 * f64::from(n)))
        .find(|&p| first_reached(anatomy, insertion, p - insertion, LABEL_VEIN).is_some())
        .unwrap_or_else(|| on_line(&anatomy.vein, -55.0));
    // The artery target: the point of the artery's axis nearest the middle third (x = −60)
    // that a straight needle from the insertion site reaches without crossing the vein, bone
    // or lung (the classic error: aiming too cephalad and posterior).
    let artery_target = (0..=30)
        .map(|n| -60.0 - f64::from(n / 2) * 2.5 * if n % 2 == 0 { 1.0 } else { -1.0 })
        .map(|x| on_line(&anatomy.artery, x))
        .find(|&p| first_reached(anatomy, insertion, p - insertion, LABEL_ARTERY).is_some())
        .unwrap_or_else(|| on_line(&anatomy.artery, -60.0));
    // The pleura target: the highest point of the pleura over the lung apex that a straight
    // needle from the insertion site reaches without crossing a vessel or bone, 0.75 mm
    // before the lung (in the middle of the pleural layer).
    let [cx, cy, cz] = LUNG_CENTRE_MM;
    let [ax, ay, az] = LUNG_SEMI_MM;
    let pleura_target = (0..=20)
        .flat_map(|polar| (0..24).map(move |azimuth| (polar, azimuth)))
        .filter_map(|(polar, azimuth)| {
            let (t, f) = (
                f64::from(polar) * 3f64.to_radians(),
                f64::from(azimuth) * 15f64.to_radians(),
            );
            let aim = DVec3::new(
                cx + ax * t.sin() * f.cos(),
                cy + ay * t.sin() * f.sin(),
                cz + az * t.cos(),
            );
            first_reached(anatomy, insertion, aim - insertion, LABEL_LUNG)
                .map(|(dir, lung)| lung - dir * (PLEURA_MM / 2.0))
        })
        .max_by(|a, b| a.z.total_cmp(&b.z))
        .unwrap_or(DVec3::new(cx, cy, cz + az - PLEURA_MM / 2.0));
    // The clavicle point: the skin over the point of the clavicle's axis nearest the insertion
    // site (where the trainee palpates the bone before puncturing).
    let clavicle_point = skin_point_over(
        |p| depth_mm(p.x, p.y),
        nearest_on_polyline(&anatomy.clavicle, insertion),
    );
    vec![
        ("insertion_site".to_owned(), insertion),
        ("clavicle_point".to_owned(), clavicle_point),
        ("vein_target".to_owned(), vein_target),
        ("artery_target".to_owned(), artery_target),
        ("pleura_target".to_owned(), pleura_target),
        (
            "sternal_notch".to_owned(),
            DVec3::new(0.0, skin_y(0.0), 0.0),
        ),
    ]
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use crate::marching_cubes;
    use std::collections::HashMap;
    use std::sync::OnceLock;

    fn phantom() -> &'static Phantom {
        static P: OnceLock<Phantom> = OnceLock::new();
        P.get_or_init(|| thorax_phantom(&PhantomOptions::default()).unwrap())
    }

    /// Voxel indices `(i, j, k)` and centre of every voxel with `label`.
    fn voxels(p: &Phantom, label: u8) -> Vec<([usize; 3], DVec3)> {
        let [nx, ny, _] = p.labels.dims();
        p.labels
            .data()
            .iter()
            .enumerate()
            .filter(|(_, l)| **l == label)
            .map(|(n, _)| {
                let ijk = [n % nx, (n / nx) % ny, n / (nx * ny)];
                let w = p
                    .labels
                    .index_to_world(ijk[0] as f64, ijk[1] as f64, ijk[2] as f64);
                (ijk, w)
            })
            .collect()
    }

    fn label_at(p: &Phantom, w: DVec3) -> u8 {
        let g = p.labels.world_to_index(w).round();
        *p.labels
            .get(g.x as usize, g.y as usize, g.z as usize)
            .unwrap()
    }

    #[test]
    fn geometry_and_every_label_present() {
        let p = phantom();
        assert_eq!(p.ct.dims(), [160, 120, 140]);
        assert_eq!(p.labels.dims(), p.ct.dims());
        assert_eq!(p.ct.spacing_mm(), [1.0; 3]);
        assert_eq!(p.ct.origin_mm(), p.labels.origin_mm());
        let mut counts = [0usize; 9];
        for &l in p.labels.data() {
            counts[usize::from(l)] += 1;
        }
        for (label, name) in LABEL_NAMES {
            assert!(counts[usize::from(label)] > 50, "{name}: {counts:?}");
        }
        let names: Vec<&str> = p.landmarks.iter().map(|(n, _)| n.as_str()).collect();
        for want in [
            "insertion_site",
            "vein_target",
            "artery_target",
            "pleura_target",
            "sternal_notch",
            "clavicle_point",
        ] {
            assert!(names.contains(&want), "{names:?}");
        }
    }

    #[test]
    fn labels_and_hu_agree() {
        let p = phantom();
        // Ranges from the specification (nominal values ± 3σ of the default 10 HU noise).
        let ranges: HashMap<u8, (f32, f32)> = HashMap::from([
            (LABEL_AIR, (-1024.0, -950.0)),
            (LABEL_SKIN, (0.0, 90.0)),
            (LABEL_FAT, (-140.0, -60.0)),
            (LABEL_MUSCLE, (0.0, 90.0)),
            (LABEL_CLAVICLE, (250.0, 1300.0)),
            (LABEL_FIRST_RIB, (600.0, 800.0)),
            (LABEL_VEIN, (120.0, 200.0)),
            (LABEL_ARTERY, (110.0, 200.0)),
            (LABEL_LUNG, (-900.0, -800.0)),
        ]);
        for (&l, &hu) in p.labels.data().iter().zip(p.ct.data()) {
            let (lo, hi) = ranges[&l];
            assert!((lo..=hi).contains(&hu), "label {l} has {hu} HU");
        }
        // The clavicle has both a cortex above 1000 HU and marrow near 300 HU.
        let cl: Vec<f32> = p
            .labels
            .data()
            .iter()
            .zip(p.ct.data())
            .filter(|(l, _)| **l == LABEL_CLAVICLE)
            .map(|(_, h)| *h)
            .collect();
        assert!(cl.iter().any(|h| *h > 1000.0) && cl.iter().any(|h| *h < 400.0));
        // Noise is there and about 10 HU: fat's standard deviation.
        let fat: Vec<f64> = p
            .labels
            .data()
            .iter()
            .zip(p.ct.data())
            .filter(|(l, _)| **l == LABEL_FAT)
            .map(|(_, h)| f64::from(*h))
            .collect();
        let mean = fat.iter().sum::<f64>() / fat.len() as f64;
        let sd = (fat.iter().map(|h| (h - mean).powi(2)).sum::<f64>() / fat.len() as f64).sqrt();
        assert!(
            (mean + 100.0).abs() < 1.0 && (8.0..11.0).contains(&sd),
            "{mean} {sd}"
        );
    }

    #[test]
    fn without_contrast_or_noise() {
        let o = PhantomOptions {
            voxel_mm: 2.0,
            noise_hu: 0.0,
            contrast: false,
            seed: 0,
        };
        let p = thorax_phantom(&o).unwrap();
        assert_eq!(p.ct.dims(), [80, 60, 70]);
        for (&l, &hu) in p.labels.data().iter().zip(p.ct.data()) {
            if l == LABEL_VEIN || l == LABEL_ARTERY {
                assert_eq!(hu, HU_BLOOD);
            }
        }
        // Deterministic.
        let q = thorax_phantom(&o).unwrap();
        assert_eq!(p.ct.data(), q.ct.data());
        for bad in [0.0, 0.1, 6.0, f64::NAN] {
            let o = PhantomOptions {
                voxel_mm: bad,
                ..PhantomOptions::default()
            };
            assert!(matches!(
                thorax_phantom(&o),
                Err(AnatomyError::BadOption(_))
            ));
        }
        let o = PhantomOptions {
            noise_hu: -1.0,
            ..PhantomOptions::default()
        };
        assert!(thorax_phantom(&o).is_err());
    }

    /// Centroid, and voxel count, of `label` in the sagittal slice nearest `x`.
    fn slice_stats(p: &Phantom, label: u8, x: f64) -> (DVec3, usize) {
        let i = p.labels.world_to_index(DVec3::new(x, 0.0, 0.0)).x.round() as usize;
        let v: Vec<DVec3> = voxels(p, label)
            .into_iter()
            .filter(|(ijk, _)| ijk[0] == i)
            .map(|(_, w)| w)
            .collect();
        let c = v.iter().copied().sum::<DVec3>() / v.len().max(1) as f64;
        (c, v.len())
    }

    #[test]
    fn the_vein_is_10_to_12_mm_and_runs_under_the_middle_third_of_the_clavicle() {
        let p = phantom();
        // The clavicle spans x = −22 … −150: the middle third is x ∈ [−65, −107].
        for x in [-68.0, -80.0, -90.0, -100.0] {
            let (vein, n) = slice_stats(p, LABEL_VEIN, x);
            // Voxels are 1 mm³: the area of the cross-section is the count (mm²).
            let d = (4.0 * n as f64 / std::f64::consts::PI).sqrt();
            assert!((10.0..=12.0).contains(&d), "x = {x}: diameter {d} mm");
            let (clavicle, m) = slice_stats(p, LABEL_CLAVICLE, x);
            assert!(m > 80, "clavicle section at {x}: {m} voxels");
            assert!(
                vein.y > clavicle.y + 5.0 && vein.z < clavicle.z - 3.0,
                "x = {x}: vein {vein}, clavicle {clavicle}"
            );
            let (artery, _) = slice_stats(p, LABEL_ARTERY, x);
            assert!(
                artery.y > vein.y + 5.0 && artery.z > vein.z + 2.0,
                "x = {x}: artery {artery}, vein {vein}"
            );
            // The first rib lies below the vein.
            let (rib, r) = slice_stats(p, LABEL_FIRST_RIB, x);
            assert!(r > 0 && rib.z < vein.z - 5.0, "x = {x}: rib {rib}");
        }
    }

    #[test]
    fn artery_and_vein_never_touch() {
        let p = phantom();
        let [nx, ny, nz] = p.labels.dims();
        let l = p.labels.data();
        for (ijk, _) in voxels(p, LABEL_VEIN) {
            for dk in -2i64..=2 {
                for dj in -2i64..=2 {
                    for di in -2i64..=2 {
                        let (i, j, k) =
                            (ijk[0] as i64 + di, ijk[1] as i64 + dj, ijk[2] as i64 + dk);
                        if i < 0 || j < 0 || k < 0 {
                            continue;
                        }
                        let (i, j, k) = (i as usize, j as usize, k as usize);
                        if i < nx && j < ny && k < nz {
                            assert_ne!(l[i + nx * (j + ny * k)], LABEL_ARTERY, "at {ijk:?}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn landmarks_lie_where_their_names_say() {
        let p = phantom();
        let at = |n: &str| p.landmark(n).unwrap();
        let ins = at("insertion_site");
        assert_eq!(label_at(p, ins + DVec3::new(0.0, 0.7, 0.0)), LABEL_SKIN);
        assert_eq!(label_at(p, ins - DVec3::new(0.0, 1.5, 0.0)), LABEL_AIR);
        // 1–2 cm below the clavicle's lower edge, at the medial/middle third junction.
        let (clavicle, _) = slice_stats(p, LABEL_CLAVICLE, ins.x);
        let lower_edge = clavicle.z - CLAVICLE_DIAMETER_MM / 2.0;
        assert!(
            (10.0..=20.0).contains(&(lower_edge - ins.z)),
            "{ins} {clavicle}"
        );
        assert!((-70.0..=-60.0).contains(&ins.x));

        assert_eq!(label_at(p, at("vein_target")), LABEL_VEIN);
        assert_eq!(label_at(p, at("artery_target")), LABEL_ARTERY);
        // The pleura target: in the pleural layer on the needle's way from the insertion site,
        // with lung 2 mm further along that line and none 2 mm before it.
        let pl = at("pleura_target");
        let along = (pl - ins).normalize();
        assert_eq!(label_at(p, pl + along * 2.0), LABEL_LUNG);
        assert_ne!(label_at(p, pl - along * 2.0), LABEL_LUNG);
        let notch = at("sternal_notch");
        assert_eq!(label_at(p, notch + DVec3::new(0.0, 0.7, 0.0)), LABEL_SKIN);
        assert_eq!(label_at(p, notch - DVec3::new(0.0, 1.5, 0.0)), LABEL_AIR);
        // The clavicle point: on the skin, over the clavicle above the insertion site (a few
        // mm medial of it, where the rising axis comes nearest), with the bone 6–14 mm under
        // it (its centre 13–17 mm deep, radius 6.5 mm).
        let cp = at("clavicle_point");
        assert_eq!(label_at(p, cp + DVec3::new(0.0, 0.7, 0.0)), LABEL_SKIN);
        assert_eq!(label_at(p, cp - DVec3::new(0.0, 1.5, 0.0)), LABEL_AIR);
        assert!((cp.x - ins.x).abs() < 5.0, "{cp} {ins}");
        assert!((cp.z - clavicle.z).abs() < 2.0, "{cp} {clavicle}");
        let inward = (clavicle - cp).normalize();
        let bone_at = (1..=80)
            .map(|n| f64::from(n) * 0.25)
            .find(|&d| label_at(p, cp + inward * d) == LABEL_CLAVICLE)
            .unwrap();
        assert!(
            (6.0..=14.0).contains(&bone_at),
            "bone {bone_at} mm under {cp}"
        );
        // The vein target is deeper than the clavicle and shallower than the pleura.
        assert!(at("vein_target").y > clavicle.y && at("vein_target").y < pl.y);
    }

    #[test]
    fn marching_cubes_gives_a_closed_skin_and_the_bones() {
        let p = phantom();
        let skin = marching_cubes(&p.ct, -300.0).unwrap();
        assert!(skin.triangle_count() > 10_000);
        let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
        for t in skin.triangles() {
            for e in 0..3 {
                let (a, b) = (t[e], t[(e + 1) % 3]);
                *edges.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        let open = edges.values().filter(|&&c| c != 2).count();
        assert_eq!(
            open,
            0,
            "{open} of {} edges are not on two triangles",
            edges.len()
        );
        // The skin surface passes through the insertion site.
        let ins = p.landmark("insertion_site").unwrap();
        let nearest = skin
            .positions()
            .iter()
            .map(|v| (*v - ins).length())
            .fold(f64::INFINITY, f64::min);
        assert!(nearest < 1.0, "{nearest}");

        let bone = marching_cubes(&p.ct, 200.0).unwrap();
        assert!(bone.triangle_count() > 1000);
        // Every bone vertex lies next to a clavicle or rib voxel.
        for v in bone.positions().iter().step_by(7) {
            let g = p.labels.world_to_index(*v);
            let near = (0..8).any(|c| {
                let i = (g.x.floor() as usize) + (c & 1);
                let j = (g.y.floor() as usize) + ((c >> 1) & 1);
                let k = (g.z.floor() as usize) + ((c >> 2) & 1);
                matches!(
                    p.labels.get(i, j, k),
                    Some(&LABEL_CLAVICLE) | Some(&LABEL_FIRST_RIB)
                )
            });
            assert!(near, "bone vertex {v} is not next to bone");
        }
    }
}
