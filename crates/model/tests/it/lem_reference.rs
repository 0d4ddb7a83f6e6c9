//! The LEM solver against independent references: a dense solve of the paper's N+1
//! equations (nalgebra LU), reciprocity, and the continuum (Bessel K0) solution.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clem_geom::{DVec3, TriMesh};
use clem_model::{ContinuumProfile, LemMaterial, LemSolver, LemTopology, Press, Profile};
use nalgebra::{DMatrix, DVector};

fn material(young_mpa: f64, tension_n_per_mm: f64) -> LemMaterial {
    LemMaterial {
        young_mpa,
        length_mm: 10.0,
        tension_n_per_mm,
    }
}

/// Residuals of the paper's equations (2) (for unpressed elements, in N/mm²), (4) and (5).
fn residuals(
    t: &LemTopology,
    m: &LemMaterial,
    presses: &[Press],
    dl: &[f64],
    dp: f64,
    incompressible: bool,
) -> Vec<f64> {
    let n = t.len();
    let mut nbr: Vec<Vec<usize>> = vec![Vec::new(); n];
    for &(a, b) in t.edges() {
        nbr[a as usize].push(b as usize);
        nbr[b as usize].push(a as usize);
    }
    let mut r = Vec::new();
    for i in 0..n {
        if let Some(p) = presses.iter().find(|p| p.element == i) {
            r.push(dl[i] - p.dl_mm);
            continue;
        }
        let lap: f64 = nbr[i].iter().map(|&j| dl[i] - dl[j]).sum();
        r.push(
            m.young_mpa / t.lengths_mm()[i] * dl[i]
                + m.tension_n_per_mm / t.areas_mm2()[i] * lap
                + dp,
        );
    }
    if incompressible {
        r.push(t.areas_mm2().iter().zip(dl).map(|(a, d)| a * d).sum());
    }
    r
}

/// Solves the paper's N+1 equations densely (nalgebra LU), independent of the sparse path.
fn dense(
    t: &LemTopology,
    m: &LemMaterial,
    presses: &[Press],
    incompressible: bool,
) -> (Vec<f64>, f64) {
    let n = t.len();
    let size = if incompressible { n + 1 } else { n };
    let mut a = DMatrix::<f64>::zeros(size, size);
    let mut b = DVector::<f64>::zeros(size);
    for i in 0..n {
        if let Some(p) = presses.iter().find(|p| p.element == i) {
            a[(i, i)] = 1.0;
            b[i] = p.dl_mm;
            continue;
        }
        a[(i, i)] += m.young_mpa / t.lengths_mm()[i];
        if incompressible {
            a[(i, n)] = 1.0;
        }
    }
    for &(p, q) in t.edges() {
        for (i, j) in [(p as usize, q as usize), (q as usize, p as usize)] {
            if presses.iter().any(|p| p.element == i) {
                continue;
            }
            let c = m.tension_n_per_mm / t.areas_mm2()[i];
            a[(i, i)] += c;
            a[(i, j)] -= c;
        }
    }
    if incompressible {
        for i in 0..n {
            a[(n, i)] = t.areas_mm2()[i];
        }
    }
    let x = a.lu().solve(&b).expect("dense system is regular");
    let dp = if incompressible { x[n] } else { 0.0 };
    (x.iter().take(n).copied().collect(), dp)
}

/// A small irregular mesh: a perturbed 7×6 grid, so areas differ from element to element.
fn irregular_topology() -> LemTopology {
    let grid = TriMesh::planar_grid(7, 6, 1.0).unwrap();
    let (mut p, t) = grid.into_parts();
    for (i, x) in p.iter_mut().enumerate() {
        let s = (i as f64 * 1.37).sin();
        *x += DVec3::new(0.25 * s, 0.2 * (i as f64 * 0.71).cos(), 0.0);
    }
    let mesh = TriMesh::new(p, t).unwrap();
    let lengths = (0..mesh.vertex_count())
        .map(|i| 8.0 + (i % 5) as f64)
        .collect();
    LemTopology::from_mesh(&mesh, 10.0)
        .unwrap()
        .with_lengths(lengths)
        .unwrap()
}

