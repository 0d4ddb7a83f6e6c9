//! The deformation physics of clem.
//!
//! Units: millimetre, newton, second (stiffness N/mm, pressure and modulus N/mm² = MPa).
//!
//! # Long Element Method (Costa & Balaniuk 2000; the paper's eqs. 1–5)
//!
//! The tissue under the surface is a set of long elements, each with rest length `L_i`, top
//! area `A_i` and neighbours `Nbr(i)`. With `ΔL_i` the elongation, `E` the elastic modulus,
//! `k` the surface tension and `ΔP = P_atm − P_fluid`:
//!
//! ```text
//! (E / L_i) ΔL_i + (k / A_i) Σ_{j∈Nbr(i)} (ΔL_i − ΔL_j) + ΔP = 0    for every i ≠ α   (2)
//! ΔL_α = y                                                          (pressed element)  (4)
//! Σ_i A_i ΔL_i = 0                                                  (incompressibility) (5)
//! ```
//!
//! Multiplying (2) by `A_i` gives a symmetric positive definite `K = diag(E A_i / L_i) + k·Lap`.
//! [`lem::LemSolver`] factors it once (sparse Cholesky) and solves each contact from two
//! columns of `K⁻¹`; see its docs.
//!
//! # C-LEM (the paper's eqs. 15–18)
//!
//! With `ΔP = 0` and rotational symmetry the paper derives an analytic shape:
//!
//! ```text
//! f(r) = α r³/6 − C1 r²/2 + C1 r + C2
//! x_i' = x_i + e^{f(r_i)} (x_tool − x_0)     for r_i ≤ R (R = 15 mm), else x_i' = x_i     (17)
//! ```
//!
//! [`ClemProfile`] holds it, refusing parameter sets whose weight is not finite or exceeds
//! [`profile::MAX_WEIGHT`] on `[0, R]`; [`Deformer`] applies it.
//!
//! # Continuum solution
//!
//! The exact continuum limit of (2) with `ΔP = 0` is a membrane on an elastic foundation,
//! `k ∇²u = (E/L0) u`, whose axisymmetric solution for a contact disk of radius `a` is
//!
//! ```text
//! λ = sqrt(k L0 / E),   w(r) = K0(max(r, a)/λ) / K0(a/λ),
//! F = U [ π a² E/L0 + 2π a k K1(a/λ) / (λ K0(a/λ)) ]
//! ```
//!
//! [`ContinuumProfile`] holds it; it gives the haptic stiffness from the same parameters as the
//! shape.

pub mod bench;
pub mod deform;
mod exp;
pub mod fit;
pub mod lem;
pub mod profile;
pub mod scan;

pub use deform::{
    Contact, Deformer, deform_brute_force, deform_brute_force_into, deformed_position,
};
pub use lem::{LemError, LemSolution, LemSolver, LemTopology, Press};
pub use profile::{
    AnyProfile, ClemProfile, ContinuumProfile, DEFAULT_RADIUS_MM, LemMaterial, Profile,
    ProfileError,
};
pub use scan::{ScanError, ScanOptions, ScanProfile, ScanSurface, profile_from_scans};
