//! `clem bench`: the headline speed figures, each measured beside its baseline in the same run.

use anyhow::Result;
use clap::Args;
use clem_geom::{DVec3, TriMesh};
use clem_model::{
    ClemProfile, Contact, Deformer, LemMaterial, LemSolver, LemTopology, Press,
    deform_brute_force_into,
};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::time::{Duration, Instant};

/// Arguments of `clem bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Smaller sizes and fewer repetitions (about ten seconds).
    #[arg(long)]
    quick: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// Mesh spacing of the deformer benchmark, mm.
const SPACING_MM: f64 = 0.5;

#[derive(Debug, Serialize)]
struct DeformerFigures {
    vertices: usize,
    in_range: usize,
    index_build_ms: f64,
    indexed_update_us: f64,
    brute_force_us: f64,
    speedup: f64,
}

#[derive(Debug, Serialize)]
struct LemFigures {
    elements: usize,
    factor_nonzeros: usize,
    factor_ms: f64,
    refactor_numeric_ms: f64,
    new_contact_ms: f64,
    new_contact_incompressible_ms: f64,
    cached_contact_ms: f64,
    refactor_and_solve_ms: f64,
    speedup_vs_refactor: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    quick: bool,
    deformer: Vec<DeformerFigures>,
    lem: Vec<LemFigures>,
}

/// Median wall time of `reps` runs of `f` (after one warm-up run).
fn median(reps: usize, mut f: impl FnMut(usize)) -> Duration {
    f(usize::MAX);
    let mut times: Vec<Duration> = (0..reps)
        .map(|k| {
            let t = Instant::now();
            f(k);
            t.elapsed()
        })
        .collect();
    times.sort_unstable();
    times[times.len() / 2]
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Runs `clem bench`.
pub fn run(args: &BenchArgs) -> Result<()> {
    let sides: &[usize] = if args.quick {
        &[100, 317, 1000]
    } else {
        &[100, 317, 1000, 2000]
    };
    let grids: &[usize] = if args.quick {
        &[100, 200]
    } else {
        &[100, 200, 300]
    };
    let bar = ProgressBar::new((sides.len() + grids.len()) as u64);
    bar.set_style(
        ProgressStyle::with_template("{msg:32} {bar:30} {pos}/{len} [{elapsed}]")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut report = Report {
        quick: args.quick,
        deformer: Vec::new(),
        lem: Vec::new(),
    };
    for &side in sides {
        bar.set_message(format!("deformer, {} vertices", side * side));
        report.deformer.push(bench_deformer(side, args.quick)?);
        bar.inc(1);
    }
    for &side in grids {
        bar.set_message(format!("LEM, {} elements", side * side));
        report.lem.push(bench_lem(side, args.quick)?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print_report(&report);
    }
    Ok(())
}

fn bench_deformer(side: usize, quick: bool) -> Result<DeformerFigures> {
    let mesh = TriMesh::planar_grid(side, side, SPACING_MM)?;
    let rest = mesh.positions();
    let profile = ClemProfile::new(0.0008, 0.25, 0.0, 15.0)?;
    let t = Instant::now();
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
    let reps = if quick { 50 } else { 200 };
    let indexed = median(reps, |k| {
        deformer.apply_many(&[contact(k)]);
    });
    let mut out = vec![DVec3::ZERO; rest.len()];
    let brute_reps = if quick { 5 } else { 15 };
    let brute = median(brute_reps, |k| {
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

fn bench_lem(side: usize, quick: bool) -> Result<LemFigures> {
    let material = LemMaterial {
        young_mpa: 0.05,
        length_mm: 10.0,
        tension_n_per_mm: 0.045,
    };
    let topology = LemTopology::grid(side, side, SPACING_MM, material.length_mm)?;
    let reps = if quick { 5 } else { 11 };
    let mut solver = None;
    let factor = median(reps.min(5), |_| {
        solver = LemSolver::new(topology.clone(), material, &[]).ok();
    });
    let mut solver = solver.ok_or_else(|| anyhow::anyhow!("the benchmark grid did not factor"))?;
    let refactor = median(reps, |_| {
        let _ = solver.set_material(material);
    });
    // New contacts: a different element every time, so every solve misses the cache.
    let n = side * side;
    let element = |k: usize| (k.wrapping_mul(7919) % n + n / 3) % n;
    let mut last = Ok(());
    let new_contact = median(reps * 4, |k| {
        last = solver
            .solve(&[Press::depth(element(k), 1.0)], false)
            .map(|_| ());
    });
    let new_incompressible = median(reps * 4, |k| {
        last = solver
            .solve(&[Press::depth(element(k ^ 0x5555), 1.0)], true)
            .map(|_| ());
    });
    let cached = median(reps * 4, |_| {
        last = solver.solve(&[Press::depth(n / 2, 1.0)], true).map(|_| ());
    });
    // The obvious alternative: factor the matrix for every contact (symbolic analysis kept).
    let refactor_and_solve = median(reps, |k| {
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

fn print_report(r: &Report) {
    println!(
        "Deformer (eq. 17, R = 15 mm, planar mesh at {SPACING_MM} mm): indexed update vs brute force"
    );
    println!(
        "{:>10} {:>9} {:>12} {:>14} {:>14} {:>9}",
        "vertices", "in range", "index (ms)", "indexed (µs)", "brute (µs)", "speedup"
    );
    for d in &r.deformer {
        println!(
            "{:>10} {:>9} {:>12.1} {:>14.1} {:>14.1} {:>8.0}×",
            d.vertices,
            d.in_range,
            d.index_build_ms,
            d.indexed_update_us,
            d.brute_force_us,
            d.speedup
        );
    }
    println!();
    println!("Discrete LEM on a grid (sparse Cholesky, factor reused) vs refactoring per contact");
    println!(
        "{:>9} {:>11} {:>13} {:>13} {:>15} {:>12} {:>15} {:>9}",
        "elements",
        "factor ms",
        "refactor ms",
        "contact ms",
        "contact+ΔP ms",
        "cached ms",
        "refactor+solve",
        "speedup"
    );
    for l in &r.lem {
        println!(
            "{:>9} {:>10} {:>11.2} {:>13.2} {:>13.3} {:>15.3} {:>12.4} {:>15.2} {:>8.1}×",
            l.elements,
            l.factor_nonzeros,
            l.factor_ms,
            l.refactor_numeric_ms,
            l.new_contact_ms,
            l.new_contact_incompressible_ms,
            l.cached_contact_ms,
            l.refactor_and_solve_ms,
            l.speedup_vs_refactor
        );
    }
}
