//! The probe pressed into the skin: the force from the skin's own material, the pressure it
//! passes down, the compression of the soft tissue under the face, and the vessels' tube law.
//!
//! **Force.** The skin model is the continuum limit of the LEM (a membrane of tension k on a
//! foundation of stiffness E/L0, `clem_model::ContinuumProfile`); its indentation stiffness
//! for a contact of area A and perimeter Π, when the contact is much wider than the decay
//! length λ, is `(E/L0)(A + λ Π)` (the disk's `π a² + 2π a λ K1/K0` with `K1/K0 → 1`).
//! The foundation stiffness E/L0 is taken from the shipped finger set (its stiffness over its
//! effective area), so the probe and the finger press the same material, and λ is the finger
//! set's.
//!
//! **Pressure with depth.** The mean face pressure `q0 = F / A` spreads with depth by the 2:1
//! rule for a rectangular footing, `q(z) = q0 B L / ((B + z)(L + z))` (Boussinesq's solution
//! approximated, e.g. Holtz & Kovacs, "An Introduction to Geotechnical Engineering", 1981,
//! §10.4), B × L the face.
//!
//! **Compression.** Under the face, each scan line's soft tissue between the skin and a rigid
//! floor (the first bone or lung on the line, at most [`FLOOR_MAX_MM`] deep) shortens by the
//! press. The strain at depth z follows the pressure, `ε(z) = 1 − exp(−κ q(z)/q0)` with κ
//! chosen per line so that the strains add up to the press (linear elasticity, `ε ∝ q`, for
//! small presses; the exponential keeps ε below 1 for deep ones). Material points move only
//! along the beam, so a scan line is the same straight line in the undeformed tissue with its
//! depths remapped: that is how the speckle, taken at the undeformed point, follows the tissue.
//!
//! **Tube law.** A vessel's cross-section A against its transmural pressure
//! `p_tm = p_lumen − q(z)` follows Shapiro's law, `p_tm / K_p = α^10 − α^(−3/2)` with
//! `α = A / A_ref` (Shapiro, "Steady flow in collapsible tubes", J. Biomech. Eng. 99, 1977),
//! `K_p = E h³ / (12 (1 − ν²) R³)` the wall's bending stiffness. The mesh is the vessel at its
//! resting lumen pressure; the drawn area is `A_mesh · α(p_tm) / α(p_lumen)`.
//!
//! **Collapse.** A vessel's cross-section under the probe flattens along the beam and widens
//! across it, keeping its perimeter (semi-axes γR, βR with β + γ ≈ 2; the widening is capped
//! at half, the tissue beside it resisting); a distended one grows by √α both ways. The map
//! is affine, so a frame casts the vessel's rest mesh along each scan line mapped back
//! through it.

use crate::UltrasoundError;
use crate::bmode::{FrameRequest, UltrasoundScene, VesselState};
use crate::probe::{VESSEL_FRAME_RADIUS_MM, tube_frame};
use clem_geom::DVec3;
use clem_scene::TissueRole;

/// A millimetre of mercury in N/mm² (MPa): 133.322 Pa.
pub const MMHG_MPA: f64 = 133.322e-6;

/// The deepest the rigid floor under the soft tissue is put, mm below the skin (chosen: the
/// infraclavicular soft tissue over the chest wall is 20–40 mm thick in adults, Roger et al.
/// 2017's CT measurements used by the patient generator).
pub const FLOOR_MAX_MM: f64 = 40.0;

/// The shallowest floor, mm: a line that meets bone sooner still compresses this much tissue
/// (chosen, so that a press over the clavicle does not divide by zero).
pub const FLOOR_MIN_MM: f64 = 4.0;

/// The most a line's soft tissue can be shortened, as a fraction of its thickness (chosen:
/// tissue cannot be pressed to nothing; the rest of a deeper press is held by the floor).
pub const MAX_COMPRESSION: f64 = 0.85;

