//! Fitting a profile's parameters to a measured deformation profile (Levenberg–Marquardt).
//!
//! A measured profile is a set of samples `(r, d)`: the displacement `d` of the surface at rest
//! distance `r` from the contact. It is normalised by the displacement at the contact (the
//! sample with the smallest r), as in the paper, and the model's weight `w(r)` is fitted to it
//! by least squares. C-LEM fits `(α, C1, C2)`; the continuum model fits `(λ, a)`, both
//! positive, through their logarithms. Several starting points are tried (for C-LEM one of
//! them from a linear least-squares fit of `ln d`), and the best fit is kept.

use crate::profile::{
    AnyProfile, ClemProfile, ContinuumProfile, Profile, ProfileError, clem_exponent,
};
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::storage::Owned;
use nalgebra::{DMatrix, DVector, Dyn, OMatrix, OVector, U2, U3};
use thiserror::Error;

/// The fewest samples a fit accepts (one more than the largest parameter count).
pub const MIN_SAMPLES: usize = 4;

/// Why a profile could not be fitted.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum FitError {
    /// Too few samples within the profile radius.
    #[error("{got} samples within r ≤ {radius_mm} mm; a fit needs at least {MIN_SAMPLES}")]
    TooFewSamples {
        /// Samples available.
        got: usize,
        /// The profile radius, mm.
        radius_mm: f64,
    },
    /// A sample is NaN, infinite or at a negative radius.
    #[error("sample {index} is not usable: r = {r_mm} mm, displacement = {displacement_mm} mm")]
    BadSample {
        /// Its position in the input.
        index: usize,
        /// Its radius, mm.
        r_mm: f64,
        /// Its displacement, mm.
        displacement_mm: f64,
    },
    /// Every displacement is zero: nothing was pressed.
    #[error("every displacement is zero: the two shapes do not differ")]
    AllZero,
    /// The displacement at the contact is zero, so the profile cannot be normalised.
    #[error("the displacement at the contact (r = {r_mm} mm) is zero; cannot normalise")]
    ZeroAtContact {
        /// The contact sample's radius, mm.
        r_mm: f64,
    },
    /// The best fit is not a usable profile (e.g. a C-LEM weight above the limit).
    #[error("the best fit is not a usable profile: {0}")]
    Unusable(#[from] ProfileError),
    /// The profile radius is not positive and finite.
    #[error("the profile radius must be positive and finite, got {0}")]
    BadRadius(f64),
}

/// Which model to fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FitModel {
    /// The paper's C-LEM exponential: α, C1, C2.
    Clem,
    /// The continuum Bessel-K0 profile: λ, contact radius a.
    Continuum,
}

impl FitModel {
    /// The name used on the command line and in files: `clem` or `continuum`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Clem => "clem",
            Self::Continuum => "continuum",
        }
    }
}

/// A normalised sample: `weight` is the displacement divided by the displacement at the
/// contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfileSample {
    /// Rest distance from the contact, mm.
    pub r_mm: f64,
    /// Normalised displacement (1 at the contact).
    pub weight: f64,
}

/// Sorts raw `(r_mm, displacement_mm)` samples by radius and divides them by the displacement
/// at the contact (the mean of the samples at the smallest radius). Any sign is accepted.
pub fn normalise(raw: &[(f64, f64)]) -> Result<Vec<ProfileSample>, FitError> {
    for (index, &(r_mm, displacement_mm)) in raw.iter().enumerate() {
        if !(r_mm.is_finite() && displacement_mm.is_finite() && r_mm >= 0.0) {
            return Err(FitError::BadSample {
                index,
                r_mm,
                displacement_mm,
            });
        }
    }
    if raw.is_empty() {
        return Err(FitError::TooFewSamples {
            got: 0,
            radius_mm: f64::INFINITY,
        });
    }
    if raw.iter().all(|&(_, d)| d == 0.0) {
        return Err(FitError::AllZero);
    }
    let mut sorted = raw.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (r0, d0) = contact_displacement(&sorted);
    if d0 == 0.0 {
        return Err(FitError::ZeroAtContact { r_mm: r0 });
    }
    Ok(sorted
        .into_iter()
        .map(|(r_mm, d)| ProfileSample {
            r_mm,
            weight: d / d0,
        })
        .collect())
}

