//! How the tissue's forces are mapped to the device that renders them (its force and
//! stiffness limits): [`HapticMapping`] and the numbers it is built from.

use crate::palpation::PalpationParams;
use crate::session::SkinMechanics;
use crate::tissue::NeedleModel;
use clem_haptics::Capabilities;
use clem_scene::TissueRole;

/// Where the finger's knee (the bone first met) lies, as a fraction of the device's peak force.
/// The requirement is at most 0.6; 0.5 leaves room for the damping and the hand's push.
pub const KNEE_FRACTION: f64 = 0.5;

/// The largest needle force of an insertion is rendered at most at this fraction of the peak.
pub const NEEDLE_PEAK_FRACTION: f64 = 0.9;

/// Rendered damping is at least this many times the passivity bound `K T / 2`.
pub const PASSIVITY_MARGIN: f64 = 1.5;

/// The servo period the damping is chosen for, s (the servo's nominal 1 kHz).
pub const SERVO_PERIOD_S: f64 = 1e-3;

/// The depth of the stiff layer under the palpated skin when the scene gives no clavicle
/// point, mm: the phantom's 4.75 mm over the clavicle, rounded.
pub const DEFAULT_KNEE_DEPTH_MM: f64 = 5.0;

/// The needle's shaft length counted for the largest friction an insertion can gather, mm:
/// the deepest target of a subclavian puncture lies about 40 mm down.
const NEEDLE_TRAVEL_MM: f64 = 40.0;

/// How the session's forces are rendered on one device.
///
/// The haptic mapping: how the tissue's forces are rendered on a device with limits.
///
/// A real device cannot render every tissue's force as it is: the Geomagic Touch's peak is
/// 3.3 N and it renders at most 1.02 N/mm stably, while pressing the skin over the clavicle
/// down to the bone takes about 3.7 N and the bone itself is stiffer than the device. Clamping
/// alone flattens the curve, so the contrast the trainee must learn (the knee where the bone is
/// reached) vanishes. The mapping, derived once per session from the device's
/// [`Capabilities`] and the scene's force range, instead scales each tool's forces and bounds
/// the stiffnesses, so that every contrast is felt below the limits:
///
/// - **the finger**: its scale puts the knee (the skin's stiffness times the depth of the
///   stiff layer under [`clavicle_point`](clem_scene::landmark::CLAVICLE_POINT)) at
///   [`KNEE_FRACTION`] of the peak force, and the bone layer's stiffness is the stiffest the
///   device renders ([`Capabilities::max_stiffness_n_per_mm`]), at least the skin's, so that
///   the slope past the knee is at least twice the skin's;
/// - **the needle**: its scale keeps the largest force an insertion makes
///   ([`needle_peak_n`]) below [`NEEDLE_PEAK_FRACTION`] of the peak (on the Touch this is
///   1: the needle is rendered as the tissue makes it), and the bone's contact stiffness is
///   bounded by what the device renders beside the shaft's presliding spring;
/// - **damping**: each tool's rendered damping is at least [`PASSIVITY_MARGIN`] × `K T / 2`
///   for its stiffest rendered layer `K` at the servo period `T` (Colgate & Schenkel,
///   "Passivity of a class of sampled-data systems: application to haptic interfaces",
///   J. Robotic Systems 14(1), 1997: a virtual wall `K, B` sampled at `T` needs damping
///   beyond `K T / 2`).
///
/// Forces are scaled before the servo's safety filter, whose clamp stays the last guard.
#[derive(Debug, Clone, PartialEq)]
pub struct HapticMapping {
    /// The device's name.
    pub device: String,
    /// Device force per tissue force for the needle.
    pub needle_scale: f64,
    /// Device force per tissue force for the fingertip.
    pub finger_scale: f64,
    /// The depth of the stiff layer the finger's knee was placed for, mm.
    pub knee_depth_mm: f64,
    /// The bone layer's stiffness under the finger, tissue units, N/mm (added to the skin's).
    pub finger_bone_stiffness_n_per_mm: f64,
    /// The damping added in the bone layer under the finger, tissue units, N·s/m.
    pub finger_bone_damping_n_s_per_m: f64,
    /// The bone's contact stiffness for the needle tip, tissue units, N/mm.
    pub needle_bone_stiffness_n_per_mm: f64,
    /// The needle's axial damping, tissue units, N·s/m.
    pub needle_axial_damping_n_s_per_m: f64,
}