/// The probe face's elevation (short side), mm: linear vascular probes have a footprint of
/// about 10 mm × the aperture (chosen; e.g. 38 mm × 10 mm for a 38 mm linear array).
pub const FACE_ELEVATION_MM: f64 = 10.0;

/// Central venous pressure, mmHg: the normal supine range is 2–8 mmHg and the subclavian
/// vein's is close to it (Guyton & Hall, "Textbook of Medical Physiology", 13th ed., ch. 18);
/// 7 mmHg chosen within the 5–10 mmHg of a patient positioned head-down for the puncture.
pub const VENOUS_PRESSURE_MMHG: f64 = 7.0;

/// Mean arterial pressure, mmHg (120/80 mmHg: 80 + (120 − 80)/3 ≈ 93).
pub const ARTERIAL_MEAN_MMHG: f64 = 93.0;

/// Half the arterial pulse pressure, mmHg ((120 − 80)/2).
pub const ARTERIAL_PULSE_MMHG: f64 = 20.0;

/// Heart rate, Hz (60 beats per minute, chosen).
pub const HEART_RATE_HZ: f64 = 1.0;

/// The vein wall's bending stiffness K_p, mmHg: `E h³/(12(1−ν²)R³)` with E ≈ 1 MPa and
/// h/R ≈ 0.1 (a thin venous wall: Moreno et al., "Mechanics of distension of dog veins and
/// other very thin-walled tubular structures", Circ. Res. 27, 1970) gives about 0.7 mmHg;
/// 1 mmHg chosen.
pub const VEIN_KP_MMHG: f64 = 1.0;

/// The artery wall's K_p, mmHg: E ≈ 1 MPa and h/R ≈ 0.25 (a 1 mm wall on a 4 mm radius)
/// give `1e6 · 0.25³ / (12 · 0.91) Pa ≈ 10.7 mmHg`.
pub const ARTERY_KP_MMHG: f64 = 10.7;

/// The probe's face and the material under it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeMaterial {
    /// Foundation stiffness E/L0 of the skin model, N/mm³.
    pub foundation_n_per_mm3: f64,
    /// Decay length λ of the skin model, mm.
    pub lambda_mm: f64,
    /// Face aperture (lateral), mm.
    pub face_width_mm: f64,
    /// Face elevation, mm.
    pub face_elevation_mm: f64,
}

impl ProbeMaterial {
    /// The probe of aperture `width_mm` on the shipped skin: E/L0 and λ from the shipped finger
    /// set (see the module docs).
    pub fn shipped(width_mm: f64) -> Result<Self, UltrasoundError> {
        let mechanics = clem_sim::SkinMechanics::shipped()?;
        let finger = &mechanics.finger;
        let clem_model::AnyProfile::Continuum(profile) = finger.profile else {
            return Err(UltrasoundError::Scene(
                "the shipped finger set is not a continuum profile".to_owned(),
            ));
        };
        Ok(Self {
            foundation_n_per_mm3: finger.stiffness_n_per_mm / profile.effective_area_mm2(),
            lambda_mm: profile.lambda_mm(),
            face_width_mm: width_mm,
            face_elevation_mm: FACE_ELEVATION_MM,
        })
    }

    /// The face area, mm².
    pub fn face_area_mm2(&self) -> f64 {
        self.face_width_mm * self.face_elevation_mm
    }

    /// Indentation stiffness of the skin under the face, N/mm: `(E/L0)(A + λ Π)`.
    pub fn stiffness_n_per_mm(&self) -> f64 {
        let perimeter = 2.0 * (self.face_width_mm + self.face_elevation_mm);
        self.foundation_n_per_mm3 * (self.face_area_mm2() + self.lambda_mm * perimeter)
    }

    /// The force on the probe pressed `press_mm` in, N.
    pub fn force_n(&self, press_mm: f64) -> f64 {
        self.stiffness_n_per_mm() * press_mm.max(0.0)
    }