/// The smallest radius of `raw` `(r_mm, displacement_mm)` samples and the mean displacement
/// there (the displacement at the contact, which [`normalise`] divides by), mm; `(∞, 0)` for
/// no samples. The samples need not be sorted.
pub fn contact_displacement(raw: &[(f64, f64)]) -> (f64, f64) {
    let r0 = raw.iter().map(|s| s.0).fold(f64::INFINITY, f64::min);
    let (sum, count) = raw
        .iter()
        .filter(|s| s.0 == r0)
        .fold((0.0, 0usize), |(sum, n), s| (sum + s.1, n + 1));
    (r0, if count == 0 { 0.0 } else { sum / count as f64 })
}

/// One fitted parameter with its standard error (from the Jacobian at the optimum).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitParameter {
    /// Name as in files and JSON: `alpha`, `c1`, `c2`, `lambda_mm`, `contact_radius_mm`.
    pub name: &'static str,
    /// Fitted value.
    pub value: f64,
    /// One standard error (NaN when the parameter is not determined by the data).
    pub std_error: f64,
}

/// The outcome of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitResult {
    /// The model fitted.
    pub model: FitModel,
    /// Its parameters.
    pub parameters: Vec<FitParameter>,
    /// The validated profile with these parameters and the fit's radius.
    pub profile: AnyProfile,
    /// Root-mean-square residual (normalised units).
    pub rmse: f64,
    /// Largest absolute residual.
    pub max_abs_error: f64,
    /// Samples used (those with r ≤ R).
    pub samples: usize,
    /// Residual `model − measured` for each sample used, in the order of the input.
    pub residuals: Vec<f64>,
    /// For C-LEM, the jump `w(R)` at the cut-off.
    pub jump_at_radius: Option<f64>,
}

impl FitResult {
    /// The value of a parameter by name.
    pub fn value(&self, name: &str) -> Option<f64> {
        self.parameters
            .iter()
            .find(|p| p.name == name)
            .map(|p| p.value)
    }
}

/// Fits `model` to normalised samples; only samples with `r ≤ radius_mm` are used (the model
/// is zero beyond).
pub fn fit(
    samples: &[ProfileSample],
    model: FitModel,
    radius_mm: f64,
) -> Result<FitResult, FitError> {
    if !(radius_mm.is_finite() && radius_mm > 0.0) {
        return Err(FitError::BadRadius(radius_mm));
    }
    let used: Vec<ProfileSample> = samples
        .iter()
        .copied()
        .filter(|s| s.r_mm <= radius_mm)
        .collect();
    if used.len() < MIN_SAMPLES {
        return Err(FitError::TooFewSamples {
            got: used.len(),
            radius_mm,
        });
    }
    let r = DVector::from_iterator(used.len(), used.iter().map(|s| s.r_mm));
    let y = DVector::from_iterator(used.len(), used.iter().map(|s| s.weight));
    match model {
        FitModel::Clem => fit_clem(r, y, radius_mm),
        FitModel::Continuum => fit_continuum(r, y, radius_mm),
    }
}

