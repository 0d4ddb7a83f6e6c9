//! LEM on grids: factorization, a new contact with the factor reused, a cached contact, and
//! the alternative of refactoring for every contact.
#![allow(clippy::expect_used)]

use clem_model::{LemMaterial, LemSolver, LemTopology, Press};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let material = LemMaterial {
        young_mpa: 0.05,
        length_mm: 10.0,
        tension_n_per_mm: 0.045,
    };
    let mut group = c.benchmark_group("lem");
    group.sample_size(10);
    for side in [100usize, 200, 300] {
        let n = side * side;
        let topology = LemTopology::grid(side, side, 0.5, 10.0).expect("grid");
        group.bench_function(BenchmarkId::new("factor", n), |b| {
            b.iter(|| LemSolver::new(topology.clone(), material, &[]).expect("factor"))
        });
        let mut solver = LemSolver::new(topology.clone(), material, &[]).expect("factor");
        let mut k = 0usize;
        let mut next = move || {
            k += 1;
            (k * 7919 + n / 3) % n
        };
        group.bench_function(BenchmarkId::new("new_contact", n), |b| {
            b.iter(|| {
                black_box(
                    solver
                        .solve(&[Press::depth(next(), 1.0)], true)
                        .expect("solve"),
                )
            })
        });
        group.bench_function(BenchmarkId::new("cached_contact", n), |b| {
            b.iter(|| {
                black_box(
                    solver
                        .solve(&[Press::depth(n / 2, 1.0)], true)
                        .expect("solve"),
                )
            })
        });
        group.bench_function(BenchmarkId::new("refactor_and_solve", n), |b| {
            b.iter(|| {
                solver.set_material(material).expect("refactor");
                black_box(
                    solver
                        .solve(&[Press::depth(next(), 1.0)], true)
                        .expect("solve"),
                )
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