    /// The 2:1 spread of the face pressure to depth `z_mm` below the skin: `q(z)/q0`.
    pub fn spread(&self, z_mm: f64) -> f64 {
        let (b, l) = (self.face_elevation_mm, self.face_width_mm);
        let z = z_mm.max(0.0);
        b * l / ((b + z) * (l + z))
    }

    /// The pressure at depth `z_mm` under a press of `press_mm`, mmHg.
    pub fn pressure_mmhg(&self, press_mm: f64, z_mm: f64) -> f64 {
        self.force_n(press_mm) / self.face_area_mm2() * self.spread(z_mm) / MMHG_MPA
    }

    /// The pressure under a press of `press_mm` at `local`, a point in the probe's frame
    /// (`x` lateral, `y` the depth below the rest face, `z` elevation; mm), mmHg: that of
    /// [`Self::pressure_mmhg`] within the face's 2:1 spread to that depth, none outside it
    /// or above the face.
    pub fn pressure_at_mmhg(&self, press_mm: f64, local: DVec3) -> f64 {
        let z = local.y;
        let footprint = local.x.abs() <= 0.5 * (self.face_width_mm + z)
            && local.z.abs() <= 0.5 * (self.face_elevation_mm + z);
        if footprint && z > 0.0 {
            self.pressure_mmhg(press_mm, z)
        } else {
            0.0
        }
    }
}

/// A vessel's lumen pressure at rest and at time `time_s`, and its wall's bending stiffness
/// K_p, all mmHg: the vein at [`VENOUS_PRESSURE_MMHG`], the artery pulsing about
/// [`ARTERIAL_MEAN_MMHG`] at [`HEART_RATE_HZ`]; `None` for a tissue that is no vessel.
fn lumen_mmhg(role: TissueRole, time_s: f64) -> Option<(f64, f64, f64)> {
    match role {
        TissueRole::Vein => Some((VENOUS_PRESSURE_MMHG, VENOUS_PRESSURE_MMHG, VEIN_KP_MMHG)),
        TissueRole::Artery => Some((
            ARTERIAL_MEAN_MMHG,
            ARTERIAL_MEAN_MMHG
                + ARTERIAL_PULSE_MMHG * (2.0 * std::f64::consts::PI * HEART_RATE_HZ * time_s).sin(),
            ARTERY_KP_MMHG,
        )),
        _ => None,
    }
}

/// An affine map of a collapsed vessel's cross-section back to its rest shape (see the
/// module docs).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Collapse {
    /// The vessel's index among the scene's tissues.
    pub(crate) tissue: usize,
    /// A point on the vessel's axis under the probe, mm.
    centre: DVec3,
    /// The vessel's unit axis there.
    axis: DVec3,
    /// The unit direction across the vessel and the beam.
    across_beam: DVec3,
    /// The unit direction across the vessel, in the beam's plane.
    along_beam: DVec3,
    /// Scale of the cross-section along the beam (deformed over rest).
    beta: f64,
    /// Scale of the cross-section across the beam (deformed over rest).
    gamma: f64,
}

impl Collapse {
    /// The collapse of vessel `tissue` (axis `axis` through `centre`) to `ratio` of its rest
    /// cross-section under a beam along `beam`; `None` when the vessel runs along the beam.
    fn new(tissue: usize, centre: DVec3, axis: DVec3, beam: DVec3, ratio: f64) -> Option<Self> {
        let along = beam - beam.dot(axis) * axis;
        let along_beam = along.try_normalize()?;
        // A flattening tube keeps its perimeter (semi-axes γR, βR with β + γ ≈ 2), widening
        // at most by half (chosen: the tissue beside it resists).
        let (beta, gamma) = if ratio < 1.0 {
            let gamma = (1.0 + (1.0 - ratio).sqrt()).min(1.5);
            ((ratio / gamma).max(0.01), gamma)
        } else {
            (ratio.sqrt(), ratio.sqrt())
        };
        Some(Self {
            tissue,
            centre,
            axis,
            across_beam: axis.cross(along_beam),
            along_beam,
            beta,
            gamma,
        })
    }

