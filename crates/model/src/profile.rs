//! Deformation profiles: the weight `w(r)` that says how much of the tool's displacement a
//! surface point at rest distance `r` (mm) from the contact follows.

use thiserror::Error;

/// Default cut-off radius of a profile, mm (the paper's R = 15 mm).
pub const DEFAULT_RADIUS_MM: f64 = 15.0;

/// The largest weight a C-LEM parameter set may reach on `[0, R]`: a surface point that moves
/// half again as far as the tool is not skin, it is a fit gone wrong.
pub const MAX_WEIGHT: f64 = 1.5;

/// The largest `a/λ` accepted by [`ContinuumProfile`]; beyond it `K0(a/λ)` underflows.
const MAX_CONTACT_OVER_LAMBDA: f64 = 600.0;

/// Why a profile's parameters were refused.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ProfileError {
    /// A parameter is NaN or infinite.
    #[error("parameter {name} must be finite, got {value}")]
    NonFinite {
        /// Parameter name as the user writes it (`alpha`, `c1`, ...).
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// A length parameter is zero or negative.
    #[error("parameter {name} must be positive (mm), got {value}")]
    NotPositive {
        /// Parameter name.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// The C-LEM weight leaves `[0, MAX_WEIGHT]` somewhere on `[0, R]`.
    #[error(
        "the weight reaches {weight:e} at r = {at_mm} mm (limit {MAX_WEIGHT} on 0..{radius_mm} mm): refusing this parameter set"
    )]
    Exploding {
        /// The largest weight on `[0, R]` (may be infinite).
        weight: f64,
        /// Where it occurs, mm.
        at_mm: f64,
        /// The profile radius R, mm.
        radius_mm: f64,
    },
    /// The contact radius is so many decay lengths that `K0(a/λ)` underflows.
    #[error(
        "contact radius {contact_radius_mm} mm is {ratio:.0} decay lengths (λ = {lambda_mm} mm); at most {MAX_CONTACT_OVER_LAMBDA} are supported"
    )]
    ContactTooWide {
        /// Contact radius a, mm.
        contact_radius_mm: f64,
        /// Decay length λ, mm.
        lambda_mm: f64,
        /// a/λ.
        ratio: f64,
    },
}

/// A rotationally symmetric deformation profile with a cut-off radius.
pub trait Profile {
    /// The weight at rest distance `r_mm` from the contact: the fraction of the tool's
    /// displacement that a point there follows. Zero for `r_mm > radius_mm()`.
    fn weight(&self, r_mm: f64) -> f64;

    /// The weights at many radii at once (`out[k] = weight(r_mm[k])`, bit for bit). With an
    /// inlinable, branch-free `weight` (as C-LEM's) this loop vectorises.
    fn weights(&self, r_mm: &[f64], out: &mut [f64]) {
        for (o, &r) in out.iter_mut().zip(r_mm) {
            *o = self.weight(r);
        }
    }

    /// The cut-off radius R, mm: points farther than this from the contact do not move.
    fn radius_mm(&self) -> f64;
}

fn finite(name: &'static str, value: f64) -> Result<f64, ProfileError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ProfileError::NonFinite { name, value })
    }
}

fn positive(name: &'static str, value: f64) -> Result<f64, ProfileError> {
    if finite(name, value)? > 0.0 {
        Ok(value)
    } else {
        Err(ProfileError::NotPositive { name, value })
    }
}

/// The paper's C-LEM profile (eqs. 15–18): `w(r) = exp(f(r))` for `r ≤ R`, 0 beyond, with
/// `f(r) = α r³/6 − C1 r²/2 + C1 r + C2` and r in mm.
///
/// α is `E/(k L0)` in the derivation; f mixes powers of r, so α, C1 and C2 only mean
/// something with r in millimetres, and fitted values may take any sign. Constructed only through
/// [`ClemProfile::new`], which refuses sets whose weight is not finite or exceeds
/// [`MAX_WEIGHT`] anywhere on `[0, R]`, so [`Profile::weight`] never overflows.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ClemProfile {
    alpha: f64,
    c1: f64,
    c2: f64,
    radius_mm: f64,
}

