//! The CT-to-scene figures, each beside its baseline in the same run; `clem bench` runs these
//! and prints what they return.

use crate::marching_cubes;
use crate::patient::{PatientOptions, generate_patient};
use clem_geom::Volume;
use clem_geom::timing::{BenchResult, BenchSize, median, median_time, ms};
use serde::Serialize;
use std::time::Instant;

/// The iso-level of the marching-cubes figures, HU: the skin against air.
pub const SKIN_LEVEL_HU: f64 = -300.0;

/// Marching cubes on one CT at [`SKIN_LEVEL_HU`], on the default thread pool and on one thread.
#[derive(Debug, Serialize)]
pub struct MarchingCubesFigures {
    /// Threads of the default pool.
    pub threads: usize,
    /// On the default pool, ms.
    pub parallel_ms: f64,
    /// On one thread, ms.
    pub one_thread_ms: f64,
    /// Voxels per second on the default pool, millions.
    pub megavoxels_per_s: f64,
    /// Triangles of the surface.
    pub triangles: usize,
}

/// Times marching cubes on `volume` (any sample type that converts to HU as f64).
///
/// # Errors
/// When the surface cannot be extracted or a one-thread pool cannot be made.
pub fn marching_cubes_figures<T>(
    volume: &Volume<T>,
    size: BenchSize,
) -> BenchResult<MarchingCubesFigures>
where
    T: Copy + Into<f64> + Send + Sync,
{
    let reps = size.pick(1, 3, 7);
    let mut result = Ok(0);
    let parallel = median_time(reps, |_| {
        result = marching_cubes(volume, SKIN_LEVEL_HU).map(|m| m.triangle_count());
    });
    let triangles = result.clone()?;
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let single = median_time(reps, |_| {
        one.install(|| {
            result = marching_cubes(volume, SKIN_LEVEL_HU).map(|m| m.triangle_count());
        });
    });
    result?;
    Ok(MarchingCubesFigures {
        threads: rayon::current_num_threads(),
        parallel_ms: ms(parallel),
        one_thread_ms: ms(single),
        megavoxels_per_s: volume.len() as f64 / parallel.as_secs_f64() / 1e6,
        triangles,
    })
}

/// Generating patients without meshing them (`clem patient` without `--scene`; issue 12 asks
/// under 3 s each).
#[derive(Debug, Serialize)]
pub struct PatientFigures {
    /// Seeds 1..=seeds were generated.
    pub seeds: u64,
    /// Median per patient, ms.
    pub median_ms: f64,
    /// Slowest patient, ms.
    pub max_ms: f64,
    /// Redraws over all seeds (a draw whose landmarks cannot all be placed is drawn again).
    pub redraws: u32,
}

/// Generates the patients of seeds 1..=N (N = 1 smoke, 5 quick, else 20), one at a time.
///
/// # Errors
/// When a seed cannot be generated.
pub fn patient_figures(size: BenchSize) -> BenchResult<PatientFigures> {
    let seeds = size.pick(1, 5, 20);
    let mut times = Vec::new();
    let mut redraws = 0;
    for seed in 1..=seeds {
        let t = Instant::now();
        let p = generate_patient(&PatientOptions {
            seed,
            ..PatientOptions::default()
        })?;
        times.push(ms(t.elapsed()));
        redraws += p.redraws;
    }
    Ok(PatientFigures {
        seeds,
        max_ms: times.iter().copied().fold(0.0, f64::max),
        median_ms: median(times).unwrap_or(0.0),
        redraws,
    })
}
