//! `clem bench`: the headline speed figures, each measured beside its baseline in the same run.

use anyhow::{Context, Result};
use clap::Args;
use clem_geom::{DVec3, TriMesh};
use clem_model::fit::{FitModel, ProfileSample, fit};
use clem_model::{
    ClemProfile, Contact, Deformer, LemMaterial, LemSolver, LemTopology, Press, Profile,
    ScanOptions, ScanSurface, deform_brute_force_into, profile_from_scans,
};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Arguments of `clem bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Smaller sizes and fewer repetitions: tens of seconds to minutes (144 s on 2 shared cores
    /// with Mesa llvmpipe; the POPI marching cubes and the offscreen rendering dominate).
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

/// Samples in the fitting benchmark's synthetic profile.
const FIT_SAMPLES: usize = 1000;

/// The indentation of the Torso scan pair, mm.
const TORSO_PRESS_MM: f64 = 5.0;

#[derive(Debug, Serialize)]
struct FitFigures {
    /// Samples the fits used (all of the synthetic profile: r in 0..15 mm).
    samples_used: usize,
    clem_1000_samples_ms: f64,
    continuum_1000_samples_ms: f64,
    /// The Torso mesh used for the scan figures; `None` when it was not found.
    torso: Option<String>,
    torso_vertices: Option<usize>,
    /// The scan pair's contact (a chest vertex), mm.
    torso_contact_mm: Option<[f64; 3]>,
    /// `profile_from_scans`, radial, default options: rest = the Torso mesh, pressed = it
    /// deformed by eq. 17 at the contact.
    scan_profile_torso_mesh_ms: Option<f64>,
    /// The same with the pressed scan as a point cloud of every other vertex.
    scan_profile_torso_cloud_ms: Option<f64>,
    /// Measurements each of the two used (of the 2938 sample lines).
    scan_mesh_measurements: Option<usize>,
    scan_cloud_measurements: Option<usize>,
    /// Why the scan figures are missing, when they are.
    torso_skipped: Option<String>,
}

/// Marching cubes on the POPI thorax CT at −300 HU (the skin against air).
#[derive(Debug, Default, Serialize)]
struct MeshFigures {
    ct: Option<String>,
    read_ms: Option<f64>,
    marching_cubes_ms: Option<f64>,
    marching_cubes_one_thread_ms: Option<f64>,
    threads: usize,
    megavoxels_per_s: Option<f64>,
    triangles: Option<usize>,
    /// Why the figures are missing, when they are.
    skipped: Option<String>,
}

/// The 1 kHz servo running the procedure (the example infraclavicular script on the built-in
/// phantom) while the frame loop deforms the skin at 60 Hz, alone and with a busy thread.
#[derive(Debug, Serialize)]
struct ServoFigures {
    /// What ran beside the servo.
    load: &'static str,
    outcome: String,
    ticks: u64,
    rate_hz: f64,
    period_error_p50_us: f64,
    period_error_p99_us: f64,
    period_error_max_us: f64,
    overruns: u64,
    /// The tick's own compute time (device, session, safety, publish), µs.
    compute_p50_us: f64,
    compute_p99_us: f64,
    /// Frame loop: median skin deformation per frame, µs.
    deform_p50_us: f64,
    /// Whether the servo thread ran under the real-time scheduling policy.
    realtime_priority: bool,
}

/// A frame at 1280×720 offscreen (the skin opaque) at full detail (4× MSAA) and at light
/// detail ([`clem_render::Quality::Light`]), and the per-frame CPU work of a moving contact: the C-LEM deformation of the skin and the upload of the changed range.
#[derive(Debug, Default, Serialize)]
struct RenderFigures {
    scene: String,
    triangles: usize,
    adapter: String,
    /// Median frame time (encode + GPU) at full detail, ms, and the frame rate it gives.
    frame_ms: Option<f64>,
    fps: Option<f64>,
    /// The same at light detail (no MSAA, the tissues under the skin decimated), and the
    /// triangles it draws.
    light_frame_ms: Option<f64>,
    light_fps: Option<f64>,
    light_triangles: usize,
    /// Median CPU time of deform + normals + upload of the changed range, µs.
    deform_upload_us: Option<f64>,
    /// The trainer's whole per-frame CPU path (deform, upload, UI) from `clem-app`.
    frame_cost: Option<serde_json::Value>,
    /// Its median, µs.
    cpu_frame_us: Option<f64>,
    /// Why the figures are missing, when they are.
    skipped: Option<String>,
}

#[derive(Debug, Serialize)]
struct Report {
    quick: bool,
    deformer: Vec<DeformerFigures>,
    lem: Vec<LemFigures>,
    fit: FitFigures,
    mesh: MeshFigures,
    servo: Vec<ServoFigures>,
    render: Vec<RenderFigures>,
    ultrasound: Vec<UltrasoundFigures>,
    patient: PatientFigures,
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

/// Times `clem_ultrasound` frames of 256² and 512² pixels (issue 13: under 10 and 30 ms).
fn bench_ultrasound(quick: bool) -> Result<Vec<UltrasoundFigures>> {
    let (scene, _) = crate::sim_cmd::load_scene(None)?;
    let us = clem_ultrasound::UltrasoundScene::new(&scene)?;
    let site = scene
        .landmark(clem_anatomy::scene::landmark::INSERTION_SITE)
        .context("the built-in phantom has no insertion site")?;
    [256, 512]
        .into_iter()
        .map(|size| {
            let median_ms =
                clem_ultrasound::bench_frames(&us, site, size, if quick { 10 } else { 30 })?;
            Ok(UltrasoundFigures { size, median_ms })
        })
        .collect()
}

/// `clem patient` without --scene: generating patients (issue 12: under 3 s each).
#[derive(Debug, Serialize)]
struct PatientFigures {
    seeds: u64,
    median_ms: f64,
    max_ms: f64,
    redraws: u32,
}

/// Generates patients for seeds 1..=N (N = 5 quick, else 20), one at a time.
fn bench_patient(quick: bool) -> Result<PatientFigures> {
    let seeds = if quick { 5 } else { 20 };
    let mut times = Vec::new();
    let mut redraws = 0;
    for seed in 1..=seeds {
        let t = Instant::now();
        let p = clem_anatomy::generate_patient(&clem_anatomy::PatientOptions {
            seed,
            ..clem_anatomy::PatientOptions::default()
        })?;
        times.push(ms(t.elapsed()));
        redraws += p.redraws;
    }
    times.sort_by(f64::total_cmp);
    Ok(PatientFigures {
        seeds,
        median_ms: times[times.len() / 2],
        max_ms: times.last().copied().unwrap_or(0.0),
        redraws,
    })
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
    let bar = ProgressBar::new((sides.len() + grids.len() + 7) as u64);
    bar.set_style(
        ProgressStyle::with_template("{msg:32} {bar:30} {pos}/{len} [{elapsed}]")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut deformer = Vec::new();
    let mut lem = Vec::new();
    for &side in sides {
        bar.set_message(format!("deformer, {} vertices", side * side));
        deformer.push(bench_deformer(side, args.quick)?);
        bar.inc(1);
    }
    for &side in grids {
        bar.set_message(format!("LEM, {} elements", side * side));
        lem.push(bench_lem(side, args.quick)?);
        bar.inc(1);
    }
    bar.set_message(format!("fit, {FIT_SAMPLES} samples"));
    let mut fit = bench_fit(args.quick)?;
    bar.inc(1);
    bar.set_message("scan profile, Torso");
    bench_torso_scans(&mut fit, args.quick);
    bar.inc(1);
    bar.set_message("marching cubes, POPI thorax");
    let mesh = bench_mesh(args.quick);
    bar.inc(1);
    bar.set_message("servo, 1 kHz, with the frame loop");
    let servo = bench_servo()?;
    bar.inc(1);
    bar.set_message("render, 1280×720 offscreen");
    let render = bench_render(args.quick);
    bar.inc(1);
    bar.set_message("ultrasound, 256² and 512²");
    let ultrasound = bench_ultrasound(args.quick)?;
    bar.inc(1);
    bar.set_message("patient generator");
    let patient = bench_patient(args.quick)?;
    bar.inc(1);
    bar.finish_and_clear();
    let report = Report {
        quick: args.quick,
        deformer,
        lem,
        fit,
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

/// A deterministic stand-in for Gaussian noise of unit variance (the sum of four uniforms).
fn noise(seed: &mut u64) -> f64 {
    let mut uniform = || {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    (uniform() + uniform() + uniform() + uniform()) * 3f64.sqrt()
}

/// Fitting C-LEM and the continuum model to a noisy synthetic C-LEM profile of 1000 samples.
fn bench_fit(quick: bool) -> Result<FitFigures> {
    let truth = ClemProfile::new(0.0008, 0.25, 0.0, 15.0)?;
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
    let reps = if quick { 5 } else { 21 };
    let mut last = None;
    let clem = median(reps, |_| {
        last = Some(fit(&samples, FitModel::Clem, 15.0));
    });
    let samples_used = last
        .take()
        .context("the C-LEM fit ran")?
        .context("the benchmark's C-LEM fit")?
        .samples;
    let continuum = median(reps, |_| {
        last = Some(fit(&samples, FitModel::Continuum, 15.0));
    });
    last.take()
        .context("the continuum fit ran")?
        .context("the benchmark's continuum fit")?;
    Ok(FitFigures {
        samples_used,
        clem_1000_samples_ms: ms(clem),
        continuum_1000_samples_ms: ms(continuum),
        torso: None,
        torso_vertices: None,
        torso_contact_mm: None,
        scan_profile_torso_mesh_ms: None,
        scan_profile_torso_cloud_ms: None,
        scan_mesh_measurements: None,
        scan_cloud_measurements: None,
        torso_skipped: None,
    })
}

/// `../shared/data/meshes/Torso.obj` from the current folder, else from the source tree.
fn torso_path() -> Option<PathBuf> {
    shared_data(&Path::new("meshes").join("Torso.obj"))
}

/// `rel` under `../shared/data` from the current folder, else from the source tree.
fn shared_data(rel: &Path) -> Option<PathBuf> {
    [
        PathBuf::from("../shared/data"),
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
    ]
    .into_iter()
    .map(|dir| dir.join(rel))
    .find(|p| p.exists())
}

/// POPI at −300 HU: the default thread pool against one thread, in the same run.
fn bench_mesh(quick: bool) -> MeshFigures {
    let mut figures = MeshFigures {
        threads: rayon::current_num_threads(),
        ..MeshFigures::default()
    };
    let Some(folder) = shared_data(Path::new("ct/popi-thorax-00")) else {
        figures.skipped = Some("../shared/data/ct/popi-thorax-00 not found".into());
        return figures;
    };
    if let Err(e) = mesh_figures(&folder, &mut figures, quick) {
        figures.skipped = Some(format!("{e:#}"));
    }
    figures
}

fn mesh_figures(folder: &Path, figures: &mut MeshFigures, quick: bool) -> Result<()> {
    figures.ct = Some(folder.display().to_string());
    let t = Instant::now();
    let ct = clem_io::read_dicom_series(folder, None)?;
    figures.read_ms = Some(ms(t.elapsed()));
    let reps = if quick { 3 } else { 7 };
    let mut result = Ok(0);
    let parallel = median(reps, |_| {
        result = clem_anatomy::marching_cubes(&ct.volume, -300.0).map(|m| m.triangle_count());
    });
    figures.triangles = Some(result.clone()?);
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let single = median(reps, |_| {
        one.install(|| {
            result = clem_anatomy::marching_cubes(&ct.volume, -300.0).map(|m| m.triangle_count());
        });
    });
    result?;
    figures.marching_cubes_ms = Some(ms(parallel));
    figures.marching_cubes_one_thread_ms = Some(ms(single));
    figures.megavoxels_per_s = Some(ct.volume.len() as f64 / parallel.as_secs_f64() / 1e6);
    Ok(())
}

/// The scan-to-profile figures on the Torso, or the reason they are missing.
fn bench_torso_scans(figures: &mut FitFigures, quick: bool) {
    let Some(path) = torso_path() else {
        figures.torso_skipped = Some(
            "../shared/data/meshes/Torso.obj not found (from the current folder or the source tree)"
                .to_string(),
        );
        return;
    };
    figures.torso = Some(path.display().to_string());
    if let Err(e) = torso_scans(&path, figures, quick) {
        figures.torso_skipped = Some(format!("{e:#}"));
    }
}

/// A vertex of the upper chest front (the Torso faces −y, z is up): of the vertices whose
/// normal points forward, the one nearest, across the front, to a point below the left
/// clavicle. Returns it with its outward normal.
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

fn torso_scans(path: &Path, figures: &mut FitFigures, quick: bool) -> Result<()> {
    let torso = clem_io::read_mesh(path)?;
    let (contact, normal) = chest_vertex(&torso)
        .with_context(|| format!("{}: no forward-facing chest vertex", path.display()))?;
    let profile = ClemProfile::new(0.0008, 0.25, 0.0, 15.0)?;
    let mut deformer = Deformer::new(torso.positions(), profile)?;
    deformer.apply(contact, contact - TORSO_PRESS_MM * normal);
    let pressed = torso.with_positions(deformer.positions().to_vec())?;
    let cloud = ScanSurface::Points(pressed.positions().iter().step_by(2).copied().collect());
    figures.torso_vertices = Some(torso.vertex_count());
    figures.torso_contact_mm = Some(contact.to_array());
    let rest = ScanSurface::Mesh(torso);
    let pressed = ScanSurface::Mesh(pressed);
    let options = ScanOptions::default();
    let reps = if quick { 3 } else { 11 };
    let time = |pressed: &ScanSurface| -> Result<(f64, usize)> {
        let mut last = None;
        let t = median(reps, |_| {
            last = Some(profile_from_scans(&rest, pressed, contact, &options));
        });
        let used = last.context("the scan profile ran")??.used;
        Ok((ms(t), used))
    };
    let (mesh_ms, mesh_used) = time(&pressed).context("Torso, pressed mesh")?;
    figures.scan_profile_torso_mesh_ms = Some(mesh_ms);
    figures.scan_mesh_measurements = Some(mesh_used);
    let (cloud_ms, cloud_used) = time(&cloud).context("Torso, pressed cloud")?;
    figures.scan_profile_torso_cloud_ms = Some(cloud_ms);
    figures.scan_cloud_measurements = Some(cloud_used);
    Ok(())
}

/// The phantom and a 1M-triangle surface, rendered and deformed.
fn bench_render(quick: bool) -> Vec<RenderFigures> {
    let mut out = Vec::new();
    let scenes: Vec<(String, Result<clem_anatomy::Scene>)> = vec![
        (
            "built-in phantom".to_owned(),
            crate::sim_cmd::load_scene(None).map(|(s, _)| s),
        ),
        ("1M-triangle surface".to_owned(), million_triangle_scene()),
    ];
    for (name, scene) in scenes {
        let mut figures = RenderFigures {
            scene: name,
            ..RenderFigures::default()
        };
        if let Err(e) = scene.and_then(|s| render_figures(&s, &mut figures, quick)) {
            figures.skipped = Some(format!("{e:#}"));
        }
        out.push(figures);
    }
    out
}

/// A skin-like sheet facing the front camera: 708 × 708 vertices at 0.2 mm make 1 000 000
/// triangles.
fn million_triangle_scene() -> Result<clem_anatomy::Scene> {
    let grid = TriMesh::planar_grid(708, 708, 0.2)?;
    // Stand it up facing anterior (−y), with a gentle curve so it is lit like a chest.
    let positions = grid
        .positions()
        .iter()
        .map(|p| DVec3::new(p.x, 0.002 * (p.x - 70.0).powi(2), p.y))
        .collect();
    let mesh = grid.with_positions(positions)?;
    Ok(clem_anatomy::Scene {
        name: "1M triangles".to_owned(),
        tissues: vec![clem_anatomy::Tissue::new(
            "skin",
            clem_anatomy::TissueRole::Skin,
            mesh,
        )],
        landmarks: vec![("insertion_site".to_owned(), DVec3::new(70.0, 0.0, 70.0))],
    })
}

fn render_figures(scene: &clem_anatomy::Scene, f: &mut RenderFigures, quick: bool) -> Result<()> {
    use clem_render::{
        Camera, FrameDesc, Material, OffscreenRenderer, Quality, QualityChoice, SkinUploader,
        ViewPreset,
    };
    let (lo, hi) = scene.bounds().context("empty scene")?;
    let desc = FrameDesc::new(
        1280,
        720,
        Camera::preset(ViewPreset::Front, lo, hi, 1280.0 / 720.0),
    );
    // Light first, so the full renderer is the one left for the deform-and-upload figure.
    let mut full = None;
    for choice in [QualityChoice::Light, QualityChoice::Full] {
        let (mut gpu, quality) = OffscreenRenderer::with_quality(choice)?;
        f.adapter = gpu.adapter_summary();
        let mut skin = None;
        let mut triangles = 0;
        for t in &scene.tissues {
            let is_skin = t.role == clem_anatomy::TissueRole::Skin;
            let mesh = clem_app::view3d::display_mesh(&t.mesh, is_skin, quality)?;
            let h = gpu.add_mesh(&mesh, Material::opaque(t.colour).with_opacity(t.opacity))?;
            triangles += mesh.triangle_count();
            if is_skin && skin.is_none() {
                skin = Some((h, t));
            }
        }
        gpu.render_image(&desc)?;
        let reps = if quick { 3 } else { 7 };
        let mut frames: Vec<f64> = (0..reps)
            .map(|_| {
                gpu.render_timed(&desc)
                    .map(|t| t.total().as_secs_f64() * 1e3)
            })
            .collect::<std::result::Result<_, _>>()?;
        frames.sort_by(f64::total_cmp);
        let frame_ms = frames[frames.len() / 2];
        if quality == Quality::Full {
            f.triangles = triangles;
            f.frame_ms = Some(frame_ms);
            f.fps = Some(1e3 / frame_ms);
            full = Some((gpu, skin));
        } else {
            f.light_triangles = triangles;
            f.light_frame_ms = Some(frame_ms);
            f.light_fps = Some(1e3 / frame_ms);
        }
    }
    let (mut gpu, skin) = full.context("the full-detail renderer")?;
    if let Some((handle, tissue)) = skin {
        let mechanics = clem_sim::SkinMechanics::shipped()?;
        let mut uploader = SkinUploader::new(&tissue.mesh);
        let mut moved = Vec::new();
        let mut deformer = Deformer::new(tissue.mesh.positions(), mechanics.finger.profile)?;
        let centre = (lo + hi) / 2.0;
        let caster = clem_geom::RayCaster::new(&tissue.mesh)?;
        let mut times = Vec::new();
        for k in 0..60 {
            let probe = centre + DVec3::new(10.0 * (f64::from(k) * 0.1).sin(), -500.0, 0.0);
            let Some(near) = caster.nearest_point(probe, 1e4) else {
                continue;
            };
            let t = Instant::now();
            moved.clear();
            moved.extend_from_slice(deformer.apply(near.point, near.point + DVec3::Y * 5.0));
            uploader.upload(&mut gpu, handle, deformer.positions(), &moved)?;
            times.push(t.elapsed().as_secs_f64() * 1e6);
        }
        times.sort_by(f64::total_cmp);
        f.deform_upload_us = times.get(times.len() / 2).copied();
    }
    let cost = clem_app::measure_frame_cost(
        scene,
        &clem_app::FrameCostOptions {
            frames: if quick { 30 } else { 120 },
            render_size: None,
            ..clem_app::FrameCostOptions::default()
        },
    )?;
    f.cpu_frame_us = Some(cost.cpu_total.p50_us);
    f.frame_cost = Some(cost.to_json());
    Ok(())
}

/// The example script the servo figures run.
const SERVO_SCRIPT: &str = include_str!("../../../examples/infraclavicular.toml");

fn bench_servo() -> Result<Vec<ServoFigures>> {
    let (scene, _) = crate::sim_cmd::load_scene(None)?;
    let script = clem_sim::Script::parse(SERVO_SCRIPT)?;
    let mut out = Vec::new();
    for load in [
        "frame loop (skin deformed at 60 Hz)",
        "frame loop + offscreen rendering",
    ] {
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let busy = load.contains("rendering").then(|| {
            let stop = std::sync::Arc::clone(&stop);
            let scene = scene.clone();
            std::thread::spawn(move || {
                // A frame thread that never sleeps: the phantom rendered offscreen at 1280×720
                // over and over (Mesa's llvmpipe rasterises on every core).
                let Ok(mut gpu) = clem_render::OffscreenRenderer::new() else {
                    return;
                };
                for t in &scene.tissues {
                    let m = clem_render::Material::opaque(t.colour).with_opacity(t.opacity);
                    if gpu.add_mesh(&t.mesh, m).is_err() {
                        return;
                    }
                }
                let Some((lo, hi)) = scene.bounds() else {
                    return;
                };
                let camera = clem_render::Camera::preset(
                    clem_render::ViewPreset::Front,
                    lo,
                    hi,
                    1280.0 / 720.0,
                );
                let desc = clem_render::FrameDesc::new(1280, 720, camera);
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    if gpu.render_timed(&desc).is_err() {
                        return;
                    }
                }
            })
        });
        let config = clem_sim::SessionConfig::shipped()?;
        let r = clem_sim::run_headless(
            &scene,
            &script,
            config,
            &clem_sim::HeadlessOptions::default(),
        );
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(b) = busy {
            let _ = b.join();
        }
        let r = r?;
        out.push(ServoFigures {
            load,
            outcome: r.metrics.outcome().name().to_owned(),
            ticks: r.servo.ticks,
            rate_hz: r.servo.rate_hz,
            period_error_p50_us: r.servo.period_error_p50_us,
            period_error_p99_us: r.servo.period_error_p99_us,
            period_error_max_us: r.servo.period_error_max_us,
            overruns: r.servo.overruns,
            compute_p50_us: r.servo.compute_p50_us,
            compute_p99_us: r.servo.compute_p99_us,
            deform_p50_us: r.deform_p50_us,
            realtime_priority: r.realtime_priority,
        });
    }
    Ok(out)
}

fn print_report(r: &Report) -> Result<()> {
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
    outln!()?;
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
    let f = &r.fit;
    outln!()?;
    outln!(
        "Fitting (Levenberg–Marquardt, several starts) to a noisy C-LEM profile of {} samples, r in 0..15 mm",
        f.samples_used
    )?;
    outln!(
        "  C-LEM (α, C1, C2)      {:>10.2} ms",
        f.clem_1000_samples_ms
    )?;
    outln!(
        "  continuum (λ, a)       {:>10.2} ms",
        f.continuum_1000_samples_ms
    )?;
    match (&f.torso, &f.torso_skipped) {
        (Some(torso), None) => {
            let c = f.torso_contact_mm.unwrap_or_default();
            outln!(
                "Scan pair to profile (radial, 0.5 mm, R = 15 mm) on {torso} ({} vertices), pressed {TORSO_PRESS_MM} mm at ({:.1}, {:.1}, {:.1})",
                f.torso_vertices.unwrap_or_default(),
                c[0],
                c[1],
                c[2]
            )?;
            let row = |label: &str, t: Option<f64>, used: Option<usize>| {
                outln!(
                    "  {label:<22} {:>10.2} ms   ({} measurements used)",
                    t.unwrap_or(f64::NAN),
                    used.unwrap_or_default()
                )
            };
            row(
                "pressed mesh",
                f.scan_profile_torso_mesh_ms,
                f.scan_mesh_measurements,
            )?;
            row(
                "pressed cloud (1 in 2)",
                f.scan_profile_torso_cloud_ms,
                f.scan_cloud_measurements,
            )?;
        }
        (_, reason) => outln!(
            "Scan pair to profile on the Torso: skipped: {}",
            reason.as_deref().unwrap_or("no Torso mesh")
        )?,
    }
    let m = &r.mesh;
    match (m.marching_cubes_ms, &m.skipped) {
        (Some(t), None) => {
            outln!()?;
            outln!(
                "Marching cubes, POPI thorax 512×512×141 at −300 HU ({} triangles; read {:.0} ms)",
                m.triangles.unwrap_or_default(),
                m.read_ms.unwrap_or(f64::NAN)
            )?;
            outln!(
                "  {} threads {t:>8.1} ms ({:.0} Mvoxel/s), 1 thread {:>8.1} ms",
                m.threads,
                m.megavoxels_per_s.unwrap_or(f64::NAN),
                m.marching_cubes_one_thread_ms.unwrap_or(f64::NAN)
            )?;
        }
        (_, reason) => outln!(
            "Marching cubes on POPI: skipped: {}",
            reason.as_deref().unwrap_or("unknown")
        )?,
    }
    outln!()?;
    outln!(
        "Servo at 1 kHz running the infraclavicular procedure on the built-in phantom (real-time priority: {})",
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
            s.rate_hz,
            s.period_error_p50_us,
            s.period_error_p99_us,
            s.period_error_max_us,
            s.overruns,
            s.compute_p50_us,
            s.compute_p99_us
        )?;
    }
    outln!()?;
    outln!(
        "Rendering at 1280×720 offscreen (opaque skin) at full detail (4× MSAA) and light (no MSAA, no back faces of opaque meshes, tissues under the skin decimated), and a moving contact's CPU work per frame"
    )?;
    for f in &r.render {
        match (f.frame_ms, &f.skipped) {
            (Some(ms), None) => outln!(
                "  {:<22} full {:>9} triangles {ms:>8.1} ms ({:.1} fps)  light {:>9} triangles {:>8.1} ms ({:.1} fps)  deform + upload {:>8.1} µs  trainer CPU per frame {:>8.1} µs  on {}",
                f.scene,
                f.triangles,
                f.fps.unwrap_or(f64::NAN),
                f.light_triangles,
                f.light_frame_ms.unwrap_or(f64::NAN),
                f.light_fps.unwrap_or(f64::NAN),
                f.deform_upload_us.unwrap_or(f64::NAN),
                f.cpu_frame_us.unwrap_or(f64::NAN),
                f.adapter
            )?,
            (_, reason) => outln!(
                "  {}: skipped: {}",
                f.scene,
                reason.as_deref().unwrap_or("unknown")
            )?,
        }
    }
    outln!()?;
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
    let p = &r.patient;
    outln!()?;
    outln!(
        "Patient generator (clem patient, no --scene), seeds 1-{}: median {:.0} ms, max {:.0} ms per patient, {} redraws",
        p.seeds,
        p.median_ms,
        p.max_ms,
        p.redraws
    )?;
    Ok(())
}