impl ClemProfile {
    /// Validates and builds a profile.
    pub fn new(alpha: f64, c1: f64, c2: f64, radius_mm: f64) -> Result<Self, ProfileError> {
        let p = Self {
            alpha: finite("alpha", alpha)?,
            c1: finite("c1", c1)?,
            c2: finite("c2", c2)?,
            radius_mm: positive("radius", radius_mm)?,
        };
        let (at_mm, f) = p.exponent_max();
        let weight = f.exp();
        if !(weight.is_finite() && weight <= MAX_WEIGHT) {
            return Err(ProfileError::Exploding {
                weight,
                at_mm,
                radius_mm,
            });
        }
        Ok(p)
    }

    /// α, as given.
    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    /// C1, as given.
    pub fn c1(&self) -> f64 {
        self.c1
    }

    /// C2, as given.
    pub fn c2(&self) -> f64 {
        self.c2
    }

    /// The exponent `f(r)` of eq. 15 (unguarded; any r).
    pub fn exponent(&self, r_mm: f64) -> f64 {
        clem_exponent(self.alpha, self.c1, self.c2, r_mm)
    }

    /// The weight just inside the cut-off, `w(R)`: the jump the surface makes at r = R.
    pub fn jump_at_radius(&self) -> f64 {
        self.weight(self.radius_mm)
    }

    /// Where on `[0, R]` the exponent is largest, and its value there. `f` is a cubic, so
    /// the maximum is at an end or at a root of `f'(r) = α r²/2 − C1 r + C1`.
    fn exponent_max(&self) -> (f64, f64) {
        let mut candidates = vec![0.0, self.radius_mm];
        let (a, b, c) = (self.alpha / 2.0, -self.c1, self.c1);
        if a == 0.0 {
            if b != 0.0 {
                candidates.push(-c / b);
            }
        } else {
            let disc = b * b - 4.0 * a * c;
            if disc >= 0.0 {
                let s = disc.sqrt();
                candidates.push((-b + s) / (2.0 * a));
                candidates.push((-b - s) / (2.0 * a));
            }
        }
        candidates
            .into_iter()
            .filter(|r| (0.0..=self.radius_mm).contains(r))
            // NaN (overflowing terms of opposite sign) counts as unbounded.
            .map(|r| (r, self.exponent(r)))
            .map(|(r, f)| (r, if f.is_nan() { f64::INFINITY } else { f }))
            .fold((0.0, f64::NEG_INFINITY), |best, cur| {
                if cur.1 > best.1 { cur } else { best }
            })
    }
}

/// The C-LEM exponent `f(r) = α r³/6 − C1 r²/2 + C1 r + C2` for raw parameters (for fitting,
/// where parameter sets are explored before they are validated).
pub fn clem_exponent(alpha: f64, c1: f64, c2: f64, r_mm: f64) -> f64 {
    let r = r_mm;
    alpha * r * r * r / 6.0 - c1 * r * r / 2.0 + c1 * r + c2
}

impl Profile for ClemProfile {
    #[inline]
    fn weight(&self, r_mm: f64) -> f64 {
        // Branch-free, so that `weights` vectorises (exp of a validated exponent is cheap and
        // finite even where it is then discarded).
        let w = crate::exp::exp(self.exponent(r_mm));
        if (0.0..=self.radius_mm).contains(&r_mm) {
            w
        } else {
            0.0
        }
    }

    fn radius_mm(&self) -> f64 {
        self.radius_mm
    }
}

/// Material of a long-element tissue: Young's modulus E (N/mm² = MPa), element rest length
/// L0 (mm) and surface tension k (N/mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LemMaterial {
    /// Young's modulus E, N/mm² (MPa).
    pub young_mpa: f64,
    /// Rest length L0 of the long elements, mm.
    pub length_mm: f64,
    /// Surface tension k, N/mm.
    pub tension_n_per_mm: f64,
}

impl LemMaterial {
    /// Checks that E, L0 and k are positive and finite.
    pub fn validate(&self) -> Result<(), ProfileError> {
        positive("young", self.young_mpa)?;
        positive("length", self.length_mm)?;
        positive("tension", self.tension_n_per_mm)?;
        Ok(())
    }