    /// The rest point of a deformed point, mm.
    pub(crate) fn rest_point(&self, p: DVec3) -> DVec3 {
        self.centre + self.linear(p - self.centre)
    }

    /// The linear part of the deformed-to-rest map.
    pub(crate) fn linear(&self, d: DVec3) -> DVec3 {
        self.axis * d.dot(self.axis)
            + self.along_beam * (d.dot(self.along_beam) / self.beta)
            + self.across_beam * (d.dot(self.across_beam) / self.gamma)
    }
}

impl UltrasoundScene {
    /// The vessels' collapse (and the artery's pulse) for a request pressing a probe of
    /// `material`: for each vessel, its cross-section under the probe, the pressure passed
    /// down to it and its area by the tube law.
    pub(crate) fn collapses(
        &self,
        req: &FrameRequest,
        material: &ProbeMaterial,
    ) -> (Vec<Collapse>, Vec<VesselState>) {
        let mut collapses = Vec::new();
        let mut states = Vec::new();
        let pose = &req.pose;
        for (i, t) in self.tissues.iter().enumerate() {
            let Some((rest_lumen, lumen, kp)) = lumen_mmhg(t.role, req.time_s) else {
                continue;
            };
            // The vessel's cross-section under the probe (nearest the plane's axis).
            let probe_point = pose.point(0.0, 20.0, 0.0);
            let Some((centre, axis)) =
                tube_frame(&t.mesh, &t.caster, probe_point, VESSEL_FRAME_RADIUS_MM)
            else {
                continue;
            };
            let external = material.pressure_at_mmhg(req.press_mm, pose.local(centre));
            let ratio = area_ratio(lumen, rest_lumen, external, kp);
            states.push(VesselState {
                name: t.name.clone(),
                role: t.role,
                external_mmhg: external,
                lumen_mmhg: lumen,
                area_ratio: ratio,
            });
            collapses.extend(Collapse::new(i, centre, axis, pose.axial, ratio));
        }
        (collapses, states)
    }
}

/// Shapiro's tube law: the area ratio α at the transmural pressure `p_tm / K_p` (both in the
/// same unit), solving `α^10 − α^(−3/2) = p` (monotone in α, so by bisection in log α).
pub fn tube_law_area(p_over_kp: f64) -> f64 {
    let f = |la: f64| (10.0 * la).exp() - (-1.5 * la).exp() - p_over_kp;
    let (mut lo, mut hi) = (-12.0f64, 3.0f64);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if f(mid) > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    (0.5 * (lo + hi)).exp()
}

/// The drawn area of a vessel over its mesh's: `α(p_lumen − q)/α(p_lumen)`.
pub fn area_ratio(lumen_mmhg: f64, rest_lumen_mmhg: f64, external_mmhg: f64, kp_mmhg: f64) -> f64 {
    tube_law_area((lumen_mmhg - external_mmhg) / kp_mmhg) / tube_law_area(rest_lumen_mmhg / kp_mmhg)
}

/// One scan line's compression: rest depth below the line's origin ↔ depth in the pressed
/// tissue, both measured from the probe's rest face plane along the beam.
#[derive(Debug, Clone, Default)]
pub struct LineCompression {
    /// Rest depths of the table, mm (increasing).
    rest_mm: Vec<f64>,
    /// Pressed depths of the same points, mm (increasing).
    pressed_mm: Vec<f64>,
}

/// Samples of a line's compression table.
const TABLE: usize = 48;