#[test]
fn sparse_solution_satisfies_the_dense_equations() {
    let m = material(0.05, 0.03);
    let topologies = [
        LemTopology::grid(6, 5, 1.0, 10.0).unwrap(),
        irregular_topology(),
    ];
    for t in topologies {
        let mut solver = LemSolver::new(t.clone(), m, &[]).unwrap();
        for presses in [
            vec![Press::depth(14, 2.0)],
            vec![Press::depth(3, 1.5), Press::depth(20, 0.5)],
        ] {
            for incompressible in [false, true] {
                let s = solver.solve(&presses, incompressible).unwrap();
                let res = residuals(&t, &m, &presses, &s.dl_mm, s.delta_p, incompressible);
                let worst = res.iter().fold(0.0f64, |w, r| w.max(r.abs()));
                assert!(worst < 1e-9, "residual {worst:e}");
                let (dl, dp) = dense(&t, &m, &presses, incompressible);
                for (a, b) in s.dl_mm.iter().zip(&dl) {
                    assert!((a - b).abs() < 1e-10, "{a} vs dense {b}");
                }
                assert!(
                    (s.delta_p - dp).abs() < 1e-12,
                    "ΔP {} vs dense {dp}",
                    s.delta_p
                );
                let volume = s.volume_change_mm3(&t);
                if incompressible {
                    assert!(volume.abs() < 1e-9, "volume change {volume:e}");
                    // Pressing in raises the fluid pressure: ΔP = P_atm − P_fluid < 0.
                    assert!(s.delta_p < 0.0);
                } else {
                    assert!(volume < 0.0);
                }
                // The reaction: eq. (2) at the pressed element, times its area, is the load.
                for (p, f) in presses.iter().zip(&s.forces_n) {
                    let i = p.element;
                    let mut nb = 0.0;
                    for &(a, b) in t.edges() {
                        let (a, b) = (a as usize, b as usize);
                        if a == i {
                            nb += s.dl_mm[i] - s.dl_mm[b];
                        } else if b == i {
                            nb += s.dl_mm[i] - s.dl_mm[a];
                        }
                    }
                    let load = m.young_mpa * t.areas_mm2()[i] / t.lengths_mm()[i] * s.dl_mm[i]
                        + m.tension_n_per_mm * nb
                        + t.areas_mm2()[i] * s.delta_p;
                    assert!((-load - f).abs() < 1e-10, "force {f} vs {}", -load);
                }
            }
        }
    }
}

#[test]
fn reciprocity() {
    let m = material(0.08, 0.02);
    let t = irregular_topology();
    let mut solver = LemSolver::new(t, m, &[]).unwrap();
    for incompressible in [false, true] {
        for (alpha, beta) in [(3usize, 30usize), (10, 11), (0, 41)] {
            // Unit loads: press with the depth that gives 1 N, read the other's response.
            let sa = solver
                .solve(&[Press::depth(alpha, 1.0)], incompressible)
                .unwrap();
            let sb = solver
                .solve(&[Press::depth(beta, 1.0)], incompressible)
                .unwrap();
            let ra = sa.dl_mm[beta] / sa.forces_n[0];
            let rb = sb.dl_mm[alpha] / sb.forces_n[0];
            assert!(
                (ra - rb).abs() < 1e-12 * ra.abs().max(1e-300),
                "{ra} vs {rb}"
            );
        }
    }
}

