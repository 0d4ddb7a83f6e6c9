//! The model's speed figures, each beside the obvious alternative in the same run; `clem bench`
//! runs these and prints what they return.
//!
//! Times are medians of wall time (after a warm-up) on whatever machine runs them; no figure
//! here is asserted anywhere.

use crate::fit::{FitModel, ProfileSample, fit};
use crate::scan::{ScanOptions, ScanSurface, profile_from_scans};
use crate::{
    ClemProfile, Contact, Deformer, LemMaterial, LemSolver, LemTopology, Press, Profile,
    deform_brute_force_into,
};
use clem_geom::timing::{BenchResult, BenchSize, median_time, ms};
use clem_geom::{DVec3, TriMesh};
use serde::Serialize;

/// Mesh spacing of the deformer and LEM grids, mm (the skin meshes' spacing).
pub const SPACING_MM: f64 = 0.5;

/// Samples in the fitting benchmark's synthetic profile.
pub const FIT_SAMPLES: usize = 1000;

/// The indentation of the Torso scan pair, mm: the benchmark's choice, a press the fitted
/// profile reaches well inside its R = 15 mm (the cost depends on the mesh and R, not on it).
pub const TORSO_PRESS_MM: f64 = 5.0;

/// The C-LEM profile every figure deforms with: α = 0.0008, C1 = 0.25, C2 = 0, R = 15 mm. A
/// benchmark's choice, not a tissue: the deformer's and the fits' cost depends on R and the
/// sample count, not on the parameters.
fn bench_profile() -> Result<ClemProfile, crate::ProfileError> {
    ClemProfile::new(0.0008, 0.25, 0.0, 15.0)
}

/// The deformer's indexed update (eq. 17 on the vertices within R) against eq. 17 on every
/// vertex, on a planar grid.
#[derive(Debug, Serialize)]
pub struct DeformerFigures {
    /// Vertices of the grid.
    pub vertices: usize,
    /// Vertices within R of the contact.
    pub in_range: usize,
    /// Building the spatial index, ms.
    pub index_build_ms: f64,
    /// One update through the index, µs.
    pub indexed_update_us: f64,
    /// The same over every vertex, µs.
    pub brute_force_us: f64,
    /// brute / indexed.
    pub speedup: f64,
}

/// Times the deformer on a `side` × `side` grid at [`SPACING_MM`].
///
/// # Errors
/// When the grid or the profile cannot be built (`side` < 2).
pub fn deformer(side: usize, size: BenchSize) -> BenchResult<DeformerFigures> {
    let mesh = TriMesh::planar_grid(side, side, SPACING_MM)?;
    let rest = mesh.positions();
    let profile = bench_profile()?;
    let t = std::time::Instant::now();
    let mut deformer = Deformer::new(rest, profile)?;
    let index_build = t.elapsed();
    let centre = DVec3::splat(side as f64 * SPACING_MM / 2.0).with_z(0.0);
    // The tool wanders a little around the centre, as a hand does, so that each update also
    // puts back the vertices the previous contact left.
    let contact = |k: usize| {
        let x0 = centre + DVec3::new((k % 7) as f64 * 0.3, (k % 5) as f64 * 0.2, 0.0);
        Contact {
            rest_point_mm: x0,
            tool_tip_mm: x0 + DVec3::new(0.1, 0.0, -3.0),
        }
    };
    let in_range = deformer.apply_many(&[contact(0)]).len();
    let indexed = median_time(size.pick(3, 50, 200), |k| {
        deformer.apply_many(&[contact(k)]);
    });
    let mut out = vec![DVec3::ZERO; rest.len()];
    let brute = median_time(size.pick(1, 5, 15), |k| {
        deform_brute_force_into(rest, &profile, &[contact(k)], &mut out);
    });
    Ok(DeformerFigures {
        vertices: rest.len(),
        in_range,
        index_build_ms: ms(index_build),
        indexed_update_us: indexed.as_secs_f64() * 1e6,
        brute_force_us: brute.as_secs_f64() * 1e6,
        speedup: brute.as_secs_f64() / indexed.as_secs_f64(),
    })
}

