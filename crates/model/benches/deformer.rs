//! Deformer update (indexed) against a brute-force pass of eq. 17, on planar meshes at 0.5 mm.
#![allow(clippy::expect_used)]

use clem_geom::{DVec3, TriMesh};
use clem_model::{ClemProfile, Contact, Deformer, deform_brute_force_into};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn contact(centre: DVec3, k: usize) -> Contact {
    let x0 = centre + DVec3::new((k % 7) as f64 * 0.3, (k % 5) as f64 * 0.2, 0.0);
    Contact {
        rest_point_mm: x0,
        tool_tip_mm: x0 + DVec3::new(0.1, 0.0, -3.0),
    }
}

fn bench(c: &mut Criterion) {
    let profile = ClemProfile::new(0.0008, 0.25, 0.0, 15.0).expect("valid profile");
    let mut group = c.benchmark_group("deformer");
    group.sample_size(20);
    let sides: &[usize] = if std::env::var_os("CLEM_BENCH_LARGE").is_some() {
        &[100, 317, 1000, 2000]
    } else {
        &[100, 317, 1000]
    };
    for &side in sides {
        let mesh = TriMesh::planar_grid(side, side, 0.5).expect("grid mesh");
        let rest = mesh.positions();
        let centre = DVec3::new(side as f64 * 0.25, side as f64 * 0.25, 0.0);
        let n = rest.len();
        let mut deformer = Deformer::new(rest, profile).expect("deformer");
        let mut k = 0usize;
        group.bench_function(BenchmarkId::new("indexed", n), |b| {
            b.iter(|| {
                k += 1;
                black_box(deformer.apply_many(&[contact(centre, k)]).len())
            })
        });
        let mut out = vec![DVec3::ZERO; n];
        group.bench_function(BenchmarkId::new("brute_force", n), |b| {
            b.iter(|| {
                k += 1;
                deform_brute_force_into(rest, &profile, &[contact(centre, k)], &mut out);
                black_box(out[n / 2])
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