impl LineCompression {
    /// The line's compression for a face `press_mm` below the rest face plane, the skin at rest
    /// depth `skin_mm` and the floor `floor_mm` below the skin.
    pub fn new(material: &ProbeMaterial, press_mm: f64, skin_mm: f64, floor_mm: f64) -> Self {
        let floor = floor_mm.clamp(FLOOR_MIN_MM, FLOOR_MAX_MM);
        let push = (press_mm - skin_mm).clamp(0.0, MAX_COMPRESSION * floor);
        if push <= 1e-9 {
            return Self::default();
        }
        let dz = floor / (TABLE - 1) as f64;
        let spread: Vec<f64> = (0..TABLE).map(|k| material.spread(k as f64 * dz)).collect();
        // Σ ε dz by the trapezoid rule for a given κ.
        let shortening = |kappa: f64| {
            let e: Vec<f64> = spread.iter().map(|s| 1.0 - (-kappa * s).exp()).collect();
            (0..TABLE - 1)
                .map(|k| 0.5 * (e[k] + e[k + 1]) * dz)
                .sum::<f64>()
        };
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        while shortening(hi) < push && hi < 1e6 {
            hi *= 2.0;
        }
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if shortening(mid) < push {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let kappa = 0.5 * (lo + hi);
        let mut rest_mm = Vec::with_capacity(TABLE);
        let mut pressed_mm = Vec::with_capacity(TABLE);
        let mut w = skin_mm + push;
        let mut prev = 1.0 - (-kappa * spread[0]).exp();
        for (k, s) in spread.iter().enumerate() {
            let e = 1.0 - (-kappa * s).exp();
            if k > 0 {
                w += (1.0 - 0.5 * (prev + e)) * dz;
            }
            prev = e;
            rest_mm.push(skin_mm + k as f64 * dz);
            pressed_mm.push(w);
        }
        // The trapezoid sum ends at skin + floor up to rounding: pin it there.
        if let Some(last) = pressed_mm.last_mut() {
            *last = skin_mm + floor;
        }
        Self {
            rest_mm,
            pressed_mm,
        }
    }

    /// How far the skin under this line was pushed, mm.
    pub fn push_mm(&self) -> f64 {
        match (self.rest_mm.first(), self.pressed_mm.first()) {
            (Some(r), Some(p)) => p - r,
            _ => 0.0,
        }
    }

    /// The rest depth of the point now at `pressed_mm` (mm, from the rest face plane).
    pub fn rest_of(&self, pressed_mm: f64) -> f64 {
        interpolate(&self.pressed_mm, &self.rest_mm, pressed_mm)
    }

    /// The pressed depth of the point at rest depth `rest_mm`.
    pub fn pressed_of(&self, rest_mm: f64) -> f64 {
        interpolate(&self.rest_mm, &self.pressed_mm, rest_mm)
    }
}

/// Piecewise-linear `x → y` through the table (identity outside it: above the skin nothing is
/// pushed but the skin itself, below the floor nothing moves).
fn interpolate(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    let (Some(&x0), Some(&x1)) = (xs.first(), xs.last()) else {
        return x;
    };
    if x >= x1 {
        return x;
    }
    if x <= x0 {
        // Above the skin (outside the body, imaged only at the face): shifted with the skin.
        return ys[0] + (x - x0);
    }
    let k = xs.partition_point(|&v| v <= x).clamp(1, xs.len() - 1);
    let t = (x - xs[k - 1]) / (xs[k] - xs[k - 1]);
    ys[k - 1] + t * (ys[k] - ys[k - 1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tube_law_matches_shapiro() {
        // At zero transmural pressure α = 1; the law itself at a few pressures.
        assert!((tube_law_area(0.0) - 1.0).abs() < 1e-9);
        for p in [-30.0, -2.0, 0.5, 7.0, 90.0] {
            let a = tube_law_area(p);
            let back = a.powi(10) - a.powf(-1.5);
            assert!((back - p).abs() < 1e-6 * p.abs().max(1.0), "{p}: {back}");
        }
        // Collapse: -p^(-2/3) for strongly negative pressure.
        let a = tube_law_area(-64.0);
        assert!((a - 64f64.powf(-2.0 / 3.0)).abs() < 1e-3, "{a}");
    }

    #[test]
    fn compression_adds_up_to_the_press_and_is_monotone() {
        let m = ProbeMaterial::shipped(40.0).unwrap();
        let c = LineCompression::new(&m, 8.0, 0.0, 30.0);
        assert!((c.push_mm() - 8.0).abs() < 1e-9);
        // The skin is at the face; the floor does not move.
        assert!((c.rest_of(8.0) - 0.0).abs() < 1e-9);
        assert!((c.pressed_of(30.0) - 30.0).abs() < 1e-9);
        assert!((c.rest_of(45.0) - 45.0).abs() < 1e-12);
        let mut last = -1.0;
        for k in 0..100 {
            let w = 8.0 + 0.22 * k as f64;
            let r = c.rest_of(w);
            assert!(r > last);
            assert!((c.pressed_of(r) - w).abs() < 1e-6);
            last = r;
        }
        // A gel gap: the skin below the face is not pushed.
        assert_eq!(LineCompression::new(&m, 2.0, 3.0, 30.0).push_mm(), 0.0);
    }

    #[test]
    fn pressure_and_force_from_the_skin_model() {
        let m = ProbeMaterial::shipped(40.0).unwrap();
        // The finger set's foundation, 0.78 N/mm over ~440 mm², is E/L0 of the shipped
        // LEM (20 kPa over 10 mm = 0.002 N/mm³) within the set's fit.
        assert!(
            (m.foundation_n_per_mm3 - 0.002).abs() < 0.0004,
            "{}",
            m.foundation_n_per_mm3
        );
        let f = m.force_n(8.0);
        assert!(f > 5.0 && f < 30.0, "{f}");
        // 2:1 spread: at the face 1, at z = B it is B L/(2B (L + B)).
        assert!((m.spread(0.0) - 1.0).abs() < 1e-12);
        assert!((m.spread(10.0) - 400.0 / (20.0 * 50.0)).abs() < 1e-12);
        // Under the face the spread pressure; beside its 2:1 footprint or above it none.
        let under = DVec3::new(20.0, 10.0, -4.0);
        assert_eq!(m.pressure_at_mmhg(8.0, under), m.pressure_mmhg(8.0, 10.0));
        assert!(m.pressure_at_mmhg(8.0, under) > 0.0);
        assert_eq!(m.pressure_at_mmhg(8.0, DVec3::new(26.0, 10.0, 0.0)), 0.0);
        assert_eq!(m.pressure_at_mmhg(8.0, DVec3::new(0.0, 10.0, 11.0)), 0.0);
        assert_eq!(m.pressure_at_mmhg(8.0, DVec3::new(0.0, -1.0, 0.0)), 0.0);
    }

    #[test]
    fn a_collapse_keeps_the_tube_laws_area_and_the_axis() {
        // A vessel along x under a beam along +y: the rest-to-deformed map scales its
        // cross-section by β along the beam and γ across it, β γ the area ratio.
        for ratio in [0.02, 0.3, 0.8, 1.0, 1.3] {
            let c = Collapse::new(3, DVec3::new(1.0, 2.0, 3.0), DVec3::X, DVec3::Y, ratio).unwrap();
            let (x, y, z) = (c.linear(DVec3::X), c.linear(DVec3::Y), c.linear(DVec3::Z));
            assert_eq!(x, DVec3::X);
            let det = x.dot(y.cross(z));
            assert!((1.0 / det - ratio).abs() < 1e-12, "{ratio}: {}", 1.0 / det);
            // Collapsing, it flattens along the beam and widens across it; distended, it
            // grows alike both ways.
            if ratio < 1.0 {
                assert!(y.y > 1.0 && z.z <= 1.0, "{ratio}: {y} {z}");
            } else {
                assert!((y.y - z.z).abs() < 1e-15, "{ratio}: {y} {z}");
            }
            assert_eq!(
                c.rest_point(DVec3::new(1.0, 2.0, 3.0)),
                DVec3::new(1.0, 2.0, 3.0)
            );
        }
        // A vessel along the beam has no cross-section in it.
        assert!(Collapse::new(0, DVec3::ZERO, DVec3::Y, DVec3::Y, 0.5).is_none());
    }
}