/// The discrete LEM's solves with the factor kept against refactoring for every contact.
#[derive(Debug, Serialize)]
pub struct LemFigures {
    /// Elements of the grid.
    pub elements: usize,
    /// Nonzeros of the Cholesky factor.
    pub factor_nonzeros: usize,
    /// Symbolic and numeric factorisation, ms.
    pub factor_ms: f64,
    /// Numeric refactorisation only (a new material), ms.
    pub refactor_numeric_ms: f64,
    /// A solve for a contact not seen before, ms.
    pub new_contact_ms: f64,
    /// The same with the incompressibility term (ΔP), ms.
    pub new_contact_incompressible_ms: f64,
    /// A solve for a cached contact, ms.
    pub cached_contact_ms: f64,
    /// Refactor and solve, the alternative, ms.
    pub refactor_and_solve_ms: f64,
    /// refactor_and_solve / new_contact.
    pub speedup_vs_refactor: f64,
}

/// Times the LEM solver on a `side` × `side` grid at [`SPACING_MM`].
///
/// # Errors
/// When the grid cannot be built or does not factor.
pub fn lem(side: usize, size: BenchSize) -> BenchResult<LemFigures> {
    let material = LemMaterial {
        young_mpa: 0.05,
        length_mm: 10.0,
        tension_n_per_mm: 0.045,
    };
    let topology = LemTopology::grid(side, side, SPACING_MM, material.length_mm)?;
    let reps = size.pick(1, 5, 11);
    let mut solver = None;
    let factor = median_time(reps.min(5), |_| {
        solver = LemSolver::new(topology.clone(), material, &[]).ok();
    });
    let mut solver = solver.ok_or("the benchmark grid did not factor")?;
    let refactor = median_time(reps, |_| {
        let _ = solver.set_material(material);
    });
    // New contacts: a different element every time, so every solve misses the cache.
    let n = side * side;
    let element = |k: usize| (k.wrapping_mul(7919) % n + n / 3) % n;
    let mut last = Ok(());
    let new_contact = median_time(reps * 4, |k| {
        last = solver
            .solve(&[Press::depth(element(k), 1.0)], false)
            .map(|_| ());
    });
    let new_incompressible = median_time(reps * 4, |k| {
        last = solver
            .solve(&[Press::depth(element(k ^ 0x5555), 1.0)], true)
            .map(|_| ());
    });
    let cached = median_time(reps * 4, |_| {
        last = solver.solve(&[Press::depth(n / 2, 1.0)], true).map(|_| ());
    });
    // The obvious alternative: factor the matrix for every contact (symbolic analysis kept).
    let refactor_and_solve = median_time(reps, |k| {
        last = solver
            .set_material(material)
            .and_then(|_| solver.solve(&[Press::depth(element(k), 1.0)], false))
            .map(|_| ());
    });
    last?;
    Ok(LemFigures {
        elements: n,
        factor_nonzeros: solver.factor_nonzeros(),
        factor_ms: ms(factor),
        refactor_numeric_ms: ms(refactor),
        new_contact_ms: ms(new_contact),
        new_contact_incompressible_ms: ms(new_incompressible),
        cached_contact_ms: ms(cached),
        refactor_and_solve_ms: ms(refactor_and_solve),
        speedup_vs_refactor: refactor_and_solve.as_secs_f64() / new_contact.as_secs_f64(),
    })
}

/// Fitting C-LEM and the continuum model to one profile.
#[derive(Debug, Serialize)]
pub struct FitFigures {
    /// Samples the fits used (all of the synthetic profile: r in 0..15 mm).
    pub samples_used: usize,
    /// The C-LEM fit (α, C1, C2), ms.
    pub clem_ms: f64,
    /// The continuum fit (λ, a), ms.
    pub continuum_ms: f64,
}