    /// The decay length of the continuum solution, `λ = sqrt(k L0 / E)`, mm.
    pub fn lambda_mm(&self) -> f64 {
        (self.tension_n_per_mm * self.length_mm / self.young_mpa).sqrt()
    }

    /// The foundation stiffness `E / L0`, N/mm³ (force per indentation per area).
    pub fn foundation_n_per_mm3(&self) -> f64 {
        self.young_mpa / self.length_mm
    }
}

/// The exact continuum limit of the LEM without incompressibility: a membrane on an elastic
/// foundation, `k ∇²u = (E/L0) u`, pressed by a disk of radius a. Its axisymmetric solution is
/// `w(r) = K0(max(r, a)/λ) / K0(a/λ)` with `λ = sqrt(k L0 / E)`, cut off at R.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ContinuumProfile {
    lambda_mm: f64,
    contact_radius_mm: f64,
    radius_mm: f64,
    #[serde(skip)]
    k0_at_contact: f64,
}

impl ContinuumProfile {
    /// Validates and builds a profile from λ (mm), the contact radius a (mm) and the cut-off R.
    pub fn new(
        lambda_mm: f64,
        contact_radius_mm: f64,
        radius_mm: f64,
    ) -> Result<Self, ProfileError> {
        positive("lambda", lambda_mm)?;
        positive("contact-radius", contact_radius_mm)?;
        positive("radius", radius_mm)?;
        let ratio = contact_radius_mm / lambda_mm;
        if ratio > MAX_CONTACT_OVER_LAMBDA {
            return Err(ProfileError::ContactTooWide {
                contact_radius_mm,
                lambda_mm,
                ratio,
            });
        }
        Ok(Self {
            lambda_mm,
            contact_radius_mm,
            radius_mm,
            k0_at_contact: k0(ratio),
        })
    }

    /// The profile of a tissue of the given material, λ = sqrt(k L0 / E).
    pub fn from_material(
        material: &LemMaterial,
        contact_radius_mm: f64,
        radius_mm: f64,
    ) -> Result<Self, ProfileError> {
        material.validate()?;
        Self::new(material.lambda_mm(), contact_radius_mm, radius_mm)
    }

    /// Decay length λ, mm.
    pub fn lambda_mm(&self) -> f64 {
        self.lambda_mm
    }

    /// Contact disk radius a, mm.
    pub fn contact_radius_mm(&self) -> f64 {
        self.contact_radius_mm
    }

    /// The area that, times `E/L0`, gives the indentation stiffness:
    /// `π a² + 2π a λ K1(a/λ)/K0(a/λ)`, mm². (The second term is the membrane's pull around
    /// the disk, `2π a k K1/(λ K0)` with `k = λ² E/L0`.)
    pub fn effective_area_mm2(&self) -> f64 {
        let (a, l) = (self.contact_radius_mm, self.lambda_mm);
        let x = a / l;
        std::f64::consts::PI * a * a
            + 2.0 * std::f64::consts::PI * a * l * k1(x) / self.k0_at_contact
    }

    /// Indentation stiffness F/U for a foundation of stiffness `E/L0` (N/mm³), N/mm:
    /// `π a² E/L0 + 2π a k K1(a/λ)/(λ K0(a/λ))`.
    pub fn stiffness_n_per_mm(&self, foundation_n_per_mm3: f64) -> f64 {
        foundation_n_per_mm3 * self.effective_area_mm2()
    }

    /// Reaction force (N) for an indentation of `depth_mm` of the given material; its λ is
    /// taken from the material, so this is meant for profiles built by [`Self::from_material`].
    pub fn force_n(&self, material: &LemMaterial, depth_mm: f64) -> f64 {
        depth_mm * self.stiffness_n_per_mm(material.foundation_n_per_mm3())
    }
}

impl Profile for ContinuumProfile {
    fn weight(&self, r_mm: f64) -> f64 {
        if !(0.0..=self.radius_mm).contains(&r_mm) {
            return 0.0;
        }
        if r_mm <= self.contact_radius_mm {
            return 1.0;
        }
        k0(r_mm / self.lambda_mm) / self.k0_at_contact
    }