#[test]
fn cache_and_refactor() {
    let m = material(0.05, 0.03);
    let t = LemTopology::grid(30, 30, 1.0, 10.0).unwrap();
    let mut solver = LemSolver::new(t, m, &[]).unwrap();
    let base = solver.solves_performed();
    let a = solver.solve(&[Press::depth(100, 1.0)], true).unwrap();
    assert_eq!(solver.solves_performed(), base + 1);
    solver.solve(&[Press::depth(200, 2.0)], false).unwrap();
    // Returning to element 100 costs no new solve, at any depth, with or without ΔP.
    let again = solver.solve(&[Press::depth(100, 1.0)], true).unwrap();
    solver.solve(&[Press::depth(100, 3.0)], false).unwrap();
    assert_eq!(solver.solves_performed(), base + 2);
    assert_eq!(a, again);
    // A cache of 2 columns: a third element evicts the least recently used.
    solver.set_cache_columns(2);
    solver.solve(&[Press::depth(300, 1.0)], false).unwrap(); // evicts 200
    solver.solve(&[Press::depth(100, 1.0)], false).unwrap(); // hit
    assert_eq!(solver.solves_performed(), base + 3);
    solver.solve(&[Press::depth(200, 1.0)], false).unwrap(); // miss
    assert_eq!(solver.solves_performed(), base + 4);
    // More presses than cache columns still solve correctly.
    let many: Vec<Press> = (0..5).map(|k| Press::depth(50 + 97 * k, 1.0)).collect();
    let s = solver.solve(&many, true).unwrap();
    for p in &many {
        assert_eq!(s.dl_mm[p.element], -1.0);
    }
    // ...and the cache shrinks back to its 2 columns: the last two pressed are kept, the
    // first is not.
    let before = solver.solves_performed();
    solver
        .solve(&[Press::depth(many[4].element, 1.0)], false)
        .unwrap();
    solver
        .solve(&[Press::depth(many[3].element, 1.0)], false)
        .unwrap();
    assert_eq!(solver.solves_performed(), before);
    solver
        .solve(&[Press::depth(many[0].element, 1.0)], false)
        .unwrap();
    assert_eq!(solver.solves_performed(), before + 1);
    // New material: refactored with the same symbolic analysis, same answer as a new solver.
    let m2 = material(0.2, 0.01);
    solver.set_material(m2).unwrap();
    let x = solver.solve(&[Press::depth(100, 1.0)], true).unwrap();
    let mut fresh = LemSolver::new(solver.topology().clone(), m2, &[]).unwrap();
    let y = fresh.solve(&[Press::depth(100, 1.0)], true).unwrap();
    for (p, q) in x.dl_mm.iter().zip(&y.dl_mm) {
        assert!((p - q).abs() < 1e-12);
    }
}

#[test]
fn pinned_elements_stay_put() {
    let m = material(0.05, 0.03);
    let t = LemTopology::grid(12, 12, 1.0, 10.0).unwrap();
    // Pin the whole left column.
    let pinned: Vec<usize> = (0..12).map(|j| j * 12).collect();
    let mut solver = LemSolver::new(t.clone(), m, &pinned).unwrap();
    let s = solver
        .solve(&[Press::depth(12 * 6 + 2, 1.0)], true)
        .unwrap();
    for &p in &pinned {
        assert_eq!(s.dl_mm[p], 0.0);
    }
    assert!(s.volume_change_mm3(&t).abs() < 1e-10);
    // Dense check with the pins as zero-displacement presses.
    let mut as_presses: Vec<Press> = pinned
        .iter()
        .map(|&e| Press {
            element: e,
            dl_mm: 0.0,
        })
        .collect();
    as_presses.push(Press::depth(12 * 6 + 2, 1.0));
    let (dl, dp) = dense(&t, &m, &as_presses, true);
    for (a, b) in s.dl_mm.iter().zip(&dl) {
        assert!((a - b).abs() < 1e-10);
    }
    assert!((s.delta_p - dp).abs() < 1e-12);
    assert!(solver.solve(&[Press::depth(0, 1.0)], false).is_err());
}