/// The largest axial force a needle insertion can make with `model`, N: the strongest
/// membrane's puncture force (the skin's among them) plus the largest cutting force plus the
/// largest friction over 40 mm (`NEEDLE_TRAVEL_MM`) of shaft.
pub fn needle_peak_n(model: &NeedleModel) -> f64 {
    let mut puncture = 0.0f64;
    let mut cutting = 0.0f64;
    let mut friction = 0.0f64;
    for role in TissueRole::ALL {
        let t = model.tissue(role);
        if t.puncture_n.is_finite() {
            puncture = puncture.max(t.puncture_n);
        }
        cutting = cutting.max(t.cutting_n);
        friction = friction.max(t.friction_n_per_mm);
    }
    puncture + cutting + friction * NEEDLE_TRAVEL_MM
}

impl HapticMapping {
    /// The mapping for `device` of the skin `skin`, the needle `needle` and the palpation
    /// `palpation` (whose bone stiffness and damping are the tissue's own: the mapping only
    /// lowers the one and raises the other), with the finger's knee at `knee_depth_mm` (the
    /// stiff layer's depth under the clavicle point).
    pub fn derive(
        device: &Capabilities,
        skin: &SkinMechanics,
        needle: &NeedleModel,
        palpation: &PalpationParams,
        knee_depth_mm: f64,
    ) -> Self {
        let bone_stiffness_n_per_mm = palpation.bone_stiffness_n_per_mm;
        let bone_damping_n_s_per_m = palpation.bone_damping_n_s_per_m;
        let skin_damping_n_s_per_m = palpation.skin.damping_n_s_per_m;
        let peak = positive_or_inf(device.max_force_n);
        let k_device = positive_or_inf(device.max_stiffness_n_per_mm);
        let knee_depth_mm = if knee_depth_mm.is_finite() && knee_depth_mm > 0.0 {
            knee_depth_mm
        } else {
            DEFAULT_KNEE_DEPTH_MM
        };

        // The finger: the knee at KNEE_FRACTION of the peak, the bone as stiff as the device
        // renders (at least the skin's, so the slope at least doubles).
        let k_skin = skin.finger.stiffness_n_per_mm;
        let knee_n = k_skin * knee_depth_mm;
        let finger_scale = (KNEE_FRACTION * peak / knee_n).min(1.0);
        let finger_bone_stiffness_n_per_mm = (k_device / finger_scale - k_skin)
            .min(bone_stiffness_n_per_mm)
            .max(k_skin);
        let k_finger = finger_scale * (k_skin + finger_bone_stiffness_n_per_mm);
        let finger_bone_damping_n_s_per_m = bone_damping_n_s_per_m
            .max(passive_damping(k_finger) / finger_scale - skin_damping_n_s_per_m);

        // The needle: its largest force below NEEDLE_PEAK_FRACTION of the peak; the bone no
        // stiffer than the device renders beside the shaft's presliding spring.
        let needle_scale = (NEEDLE_PEAK_FRACTION * peak / needle_peak_n(needle)).min(1.0);
        let k_presliding = needle.presliding_stiffness_n_per_mm;
        let tissue_bone = needle.tissue(TissueRole::Bone).boundary_stiffness_n_per_mm;
        let needle_bone_stiffness_n_per_mm = (k_device / needle_scale - k_presliding)
            .min(tissue_bone)
            .max(0.5 * k_device.min(tissue_bone));
        let k_needle = needle_scale * (k_presliding + needle_bone_stiffness_n_per_mm);
        let needle_axial_damping_n_s_per_m = needle
            .axial_damping_n_s_per_m
            .max(passive_damping(k_needle) / needle_scale);

        Self {
            device: device.name.clone(),
            needle_scale,
            finger_scale,
            knee_depth_mm,
            finger_bone_stiffness_n_per_mm,
            finger_bone_damping_n_s_per_m,
            needle_bone_stiffness_n_per_mm,
            needle_axial_damping_n_s_per_m,
        }
    }

    /// What the mapping does, for the panel and the run's report, e.g. "on Geomagic Touch
    /// (nominal): needle forces × 1.00, finger × 0.43 of the tissue's".
    pub fn describe(&self) -> String {
        format!(
            "on {}: needle forces × {:.2}, finger × {:.2} of the tissue's",
            self.device, self.needle_scale, self.finger_scale
        )
    }
}

/// The damping a layer of rendered stiffness `k_n_per_mm` needs at the servo period, N·s/m.
fn passive_damping(k_n_per_mm: f64) -> f64 {
    PASSIVITY_MARGIN * k_n_per_mm * 1e3 * SERVO_PERIOD_S / 2.0
}

/// `x` when it is a positive number, else infinity (no limit).
fn positive_or_inf(x: f64) -> f64 {
    if x > 0.0 && !x.is_nan() {
        x
    } else {
        f64::INFINITY
    }
}