    fn radius_mm(&self) -> f64 {
        self.radius_mm
    }
}

/// Modified Bessel function of the second kind, order 0 (x > 0).
fn k0(x: f64) -> f64 {
    puruspe::Kn(0, x)
}

/// Modified Bessel function of the second kind, order 1 (x > 0).
fn k1(x: f64) -> f64 {
    puruspe::Kn(1, x)
}

/// Either profile, for code that switches model at run time (the CLI, the trainer's panel).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AnyProfile {
    /// The paper's C-LEM exponential.
    Clem(ClemProfile),
    /// The continuum (Bessel K0) solution.
    Continuum(ContinuumProfile),
}

impl Profile for AnyProfile {
    fn weight(&self, r_mm: f64) -> f64 {
        match self {
            Self::Clem(p) => p.weight(r_mm),
            Self::Continuum(p) => p.weight(r_mm),
        }
    }

    fn weights(&self, r_mm: &[f64], out: &mut [f64]) {
        match self {
            Self::Clem(p) => p.weights(r_mm, out),
            Self::Continuum(p) => p.weights(r_mm, out),
        }
    }

    fn radius_mm(&self) -> f64 {
        match self {
            Self::Clem(p) => p.radius_mm(),
            Self::Continuum(p) => p.radius_mm(),
        }
    }
}

impl From<ClemProfile> for AnyProfile {
    fn from(p: ClemProfile) -> Self {
        Self::Clem(p)
    }
}