/// A deterministic stand-in for Gaussian noise of unit variance (the sum of four uniforms);
/// also the fits' tests' noise.
pub(crate) fn noise(seed: &mut u64) -> f64 {
    let mut uniform = || {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    (uniform() + uniform() + uniform() + uniform()) * 3f64.sqrt()
}

/// Times both fits on a synthetic C-LEM profile of [`FIT_SAMPLES`] samples with noise of
/// 0.01 (a hundredth of the contact's displacement).
///
/// # Errors
/// When a fit fails.
pub fn fitting(size: BenchSize) -> BenchResult<FitFigures> {
    let truth = bench_profile()?;
    let mut seed = 42;
    let samples: Vec<ProfileSample> = (0..FIT_SAMPLES)
        .map(|k| {
            let r = 15.0 * k as f64 / (FIT_SAMPLES - 1) as f64;
            ProfileSample {
                r_mm: r,
                weight: truth.weight(r) + 0.01 * noise(&mut seed),
            }
        })
        .collect();
    let reps = size.pick(1, 5, 21);
    let mut last = None;
    let clem = median_time(reps, |_| {
        last = Some(fit(&samples, FitModel::Clem, 15.0));
    });
    let samples_used = last.take().ok_or("the C-LEM fit ran")??.samples;
    let continuum = median_time(reps, |_| {
        last = Some(fit(&samples, FitModel::Continuum, 15.0));
    });
    last.take().ok_or("the continuum fit ran")??;
    Ok(FitFigures {
        samples_used,
        clem_ms: ms(clem),
        continuum_ms: ms(continuum),
    })
}

/// A scan pair turned into a profile: the pressed scan as a mesh, and as a point cloud.
#[derive(Debug, Serialize)]
pub struct ScanFigures {
    /// Vertices of the rest scan.
    pub vertices: usize,
    /// The contact (the chest vertex pressed), mm.
    pub contact_mm: [f64; 3],
    /// `profile_from_scans` with the pressed scan as a mesh, ms.
    pub mesh_ms: f64,
    /// Its measurements used.
    pub mesh_measurements: usize,
    /// The same with the pressed scan as a cloud of every other vertex, ms.
    pub cloud_ms: f64,
    /// Its measurements used.
    pub cloud_measurements: usize,
}

/// A vertex of the upper chest front of the shared Torso (it faces −y, z is up): of the
/// vertices whose normal points forward, the one nearest, across the front, to a point below
/// the left clavicle (x = 60, z = −215 mm). Returns it with its outward normal.
fn chest_vertex(mesh: &TriMesh) -> Option<(DVec3, DVec3)> {
    let normals = mesh.vertex_normals();
    let (target_x, target_z) = (60.0, -215.0);
    mesh.positions()
        .iter()
        .zip(&normals)
        .filter(|(_, n)| n.y < -0.8)
        .min_by(|(a, _), (b, _)| {
            let d = |p: &DVec3| (p.x - target_x).hypot(p.z - target_z);
            d(a).total_cmp(&d(b))
        })
        .map(|(p, n)| (*p, *n))
}

/// Times `profile_from_scans` (radial, default options) on a scan pair made from `torso`: rest
/// = the mesh, pressed = it deformed by eq. 17 by [`TORSO_PRESS_MM`] at a chest vertex.
///
/// # Errors
/// When the mesh has no forward-facing chest vertex or a profile cannot be measured.
pub fn scan_profile(torso: TriMesh, size: BenchSize) -> BenchResult<ScanFigures> {
    let (contact, normal) = chest_vertex(&torso).ok_or("no forward-facing chest vertex")?;
    let mut deformer = Deformer::new(torso.positions(), bench_profile()?)?;
    deformer.apply(contact, contact - TORSO_PRESS_MM * normal);
    let pressed = torso.with_positions(deformer.positions().to_vec())?;
    let cloud = ScanSurface::Points(pressed.positions().iter().step_by(2).copied().collect());
    let vertices = torso.vertex_count();
    let rest = ScanSurface::Mesh(torso);
    let pressed = ScanSurface::Mesh(pressed);
    let options = ScanOptions::default();
    let reps = size.pick(1, 3, 11);
    let time = |pressed: &ScanSurface| -> BenchResult<(f64, usize)> {
        let mut last = None;
        let t = median_time(reps, |_| {
            last = Some(profile_from_scans(&rest, pressed, contact, &options));
        });
        Ok((ms(t), last.ok_or("the scan profile ran")??.used))
    };
    let (mesh_ms, mesh_measurements) = time(&pressed)?;
    let (cloud_ms, cloud_measurements) = time(&cloud)?;
    Ok(ScanFigures {
        vertices,
        contact_mm: contact.to_array(),
        mesh_ms,
        mesh_measurements,
        cloud_ms,
        cloud_measurements,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_indexed_deformer_touches_only_the_vertices_within_reach() {
        // A 100 × 100 grid at 0.5 mm: the disc of R = 15 mm around the contact holds about
        // π·15²/0.25 = 2827 vertices; all 10 000 lie in the grid.
        let f = deformer(100, BenchSize::Smoke).unwrap();
        assert_eq!(f.vertices, 10_000);
        assert!((2600..3100).contains(&f.in_range), "{}", f.in_range);
    }

    #[test]
    fn the_fits_use_every_sample() {
        let f = fitting(BenchSize::Smoke).unwrap();
        assert_eq!(f.samples_used, FIT_SAMPLES);
    }
}
