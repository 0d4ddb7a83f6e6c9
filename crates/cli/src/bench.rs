//! `clem bench`: the headline speed figures, each measured beside its baseline in the same run.
//!
//! The measurements live beside their code, as plain functions (`clem_model::bench`,
//! `clem_anatomy::bench`, `clem_sim::bench`, `clem_app::bench`, `clem_ultrasound::bench_frames`);
//! this command finds the shared data, runs them with a progress bar, and prints.

use anyhow::{Result, anyhow};
use clap::Args;
use clem_anatomy::bench::{MarchingCubesFigures, PatientFigures};
use clem_app::bench::RenderFigures;
use clem_geom::timing::{BenchSize, ms};
use clem_model::bench::{
    DeformerFigures, FIT_SAMPLES, FitFigures, LemFigures, SPACING_MM, ScanFigures, TORSO_PRESS_MM,
};
use clem_sim::bench::ServoFigures;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `clem bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Smaller sizes and fewer repetitions: tens of seconds to minutes (144 s on 2 shared cores
    /// with Mesa llvmpipe; the POPI marching cubes and the offscreen rendering dominate).
    #[arg(long, conflicts_with = "smoke")]
    quick: bool,
    /// Every measurement once on the smallest inputs, in seconds: shows that each path runs
    /// (the test suite's run); its times are not figures to report.
    #[arg(long)]
    smoke: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// The shared data folder (POPI and the Torso scans); default `$CLEM_DATA`, else
    /// `../shared/data` from the current folder, else beside the checkout the running `clem`
    /// was built in (`target/PROFILE/clem` → `../shared/data`). Benchmarks whose data is not
    /// found say so and are skipped.
    #[arg(long, value_name = "DIR")]
    data: Option<PathBuf>,
}

/// Figures measured on one input (a file, a scene), or why they are missing.
#[derive(Debug, Serialize)]
struct Measured<T> {
    /// What they were measured on.
    on: String,
    #[serde(flatten)]
    figures: Option<T>,
    /// Why the figures are missing, when they are.
    skipped: Option<String>,
}

impl<T> Measured<T> {
    /// The figures `run` gives on `on`, or its error as the reason they are missing.
    fn of(on: impl Into<String>, run: impl FnOnce() -> Result<T>) -> Self {
        match run() {
            Ok(figures) => Self {
                on: on.into(),
                figures: Some(figures),
                skipped: None,
            },
            Err(e) => Self::skipped(on, format!("{e:#}")),
        }
    }

    fn skipped(on: impl Into<String>, why: String) -> Self {
        Self {
            on: on.into(),
            figures: None,
            skipped: Some(why),
        }
    }
}

/// Reading POPI and its marching cubes.
#[derive(Debug, Serialize)]
struct PopiFigures {
    /// Reading the DICOM series, ms.
    read_ms: f64,
    #[serde(flatten)]
    marching_cubes: MarchingCubesFigures,
}

/// A B-mode frame on the built-in phantom at its insertion site (short axis, the probe
/// pressed 8 mm: the skin deformed and the vein collapsed), on the CPU.
#[derive(Debug, Serialize)]
struct UltrasoundFigures {
    /// Image side, px.
    size: u32,
    /// Median frame time, ms.
    median_ms: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    /// `--quick` or `--smoke` (kept for the scripts that read it before `size` was added).
    quick: bool,
    /// `smoke`, `quick` or `full`.
    size: &'static str,
    deformer: Vec<DeformerFigures>,
    lem: Vec<LemFigures>,
    fit: FitFigures,
    /// The Torso scan pair to a profile.
    scan: Measured<ScanFigures>,
    /// Marching cubes on the POPI thorax.
    mesh: Measured<PopiFigures>,
    servo: Vec<ServoFigures>,
    render: Vec<Measured<RenderFigures>>,
    ultrasound: Vec<UltrasoundFigures>,
    patient: PatientFigures,
}

/// A library's boxed error as this command's.
fn boxed<T>(r: clem_geom::timing::BenchResult<T>) -> Result<T> {
    r.map_err(|e| anyhow!(e))
}

/// Runs `clem bench`.
pub fn run(args: &BenchArgs) -> Result<()> {
    let data = data_folder(args.data.as_deref())?;
    let size = if args.smoke {
        BenchSize::Smoke
    } else if args.quick {
        BenchSize::Quick
    } else {
        BenchSize::Full
    };
    let sides: &[usize] = size.pick(&[100, 317], &[100, 317, 1000], &[100, 317, 1000, 2000]);
    let grids: &[usize] = size.pick(&[50], &[100, 200], &[100, 200, 300]);
    let bar = ProgressBar::new((sides.len() + grids.len() + 7) as u64);
    bar.set_style(
        ProgressStyle::with_template("{msg:32} {bar:30} {pos}/{len} [{elapsed}]")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let step = |msg: String| {
        bar.inc(1);
        bar.set_message(msg);
    };
    let mut deformer = Vec::new();
    for &side in sides {
        bar.set_message(format!("deformer, {} vertices", side * side));
        deformer.push(boxed(clem_model::bench::deformer(side, size))?);
        bar.inc(1);
    }
    let mut lem = Vec::new();
    for &side in grids {
        bar.set_message(format!("LEM, {} elements", side * side));
        lem.push(boxed(clem_model::bench::lem(side, size))?);
        bar.inc(1);
    }
    bar.set_message(format!("fit, {FIT_SAMPLES} samples"));
    let fit = boxed(clem_model::bench::fitting(size))?;
    step("scan profile, Torso".into());
    let scan = match shared_data(data.as_deref(), "meshes/Torso.obj") {
        Some(path) => Measured::of(path.display().to_string(), || {
            boxed(clem_model::bench::scan_profile(
                clem_io::read_mesh(&path)?,
                size,
            ))
        }),
        None => not_found("meshes/Torso.obj"),
    };
    step("marching cubes, POPI thorax".into());
    let mesh = match shared_data(data.as_deref(), "ct/popi-thorax-00") {
        Some(folder) => Measured::of(folder.display().to_string(), || {
            let t = Instant::now();
            let ct = clem_io::read_dicom_series(&folder, None)?;
            let read_ms = ms(t.elapsed());
            Ok(PopiFigures {
                read_ms,
                marching_cubes: boxed(clem_anatomy::bench::marching_cubes_figures(
                    &ct.volume, size,
                ))?,
            })
        }),
        None => not_found("ct/popi-thorax-00"),
    };
    step("servo, 1 kHz, with the frame loop".into());
    let (phantom, _) = crate::sim_cmd::load_scene(None)?;
    let script =
        clem_sim::script::Script::parse(size.pick(SMOKE_SERVO_SCRIPT, SERVO_SCRIPT, SERVO_SCRIPT))?;
    let alone = clem_sim::bench::servo(&phantom, &script, "frame loop (skin deformed at 60 Hz)")?;
    let busy = clem_app::bench::BusyRenderer::start(&phantom);
    let beside = clem_sim::bench::servo(&phantom, &script, "frame loop + offscreen rendering");
    drop(busy);
    let servo = vec![alone, beside?];
    step("render, 1280×720 offscreen".into());
    let render = [
        ("built-in phantom", Ok(phantom.clone())),
        (
            "1M-triangle surface",
            clem_app::bench::million_triangle_scene(),
        ),
    ]
    .into_iter()
    .map(|(name, scene)| Measured::of(name, || clem_app::bench::render_figures(&scene?, size)))
    .collect();
    step("ultrasound, 256² and 512²".into());
    let ultrasound = bench_ultrasound(&phantom, size)?;
    step("patient generator".into());
    let patient = boxed(clem_anatomy::bench::patient_figures(size))?;
    bar.finish_and_clear();
    let report = Report {
        quick: size != BenchSize::Full,
        size: size.name(),
        deformer,
        lem,
        fit,
        scan,
        mesh,
        servo,
        render,
        ultrasound,
        patient,
    };
    if args.json {
        outln!("{}", serde_json::to_string(&report)?)?;
    } else {
        print_report(&report)?;
    }
    Ok(())
}

/// The example script the servo figures run.
const SERVO_SCRIPT: &str = include_str!("../../../examples/infraclavicular.toml");

/// `--smoke`'s servo script: 5 mm in from the insertion site at 10 mm/s (about a second).
const SMOKE_SERVO_SCRIPT: &str = "[[step]]\naction = 'insert'\nentry = 'insertion_site'\n\
                                  aim = 'vein_target'\nspeed_mm_s = 10.0\ndepth_mm = 5.0\n";

/// Times `clem_ultrasound` frames of 256² and 512² pixels (issue 13: under 10 and 30 ms).
fn bench_ultrasound(scene: &clem_scene::Scene, size: BenchSize) -> Result<Vec<UltrasoundFigures>> {
    let us = clem_ultrasound::UltrasoundScene::new(scene)?;
    let site = scene
        .landmark(clem_scene::landmark::INSERTION_SITE)
        .ok_or_else(|| anyhow!("the built-in phantom has no insertion site"))?;
    [256, 512]
        .into_iter()
        .map(|side| {
            let median_ms = clem_ultrasound::bench_frames(&us, site, side, size.pick(1, 10, 30))?;
            Ok(UltrasoundFigures {
                size: side,
                median_ms,
            })
        })
        .collect()
}

/// The shared data folder, found at run time ([`BenchArgs::data`]); `None` when no candidate
/// exists.
///
/// # Errors
/// When `--data` names a folder that does not exist.
fn data_folder(explicit: Option<&Path>) -> Result<Option<PathBuf>> {
    if let Some(dir) = explicit {
        anyhow::ensure!(dir.is_dir(), "--data {}: not a folder", dir.display());
        return Ok(Some(dir.to_path_buf()));
    }
    let from_env = std::env::var_os("CLEM_DATA").map(PathBuf::from);
    // target/PROFILE/clem → the checkout → ../shared/data beside it.
    let beside_checkout = std::env::current_exe().ok().and_then(|exe| {
        Some(
            exe.parent()?
                .parent()?
                .parent()?
                .parent()?
                .join("shared/data"),
        )
    });
    Ok([
        from_env,
        Some(PathBuf::from("../shared/data")),
        beside_checkout,
    ]
    .into_iter()
    .flatten()
    .find(|dir| dir.is_dir()))
}

/// `rel` under the data folder, when both exist.
fn shared_data(data: Option<&Path>, rel: &str) -> Option<PathBuf> {
    data.map(|dir| dir.join(rel)).filter(|p| p.exists())
}

/// Figures whose data file is not in the data folder.
fn not_found<T>(rel: &str) -> Measured<T> {
    Measured::skipped(rel, format!("{rel} not found in the data folder (--data)"))
}

/// Prints the report as tables, one section per measurement.
fn print_report(r: &Report) -> Result<()> {
    let sections: [fn(&Report) -> Result<()>; 8] = [
        print_deformer,
        print_lem,
        print_fit,
        print_marching_cubes,
        print_servo,
        print_render,
        print_ultrasound,
        print_patients,
    ];
    for (k, section) in sections.iter().enumerate() {
        if k > 0 {
            outln!()?;
        }
        section(r)?;
    }
    Ok(())
}

/// Prints the deformer against brute force.
fn print_deformer(r: &Report) -> Result<()> {
    outln!(
        "Deformer (eq. 17, R = 15 mm, planar mesh at {SPACING_MM} mm): indexed update vs brute force"
    )?;
    outln!(
        "{:>10} {:>9} {:>12} {:>14} {:>14} {:>9}",
        "vertices",
        "in range",
        "index (ms)",
        "indexed (µs)",
        "brute (µs)",
        "speedup"
    )?;
    for d in &r.deformer {
        outln!(
            "{:>10} {:>9} {:>12.1} {:>14.1} {:>14.1} {:>8.0}×",
            d.vertices,
            d.in_range,
            d.index_build_ms,
            d.indexed_update_us,
            d.brute_force_us,
            d.speedup
        )?;
    }
    Ok(())
}

/// Prints the LEM solver against refactoring.
fn print_lem(r: &Report) -> Result<()> {
    outln!("Discrete LEM on a grid (sparse Cholesky, factor reused) vs refactoring per contact")?;
    outln!(
        "{:>9} {:>10} {:>11} {:>13} {:>13} {:>15} {:>12} {:>15} {:>9}",
        "elements",
        "nonzeros",
        "factor ms",
        "refactor ms",
        "contact ms",
        "contact+ΔP ms",
        "cached ms",
        "refactor+solve",
        "speedup"
    )?;
    for l in &r.lem {
        outln!(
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
        )?;
    }
    Ok(())
}

/// Prints the fits and the scan profile.
fn print_fit(r: &Report) -> Result<()> {
    let f = &r.fit;
    outln!(
        "Fitting (Levenberg–Marquardt, several starts) to a noisy C-LEM profile of {} samples, r in 0..15 mm",
        f.samples_used
    )?;
    outln!("  C-LEM (α, C1, C2)      {:>10.2} ms", f.clem_ms)?;
    outln!("  continuum (λ, a)       {:>10.2} ms", f.continuum_ms)?;
    match &r.scan.figures {
        Some(s) => {
            let c = s.contact_mm;
            outln!(
                "Scan pair to profile (radial, 0.5 mm, R = 15 mm) on {} ({} vertices), pressed {TORSO_PRESS_MM} mm at ({:.1}, {:.1}, {:.1})",
                r.scan.on,
                s.vertices,
                c[0],
                c[1],
                c[2]
            )?;
            outln!(
                "  {:<22} {:>10.2} ms   ({} measurements used)",
                "pressed mesh",
                s.mesh_ms,
                s.mesh_measurements
            )?;
            outln!(
                "  {:<22} {:>10.2} ms   ({} measurements used)",
                "pressed cloud (1 in 2)",
                s.cloud_ms,
                s.cloud_measurements
            )?;
        }
        None => outln!(
            "Scan pair to profile on the Torso: skipped: {}",
            r.scan.skipped.as_deref().unwrap_or_default()
        )?,
    }
    Ok(())
}

/// Prints marching cubes on POPI.
fn print_marching_cubes(r: &Report) -> Result<()> {
    match &r.mesh.figures {
        Some(m) => {
            let mc = &m.marching_cubes;
            outln!(
                "Marching cubes, POPI thorax at {} HU ({} triangles; read {:.0} ms)",
                clem_anatomy::bench::SKIN_LEVEL_HU,
                mc.triangles,
                m.read_ms
            )?;
            outln!(
                "  {} threads {:>8.1} ms ({:.0} Mvoxel/s), 1 thread {:>8.1} ms",
                mc.threads,
                mc.parallel_ms,
                mc.megavoxels_per_s,
                mc.one_thread_ms
            )?;
        }
        None => outln!(
            "Marching cubes on POPI: skipped: {}",
            r.mesh.skipped.as_deref().unwrap_or_default()
        )?,
    }
    Ok(())
}

/// Prints the servo alone and beside the renderer.
fn print_servo(r: &Report) -> Result<()> {
    outln!(
        "Servo at 1 kHz running {} on the built-in phantom (real-time priority: {})",
        if r.size == "smoke" {
            "a 5 mm insertion"
        } else {
            "the infraclavicular procedure"
        },
        r.servo.first().is_some_and(|s| s.realtime_priority)
    )?;
    outln!(
        "{:<38} {:>9} {:>11} {:>11} {:>11} {:>9} {:>12} {:>12}",
        "beside it",
        "rate Hz",
        "err p50 µs",
        "err p99 µs",
        "err max µs",
        "overruns",
        "tick p50 µs",
        "tick p99 µs"
    )?;
    for s in &r.servo {
        outln!(
            "{:<38} {:>9.1} {:>11.1} {:>11.1} {:>11.0} {:>9} {:>12.1} {:>12.1}",
            s.load,
            s.servo.rate_hz,
            s.servo.period_error_p50_us,
            s.servo.period_error_p99_us,
            s.servo.period_error_max_us,
            s.servo.overruns,
            s.servo.compute_p50_us,
            s.servo.compute_p99_us
        )?;
    }
    Ok(())
}

/// Prints the frames at both qualities.
fn print_render(r: &Report) -> Result<()> {
    outln!(
        "Rendering at 1280×720 offscreen (opaque skin) at full detail (4× MSAA) and light (no MSAA, no back faces of opaque meshes, tissues under the skin decimated), and a moving contact's CPU work per frame"
    )?;
    for m in &r.render {
        match &m.figures {
            Some(f) => outln!(
                "  {:<22} full {:>9} triangles {:>8.1} ms ({:.1} fps)  light {:>9} triangles {:>8.1} ms ({:.1} fps)  deform + upload {:>8.1} µs  trainer CPU per frame {:>8.1} µs  on {}",
                m.on,
                f.triangles,
                f.frame_ms,
                f.fps,
                f.light_triangles,
                f.light_frame_ms,
                f.light_fps,
                f.deform_upload_us.unwrap_or(f64::NAN),
                f.cpu_frame_us,
                f.adapter
            )?,
            None => outln!(
                "  {}: skipped: {}",
                m.on,
                m.skipped.as_deref().unwrap_or_default()
            )?,
        }
    }
    Ok(())
}

/// Prints the B-mode frames.
fn print_ultrasound(r: &Report) -> Result<()> {
    outln!(
        "Ultrasound (B-mode, CPU) on the built-in phantom, short axis at the insertion site, pressed 8 mm"
    )?;
    for u in &r.ultrasound {
        outln!(
            "  {0}×{0} px: median {1:.1} ms per frame",
            u.size,
            u.median_ms
        )?;
    }
    Ok(())
}

/// Prints the patient generator.
fn print_patients(r: &Report) -> Result<()> {
    let p = &r.patient;
    outln!(
        "Patient generator (clem patient, no --scene), seeds 1-{}: median {:.0} ms, max {:.0} ms per patient, {} redraws",
        p.seeds,
        p.median_ms,
        p.max_ms,
        p.redraws
    )?;
    Ok(())
}