impl From<ContinuumProfile> for AnyProfile {
    fn from(p: ContinuumProfile) -> Self {
        Self::Continuum(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clem_values_by_hand() {
        // alpha = 0.001, c1 = 0.2, c2 = 0: f(5) = 0.125/6 - 2.5 + 1.0 = -1.479166...
        let p = ClemProfile::new(0.001, 0.2, 0.0, 15.0).unwrap();
        assert_eq!(p.weight(0.0), 1.0);
        let f5: f64 = 0.001 * 125.0 / 6.0 - 0.2 * 25.0 / 2.0 + 0.2 * 5.0;
        assert!((f5 - (-1.4791666666666667)).abs() < 1e-15);
        assert!((p.weight(5.0) - (-1.4791666666666667f64).exp()).abs() < 1e-15);
        assert!((p.weight(5.0) - 0.227_827_465_520_290_3).abs() < 1e-15);
        // f(15) = 0.5625 - 22.5 + 3 = -18.9375
        assert!((p.jump_at_radius() - (-18.9375f64).exp()).abs() < 1e-20);
        assert_eq!(p.weight(15.000001), 0.0);
        assert_eq!(p.weight(-1.0), 0.0);
        // c2 shifts the weight at the contact.
        let q = ClemProfile::new(0.0, 0.0, 0.1, 10.0).unwrap();
        assert!((q.weight(3.0) - 0.1f64.exp()).abs() < 1e-15);
    }

    #[test]
    fn clem_refuses_bad_sets() {
        assert!(matches!(
            ClemProfile::new(f64::NAN, 0.2, 0.0, 15.0),
            Err(ProfileError::NonFinite { name: "alpha", .. })
        ));
        assert!(matches!(
            ClemProfile::new(0.0, f64::INFINITY, 0.0, 15.0),
            Err(ProfileError::NonFinite { name: "c1", .. })
        ));
        assert!(matches!(
            ClemProfile::new(0.0, 0.2, 0.0, -1.0),
            Err(ProfileError::NotPositive { name: "radius", .. })
        ));
        assert!(ClemProfile::new(0.0, 0.2, 0.0, 0.0).is_err());
        // alpha = 1: f(15) = 562.5 - ... explodes at R.
        match ClemProfile::new(1.0, 0.2, 0.0, 15.0) {
            Err(ProfileError::Exploding { weight, at_mm, .. }) => {
                assert_eq!(at_mm, 15.0);
                assert!(weight > 1e200);
            }
            other => panic!("expected Exploding, got {other:?}"),
        }
        // c1 = -0.2 grows on the way out: f(r) = 0.1 r² - 0.2 r, f(15) = 19.5.
        let e = ClemProfile::new(0.0, -0.2, 0.0, 15.0).unwrap_err();
        assert!(e.to_string().contains("r = 15 mm"), "{e}");
        // An interior maximum: alpha = -0.01, c1 = -0.3 → f' = -0.005 r² + 0.3 r - 0.3 has a
        // root near r = 1.02 (a minimum) and r = 58.98 (outside); f(15) = -5.625 + 33.75 - 4.5.
        assert!(ClemProfile::new(-0.01, -0.3, 0.0, 15.0).is_err());
        // c1 = c2 = 0.5: f = -r²/4 + r/2 + 1/2 peaks at r = 1 with w = e^0.75 > 1.5.
        let e = ClemProfile::new(0.0, 0.5, 0.5, 15.0).unwrap_err();
        assert!(matches!(e, ProfileError::Exploding { at_mm, .. } if (at_mm - 1.0).abs() < 1e-12));
    }

    #[test]
    fn interior_maximum_is_found() {
        // c1 < 0 with alpha < 0: f' = alpha r²/2 - c1 r + c1. alpha=-0.02, c1=-0.1:
        // roots of -0.01 r² + 0.1 r - 0.1: r = 1.127, 8.873 (maximum at 8.873).
        let (alpha, c1) = (-0.02, -0.1);
        let r = (10.0 + (100.0f64 - 40.0).sqrt()) / 2.0;
        let f_r = clem_exponent(alpha, c1, 0.0, r);
        let c2 = 1.45f64.ln() - f_r;
        let p = ClemProfile::new(alpha, c1, c2, 15.0).unwrap();
        assert!((p.weight(r) - 1.45).abs() < 1e-12);
        let e = ClemProfile::new(alpha, c1, c2 + 0.05, 15.0).unwrap_err();
        match e {
            ProfileError::Exploding { at_mm, weight, .. } => {
                assert!((at_mm - r).abs() < 1e-9);
                assert!((weight - 1.45 * 0.05f64.exp()).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn continuum_values_by_hand() {
        // K0(1) = 0.42102443824070834, K0(2) = 0.11389387274953344, K1(1) = 0.6019072301972346
        let p = ContinuumProfile::new(2.0, 2.0, 15.0).unwrap();
        assert_eq!(p.weight(1.0), 1.0);
        assert!((p.weight(4.0) - 0.11389387274953344 / 0.42102443824070834).abs() < 1e-12);
        assert_eq!(p.weight(15.5), 0.0);
        let area = std::f64::consts::PI * 4.0
            + 2.0 * std::f64::consts::PI * 4.0 * 0.6019072301972346 / 0.42102443824070834;
        assert!((p.effective_area_mm2() - area).abs() < 1e-10);
        // From material: E = 0.05 MPa, L0 = 10 mm, k = 0.02 N/mm → λ = 2 mm.
        let m = LemMaterial {
            young_mpa: 0.05,
            length_mm: 10.0,
            tension_n_per_mm: 0.02,
        };
        let q = ContinuumProfile::from_material(&m, 2.0, 15.0).unwrap();
        assert!((q.lambda_mm() - 2.0).abs() < 1e-15);
        assert!((q.force_n(&m, 3.0) - 3.0 * 0.005 * area).abs() < 1e-10);
    }

    #[test]
    fn continuum_refuses_bad_sets() {
        assert!(ContinuumProfile::new(f64::NAN, 1.0, 15.0).is_err());
        assert!(ContinuumProfile::new(1.0, 0.0, 15.0).is_err());
        assert!(ContinuumProfile::new(1.0, -1.0, 15.0).is_err());
        assert!(ContinuumProfile::new(1.0, 1.0, f64::INFINITY).is_err());
        assert!(matches!(
            ContinuumProfile::new(0.001, 10.0, 15.0),
            Err(ProfileError::ContactTooWide { .. })
        ));
        let m = LemMaterial {
            young_mpa: -1.0,
            length_mm: 10.0,
            tension_n_per_mm: 0.02,
        };
        assert!(ContinuumProfile::from_material(&m, 1.0, 15.0).is_err());
    }
}
