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
//! [`LemSolver`] factors it once (sparse Cholesky) and solves each contact from two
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
//! [`MAX_WEIGHT`] on `[0, R]`; [`Deformer`] applies it.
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
//!
//! # Examples
//!
//! The Deformer on a patch of skin, pressed 3 mm by a needle (the shipped needle set's
//! profile): the vertex under the tool follows it, one 10 mm away follows by the profile's
//! weight, and only the vertices within the 15 mm cut-off are moved.
//!
//! ```
//! use clem_geom::{DVec3, TriMesh};
//! use clem_model::{ContinuumProfile, Deformer, Profile};
//!
//! // 61 × 61 vertices at 1 mm in the z = 0 plane; vertex (i, j) at (i, j, 0) mm.
//! let skin = TriMesh::planar_grid(61, 61, 1.0)?;
//! // λ = 6.5 mm, contact radius 0.55 mm, cut-off R = 15 mm (params/default.toml's needle).
//! let profile = ContinuumProfile::new(6.5, 0.55, 15.0)?;
//! let mut deformer = Deformer::new(skin.shared_positions().clone(), profile)?;
//! let centre = DVec3::new(30.0, 30.0, 0.0);
//! let moved = deformer.apply(centre, centre - 3.0 * DVec3::Z).len();
//! let at = |dx: usize| deformer.positions()[30 * 61 + 30 + dx];
//! assert!((at(0).z + 3.0).abs() < 1e-12);
//! let w10 = deformer.profile().weight(10.0);
//! assert!((at(10).z + 3.0 * w10).abs() < 1e-12 && w10 > 0.05 && w10 < 0.5);
//! assert_eq!(at(20).z, 0.0);
//! // Only the disk of radius 15 mm moved: about π 15² of the 3721 vertices.
//! assert!(moved > 650 && moved < 760, "{moved}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! The discrete LEM solved exactly (sparse Cholesky) for one element pressed 2 mm, beside the
//! continuum solution of the same material (λ = sqrt(k L0 / E) = 6.5 mm; one pressed element of
//! a grid at spacing h acts as a contact disk of radius 0.2 h): 5 mm from the press the two
//! agree within 1 %.
//!
//! ```
//! use clem_model::{ContinuumProfile, LemMaterial, LemSolver, LemTopology, Press, Profile};
//!
//! let material = LemMaterial { young_mpa: 0.02, length_mm: 10.0, tension_n_per_mm: 0.085 };
//! // 121 × 121 elements at 1 mm: the free edge is 60 mm (9 λ) away.
//! let grid = LemTopology::grid(121, 121, 1.0, material.length_mm)?;
//! let mut solver = LemSolver::new(grid, material, &[])?;
//! let centre = 60 * 121 + 60;
//! let s = solver.solve(&[Press::depth(centre, 2.0)], false)?;
//! assert!((s.dl_mm[centre] + 2.0).abs() < 1e-12);
//! assert!(s.forces_n[0] > 0.0, "the tool pushes in");
//! let continuum = ContinuumProfile::from_material(&material, 0.2, 15.0)?;
//! let discrete = s.dl_mm[centre + 5] / s.dl_mm[centre];
//! let analytic = continuum.weight(5.0);
//! assert!((discrete / analytic - 1.0).abs() < 0.01, "{discrete} vs {analytic}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! A fit: C-LEM's parameters recovered from a profile sampled every 0.25 mm.
//!
//! ```
//! use clem_model::fit::{FitModel, ProfileSample, fit};
//! use clem_model::{ClemProfile, Profile};
//!
//! let truth = ClemProfile::new(0.001, 0.2, 0.0, 15.0)?;
//! let samples: Vec<ProfileSample> = (0..=60)
//!     .map(|k| {
//!         let r_mm = 0.25 * f64::from(k);
//!         ProfileSample { r_mm, weight: truth.weight(r_mm) }
//!     })
//!     .collect();
//! let found = fit(&samples, FitModel::Clem, 15.0)?;
//! assert!(found.rmse < 1e-6, "{}", found.rmse);
//! let c1 = found.value("c1").unwrap();
//! assert!((c1 - 0.2).abs() < 1e-4, "{c1}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

// The fitting tests draw their noise from the bench module, so it builds for tests too.
#[cfg(any(test, feature = "bench"))]
pub mod bench;
mod deform;
mod exp;
pub mod fit;
mod lem;
mod profile;
pub mod scan;

pub use deform::{
    Contact, Deformer, deform_brute_force, deform_brute_force_into, deformed_position,
};
pub use lem::{DEFAULT_CACHE_COLUMNS, LemError, LemSolution, LemSolver, LemTopology, Press};
pub use profile::{
    AnyProfile, ClemProfile, ContinuumProfile, DEFAULT_RADIUS_MM, LemMaterial, MAX_WEIGHT, Profile,
    ProfileError, clem_exponent,
};