/// Fits every model and returns them best first (smallest RMSE). Models whose fit fails are
/// left out; the error of the first is returned when all fail.
pub fn fit_all(samples: &[ProfileSample], radius_mm: f64) -> Result<Vec<FitResult>, FitError> {
    let mut fits = Vec::new();
    let mut first_error = None;
    for model in [FitModel::Clem, FitModel::Continuum] {
        match fit(samples, model, radius_mm) {
            Ok(f) => fits.push(f),
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    if fits.is_empty() {
        return Err(first_error.unwrap_or(FitError::TooFewSamples { got: 0, radius_mm }));
    }
    fits.sort_by(|a, b| a.rmse.total_cmp(&b.rmse));
    Ok(fits)
}

/// Exponents above this are clamped while the optimiser explores, so `e^f` stays finite.
const EXPONENT_CAP: f64 = 30.0;

#[derive(Clone)]
struct ClemProblem {
    r: DVector<f64>,
    y: DVector<f64>,
    p: OVector<f64, U3>,
}

impl ClemProblem {
    fn weight(&self, r: f64) -> f64 {
        clem_exponent(self.p[0], self.p[1], self.p[2], r)
            .min(EXPONENT_CAP)
            .exp()
    }
}

impl LeastSquaresProblem<f64, Dyn, U3> for ClemProblem {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, U3>;
    type ParameterStorage = Owned<f64, U3>;

    fn set_params(&mut self, x: &OVector<f64, U3>) {
        self.p = *x;
    }

    fn params(&self) -> OVector<f64, U3> {
        self.p
    }

    fn residuals(&self) -> Option<OVector<f64, Dyn>> {
        Some(DVector::from_fn(self.r.len(), |i, _| {
            self.weight(self.r[i]) - self.y[i]
        }))
    }

    fn jacobian(&self) -> Option<OMatrix<f64, Dyn, U3>> {
        let mut j = OMatrix::<f64, Dyn, U3>::zeros(self.r.len());
        for (i, &r) in self.r.iter().enumerate() {
            let w = self.weight(r);
            j[(i, 0)] = w * r * r * r / 6.0;
            j[(i, 1)] = w * (r - r * r / 2.0);
            j[(i, 2)] = w;
        }
        Some(j)
    }
}

/// A starting point for C-LEM from linear least squares on `ln y`, weighted by `y²` (which
/// makes it close to the nonlinear fit where y is well above the noise).
fn clem_linear_start(r: &DVector<f64>, y: &DVector<f64>) -> Option<OVector<f64, U3>> {
    let rows: Vec<usize> = (0..r.len()).filter(|&i| y[i] > 1e-3).collect();
    if rows.len() < 3 {
        return None;
    }
    let a = DMatrix::from_fn(rows.len(), 3, |k, c| {
        let (ri, wi) = (r[rows[k]], y[rows[k]]);
        wi * match c {
            0 => ri * ri * ri / 6.0,
            1 => ri - ri * ri / 2.0,
            _ => 1.0,
        }
    });
    let b = DVector::from_fn(rows.len(), |k, _| y[rows[k]] * y[rows[k]].ln());
    let x = a.svd(true, true).solve(&b, 1e-12).ok()?;
    x.iter()
        .all(|v| v.is_finite())
        .then(|| OVector::<f64, U3>::new(x[0], x[1], x[2]))
}

fn fit_clem(r: DVector<f64>, y: DVector<f64>, radius_mm: f64) -> Result<FitResult, FitError> {
    let mut starts: Vec<OVector<f64, U3>> = clem_linear_start(&r, &y).into_iter().collect();
    for (alpha, c1) in [(0.0, 0.2), (1e-3, 0.5), (-1e-3, 0.1), (0.0, 1.0)] {
        starts.push(OVector::<f64, U3>::new(alpha, c1, 0.0));
    }
    let mut problem = ClemProblem { r, y, p: starts[0] };
    let best = best_of(&mut problem, &starts);
    problem.set_params(&best);
    let profile = ClemProfile::new(best[0], best[1], best[2], radius_mm)?;
    let jacobian = problem
        .jacobian()
        .map(|j| DMatrix::from_iterator(j.nrows(), 3, j.iter().copied()));
    summarise(
        FitModel::Clem,
        &problem.r,
        &problem.y,
        &profile.into(),
        jacobian,
        &[
            ("alpha", best[0], 1.0),
            ("c1", best[1], 1.0),
            ("c2", best[2], 1.0),
        ],
        Some(profile.jump_at_radius()),
    )
}

#[derive(Clone)]
struct ContinuumProblem {
    r: DVector<f64>,
    y: DVector<f64>,
    /// `(ln λ, ln a)`.
    p: OVector<f64, U2>,
    /// `w`, `∂w/∂ln λ`, `∂w/∂ln a` at every sample for `p`, computed once per parameter set
    /// (the Bessel functions dominate the cost).
    w: DVector<f64>,
    jacobian: OMatrix<f64, Dyn, U2>,
}

impl ContinuumProblem {
    fn new(r: DVector<f64>, y: DVector<f64>) -> Self {
        let n = r.len();
        Self {
            r,
            y,
            p: OVector::<f64, U2>::zeros(),
            w: DVector::zeros(n),
            jacobian: OMatrix::<f64, Dyn, U2>::zeros(n),
        }
    }

    /// Evaluates the profile and its derivatives at every sample for the current `p`.
    fn update(&mut self) {
        let (lambda, a) = (self.p[0].exp(), self.p[1].exp());
        let xa = a / lambda;
        let (k0a, k1a) = (puruspe::Kn(0, xa), puruspe::Kn(1, xa));
        for (i, &r) in self.r.iter().enumerate() {
            let (w, dl, da) = if r <= a {
                (1.0, 0.0, 0.0)
            } else if !(k0a.is_finite() && k0a > 0.0) {
                (0.0, 0.0, 0.0)
            } else {
                let xr = r / lambda;
                let (k0r, k1r) = (puruspe::Kn(0, xr), puruspe::Kn(1, xr));
                let w = k0r / k0a;
                // dK0(x)/dx = −K1(x); x = r/λ, so ∂x/∂ln λ = −x and ∂(a/λ)/∂ln a = a/λ.
                let dl = (k1r * xr * k0a - k0r * k1a * xa) / (k0a * k0a);
                (w, dl, w * k1a * xa / k0a)
            };
            self.w[i] = w;
            self.jacobian[(i, 0)] = dl;
            self.jacobian[(i, 1)] = da;
        }
    }
}

impl LeastSquaresProblem<f64, Dyn, U2> for ContinuumProblem {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, U2>;
    type ParameterStorage = Owned<f64, U2>;

    fn set_params(&mut self, x: &OVector<f64, U2>) {
        // Keep λ and a within a physically meaningful range (1 µm .. 10 m) while exploring.
        self.p = x.map(|v| v.clamp(-7.0, 9.2));
        self.update();
    }

    fn params(&self) -> OVector<f64, U2> {
        self.p
    }

    fn residuals(&self) -> Option<OVector<f64, Dyn>> {
        Some(&self.w - &self.y)
    }

    fn jacobian(&self) -> Option<OMatrix<f64, Dyn, U2>> {
        Some(self.jacobian.clone())
    }
}

fn fit_continuum(r: DVector<f64>, y: DVector<f64>, radius_mm: f64) -> Result<FitResult, FitError> {
    // Decay lengths from a needle's to a finger's scale; a narrow and a wide contact.
    let starts: Vec<OVector<f64, U2>> = [(1.0f64, 0.2f64), (4.0, 0.2), (12.0, 0.2), (4.0, 2.0)]
        .iter()
        .map(|&(lambda, a)| OVector::<f64, U2>::new(lambda.ln(), a.ln()))
        .collect();
    let mut problem = ContinuumProblem::new(r, y);
    let best = best_of(&mut problem, &starts);
    problem.set_params(&best);
    let (lambda, a) = (problem.p[0].exp(), problem.p[1].exp());
    let profile = ContinuumProfile::new(lambda, a, radius_mm)?;
    let jacobian = problem
        .jacobian()
        .map(|j| DMatrix::from_iterator(j.nrows(), 2, j.iter().copied()));
    // Standard errors of ln λ and ln a scale by λ and a (delta method).
    summarise(
        FitModel::Continuum,
        &problem.r,
        &problem.y,
        &profile.into(),
        jacobian,
        &[("lambda_mm", lambda, lambda), ("contact_radius_mm", a, a)],
        None,
    )
}

/// Runs LM from every start and returns the parameters with the smallest sum of squares.
fn best_of<N, P>(problem: &mut P, starts: &[OVector<f64, N>]) -> OVector<f64, N>
where
    N: nalgebra::DimName,
    P: LeastSquaresProblem<f64, Dyn, N, ParameterStorage = Owned<f64, N>> + Clone,
    nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<N>,
{
    let lm = LevenbergMarquardt::new().with_patience(200);
    let mut best: Option<(f64, OVector<f64, N>)> = None;
    for start in starts {
        let mut candidate = problem.clone();
        candidate.set_params(start);
        let (solved, _report) = lm.minimize(candidate);
        let ssr = solved
            .residuals()
            .map(|r| r.norm_squared())
            .unwrap_or(f64::INFINITY);
        if ssr.is_finite() && best.as_ref().is_none_or(|(b, _)| ssr < *b) {
            best = Some((ssr, solved.params()));
        }
    }
    best.map(|(_, p)| p).unwrap_or_else(|| starts[0].clone())
}

/// Residuals, RMSE and standard errors of a fitted profile. `names` holds each parameter's
/// name, value and the factor from the optimiser's parameter to it (for log-parametrised ones).
fn summarise(
    model: FitModel,
    r: &DVector<f64>,
    y: &DVector<f64>,
    profile: &AnyProfile,
    jacobian: Option<DMatrix<f64>>,
    names: &[(&'static str, f64, f64)],
    jump_at_radius: Option<f64>,
) -> Result<FitResult, FitError> {
    let residuals: Vec<f64> = r
        .iter()
        .zip(y.iter())
        .map(|(&r, &y)| profile.weight(r) - y)
        .collect();
    let m = residuals.len();
    let ssr: f64 = residuals.iter().map(|e| e * e).sum();
    let dof = m.saturating_sub(names.len()).max(1) as f64;
    let covariance = jacobian.and_then(|j| (j.transpose() * &j).try_inverse());
    let parameters = names
        .iter()
        .enumerate()
        .map(|(k, &(name, value, scale))| FitParameter {
            name,
            value,
            std_error: covariance
                .as_ref()
                .map(|c| (ssr / dof * c[(k, k)]).sqrt() * scale)
                .filter(|s| s.is_finite())
                .unwrap_or(f64::NAN),
        })
        .collect();
    Ok(FitResult {
        model,
        parameters,
        profile: *profile,
        rmse: (ssr / m as f64).sqrt(),
        max_abs_error: residuals.iter().fold(0.0, |w, e| w.max(e.abs())),
        samples: m,
        residuals,
        jump_at_radius,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn synthetic(profile: &dyn Profile, sigma: f64, n: usize, seed: u64) -> Vec<ProfileSample> {
        let mut s = seed;
        (0..n)
            .map(|k| {
                let r = 15.0 * k as f64 / (n - 1) as f64;
                ProfileSample {
                    r_mm: r,
                    weight: profile.weight(r) + sigma * crate::bench::noise(&mut s),
                }
            })
            .collect()
    }

    /// Fits `runs` noisy copies of `truth` and checks that the reported standard errors are
    /// honest: about 68 % of the estimates lie within one standard error of the truth and none
    /// beyond four, and the RMSE is the noise level.
    fn check_calibration(truth: &dyn Profile, model: FitModel, expected: &[f64]) {
        let (sigma, runs) = (0.01, 40);
        let mut within = vec![0usize; expected.len()];
        for seed in 0..runs {
            let data = synthetic(truth, sigma, 121, 1000 + seed);
            let f = fit(&data, model, 15.0).unwrap();
            for (k, (p, want)) in f.parameters.iter().zip(expected).enumerate() {
                let z = (p.value - want) / p.std_error;
                assert!(
                    z.abs() < 4.0,
                    "seed {seed}, {}: {} ± {} vs {want}",
                    p.name,
                    p.value,
                    p.std_error
                );
                if z.abs() <= 1.0 {
                    within[k] += 1;
                }
            }
            assert!(
                (f.rmse - sigma).abs() < 0.2 * sigma,
                "seed {seed}: rmse {}",
                f.rmse
            );
            assert_eq!(f.samples, 121);
        }
        for (k, &n) in within.iter().enumerate() {
            let share = n as f64 / runs as f64;
            assert!(
                (0.5..=0.9).contains(&share),
                "parameter {k}: {share} within 1 σ"
            );
        }
    }

    #[test]
    fn clem_recovers_known_parameters() {
        let truth = ClemProfile::new(0.0008, 0.25, 0.0, 15.0).unwrap();
        check_calibration(&truth, FitModel::Clem, &[0.0008, 0.25, 0.0]);
    }

    #[test]
    fn continuum_recovers_known_parameters() {
        let truth = ContinuumProfile::new(3.0, 0.4, 15.0).unwrap();
        check_calibration(&truth, FitModel::Continuum, &[3.0, 0.4]);
    }

    #[test]
    fn fit_all_ranks_the_true_model_first() {
        let truth = ContinuumProfile::new(2.0, 0.3, 15.0).unwrap();
        let data = synthetic(&truth, 0.002, 61, 3);
        let fits = fit_all(&data, 15.0).unwrap();
        assert_eq!(fits[0].model, FitModel::Continuum);
        assert!(fits[0].rmse <= fits[1].rmse);
    }

    #[test]
    fn normalise_and_refuse() {
        let s = normalise(&[(2.0, -1.0), (0.0, -4.0), (1.0, -2.0)]).unwrap();
        assert_eq!(
            s[0],
            ProfileSample {
                r_mm: 0.0,
                weight: 1.0
            }
        );
        assert_eq!(s[2].weight, 0.25);
        assert!(matches!(
            normalise(&[]),
            Err(FitError::TooFewSamples { .. })
        ));
        assert!(matches!(
            normalise(&[(0.0, 0.0), (1.0, 0.0)]),
            Err(FitError::AllZero)
        ));
        assert!(matches!(
            normalise(&[(0.0, 0.0), (1.0, 1.0)]),
            Err(FitError::ZeroAtContact { .. })
        ));
        assert!(matches!(
            normalise(&[(0.0, f64::NAN)]),
            Err(FitError::BadSample { index: 0, .. })
        ));
        assert!(matches!(
            normalise(&[(-1.0, 1.0)]),
            Err(FitError::BadSample { .. })
        ));
        let few = normalise(&[(0.0, 1.0), (1.0, 0.5)]).unwrap();
        assert!(matches!(
            fit(&few, FitModel::Clem, 15.0),
            Err(FitError::TooFewSamples { got: 2, .. })
        ));
        assert!(fit(&few, FitModel::Clem, f64::NAN).is_err());
    }
}