#[test]
fn bad_presses_are_refused() {
    let t = LemTopology::grid(4, 4, 1.0, 10.0).unwrap();
    let mut solver = LemSolver::new(t, material(0.05, 0.03), &[]).unwrap();
    assert!(solver.solve(&[Press::depth(16, 1.0)], false).is_err());
    assert!(solver.solve(&[Press::depth(1, f64::NAN)], false).is_err());
    assert!(
        solver
            .solve(&[Press::depth(1, 1.0), Press::depth(1, 2.0)], false)
            .is_err()
    );
    // Every element pressed: no free element can take up the volume change.
    let all: Vec<Press> = (0..16).map(|e| Press::depth(e, 1.0)).collect();
    assert!(solver.solve(&all, true).is_err());
    assert!(
        LemSolver::new(
            LemTopology::grid(4, 4, 1.0, 10.0).unwrap(),
            material(-1.0, 0.03),
            &[]
        )
        .is_err()
    );
    assert!(LemTopology::grid(0, 4, 1.0, 10.0).is_err());
    assert!(LemTopology::grid(4, 4, f64::NAN, 10.0).is_err());
}

/// The continuum solution against the discrete LEM without incompressibility on a fine grid.
///
/// The effective contact radius of one pressed grid element is a = 0.2 h. Over the profile
/// radius the indentation agrees to 0.1 % of the depth RMS and 0.5 % beyond the first two
/// lattice shells; at the nearest neighbours (r = h, √2 h) the 4-neighbour lattice is not
/// isotropic and no rotationally symmetric profile can do better than about 1.2 %.
#[test]
fn continuum_matches_fine_grid() {
    let h = 0.5;
    let n = 201; // ±50 mm: more than 8 decay lengths to the free edge.
    let depth = 2.0;
    // E = 0.05 MPa, L0 = 10 mm; k = 0.045 and 0.18 N/mm give λ = 3 and 6 mm.
    for tension in [0.045, 0.18] {
        let m = LemMaterial {
            young_mpa: 0.05,
            length_mm: 10.0,
            tension_n_per_mm: tension,
        };
        let t = LemTopology::grid(n, n, h, m.length_mm).unwrap();
        let mut solver = LemSolver::new(t.clone(), m, &[]).unwrap();
        let centre = (n / 2) * n + n / 2;
        let s = solver.solve(&[Press::depth(centre, depth)], false).unwrap();
        let profile = ContinuumProfile::from_material(&m, 0.2 * h, 15.0).unwrap();
        let x0 = t.positions_mm()[centre];
        let (mut worst_near, mut worst_far, mut sum_sq, mut count) = (0.0f64, 0.0f64, 0.0, 0.0);
        for (p, dl) in t.positions_mm().iter().zip(&s.dl_mm) {
            let r = p.distance(x0);
            if r > profile.radius_mm() {
                continue;
            }
            let err = (dl + depth * profile.weight(r)).abs() / depth;
            if r > 2.0 * h {
                worst_far = worst_far.max(err);
            } else {
                worst_near = worst_near.max(err);
            }
            sum_sq += err * err;
            count += 1.0;
        }
        let rms = (sum_sq / count).sqrt();
        let f = s.forces_n[0];
        let f_model = profile.force_n(&m, depth);
        println!(
            "λ = {:.1} mm: profile error rms {:.3} %, r > 2h {:.3} %, r ≤ 2h {:.3} %; force {f:.5} N vs continuum {f_model:.5} N",
            m.lambda_mm(),
            100.0 * rms,
            100.0 * worst_far,
            100.0 * worst_near
        );
        assert!(rms < 0.001, "rms profile error {rms}");
        assert!(worst_far < 0.005, "profile error beyond 2h {worst_far}");
        assert!(
            worst_near < 0.015,
            "profile error at the first lattice shells {worst_near}"
        );
        assert!(
            (f - f_model).abs() < 0.01 * f,
            "force {f} vs continuum {f_model}"
        );
    }
}
