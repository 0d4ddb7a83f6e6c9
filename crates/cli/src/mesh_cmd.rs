//! `clem mesh`: an isosurface of a CT (DICOM series folder or NIfTI file) as a mesh file, or
//! with `--scene DIR` a whole scene (skin, bone, lung and label-mask tissues; with
//! `--vessels auto` the subclavian vessels placed from the CT's bone and lung, see
//! [`clem_anatomy::ct_vessels`]).

use crate::sanity;
use anyhow::{Context, Result};
use clap::{ArgGroup, Args, ValueEnum};
use clem_anatomy::ct_vessels::{CtVessels, ct_vessels};
use clem_anatomy::patient::Side;
use clem_anatomy::{
    LabelMap, SceneOptions, SurfaceOptions, TAUBIN_LAMBDA, TAUBIN_MU, body_mask, marching_cubes,
    scene_from_ct, taubin_smooth,
};
use clem_geom::Volume;
use clem_io::write_scene;
use clem_io::{MeshFormat, read_dicom_series, read_nifti, write_mesh};
use clem_scene::TissueRole;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Arguments of `clem mesh`.
#[derive(Debug, Args)]
#[command(group(ArgGroup::new("output").args(["out", "scene"]).required(true)))]
pub struct MeshArgs {
    /// The CT: a folder of DICOM files, or a NIfTI file (.nii, .nii.gz).
    #[arg(long)]
    ct: PathBuf,
    /// The DICOM series to read when the folder holds several (SeriesInstanceUID).
    #[arg(long)]
    series: Option<String>,
    /// The iso-value, HU (e.g. -300 for the skin against air, +200 for bone). With --scene:
    /// the skin level (default -300).
    #[arg(long, allow_hyphen_values = true, value_parser = crate::parse::finite)]
    iso: Option<f64>,
    /// Only the skin: the outer surface of the body (the largest component above --iso, with
    /// the air it encloses filled), instead of every surface at --iso.
    #[arg(long)]
    skin: bool,
    /// Taubin smoothing iterations applied to the surface (0: none).
    #[arg(long, default_value_t = 0)]
    smooth: usize,
    /// The mesh to write (OBJ, PLY, STL by extension), in patient LPS mm.
    #[arg(long, conflicts_with = "scene", value_name = "FILE")]
    out: Option<PathBuf>,
    /// Write a scene folder instead: skin, bone, lung, one tissue per label mask, and
    /// scene.toml with the landmarks found.
    #[arg(long, value_name = "DIR")]
    scene: Option<PathBuf>,
    /// Label masks or multi-label maps (NIfTI) for the scene, one tissue per label, as FILE
    /// or FILE:ROLE (skin, fat, muscle, bone, vein, artery, lung); without a role it is
    /// guessed from the file name (TotalSegmentator names work). A label table beside a map
    /// (NAME.txt for NAME.nii.gz: an ITK-SNAP label description file or a 3D Slicer colour
    /// table, as `clem phantom --labels` writes) names its values, and the roles follow.
    #[arg(long, num_args = 1.., requires = "scene")]
    labels: Vec<String>,
    /// A landmark for the scene, NAME=X,Y,Z in mm (e.g. insertion_site=-60,5,-30).
    #[arg(long, requires = "scene", allow_hyphen_values = true)]
    landmark: Vec<String>,
    /// Place the subclavian vein and artery for a CT that does not show them (no contrast, no
    /// masks): `auto` finds the clavicle, the first rib, the manubrium and the lung apex in
    /// the CT's bone and lung, routes the vessels between them clear of bone and lung, and
    /// places every landmark (docs/vessels-auto.md).
    #[arg(long, value_enum, requires = "scene")]
    vessels: Option<Vessels>,
    /// The procedure side for --vessels: right or left.
    #[arg(long, requires = "vessels", value_parser = parse_side)]
    side: Option<Side>,
    /// Decimate each scene tissue to at most this many triangles (meshopt).
    #[arg(long, default_value_t = 400_000, requires = "scene")]
    max_triangles: usize,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// How the vessels of a scene are placed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Vessels {
    /// From the CT's bone and lung by the generator's anatomical rules.
    Auto,
}

fn parse_side(text: &str) -> Result<Side, String> {
    Side::parse(text).map_err(|e| e.to_string())
}

/// A CT and what reading it said.
pub struct LoadedCt {
    /// HU in the patient frame (LPS, mm).
    pub volume: Volume<f32>,
    /// Warnings from the reader (resampling, skipped files).
    pub warnings: Vec<String>,
}

/// Reads a DICOM series folder or a NIfTI file (`.nii`, `.nii.gz`); any other file is refused
/// naming what is read (a single `.dcm` file: its folder is the series).
pub fn load_ct(path: &Path, series: Option<&str>) -> Result<LoadedCt> {
    if path.is_dir() {
        let ct = read_dicom_series(path, series)?;
        return Ok(LoadedCt {
            volume: ct.volume,
            warnings: ct.warnings,
        });
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    if name.ends_with(".nii") || name.ends_with(".nii.gz") {
        return Ok(LoadedCt {
            volume: read_nifti(path)?,
            warnings: Vec::new(),
        });
    }
    if name.ends_with(".dcm") {
        let folder = path
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        anyhow::bail!(
            "--ct {}: is one DICOM file; clem reads a DICOM series from its folder: give --ct {}",
            path.display(),
            folder.display()
        );
    }
    anyhow::bail!(
        "--ct {}: not a format clem reads; give a NIfTI file (.nii, .nii.gz) or a folder of \
         DICOM files (one series)",
        path.display()
    )
}

/// Runs `clem mesh`.
pub fn run(args: &MeshArgs) -> Result<()> {
    match (&args.scene, &args.out) {
        (Some(dir), _) => run_scene(args, dir),
        (None, Some(out)) => run_surface(args, out),
        (None, None) => anyhow::bail!("give --out FILE (one surface) or --scene DIR"),
    }
}

/// A spinner that shows the step in progress.
fn spinner() -> ProgressBar {
    let spinner = ProgressBar::new_spinner();
    spinner.set_style(
        ProgressStyle::with_template("{spinner} {msg} [{elapsed}]")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    spinner.enable_steady_tick(Duration::from_millis(120));
    spinner
}

/// Parses `FILE` or `FILE:ROLE`.
fn label_arg(text: &str) -> Result<(PathBuf, Option<TissueRole>)> {
    if let Some((file, role)) = text.rsplit_once(':')
        && let Some(role) = TissueRole::ALL.into_iter().find(|r| r.name() == role)
    {
        return Ok((PathBuf::from(file), Some(role)));
    }
    Ok((PathBuf::from(text), None))
}

/// The structure name of a mask file: its name without `.nii` / `.nii.gz`.
fn stem(path: &Path) -> String {
    let name = path
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    name.trim_end_matches(".gz")
        .trim_end_matches(".nii")
        .to_owned()
}

fn run_scene(args: &MeshArgs, dir: &Path) -> Result<()> {
    let landmarks = given_landmarks(args)?;
    let spinner = spinner();
    spinner.set_message(format!("reading {}", args.ct.display()));
    let t = Instant::now();
    let ct = load_ct(&args.ct, args.series.as_deref())?;
    let values = sanity::CtValues::of(&ct.volume);
    if !values.looks_like_hu() {
        spinner.finish_and_clear();
        anyhow::bail!(
            "{} (a scene's skin, bone and lung are found by their HU)",
            values.not_hu(&format!("--ct {}", args.ct.display()))
        );
    }
    let labels = read_labels(args, &spinner)?;
    let read_s = t.elapsed().as_secs_f64();
    let mut options = SceneOptions {
        skin_hu: args.iso.unwrap_or(-300.0),
        surface: SurfaceOptions {
            smooth_iterations: if args.smooth > 0 { args.smooth } else { 10 },
            target_triangles: Some(args.max_triangles),
        },
        landmarks,
        ..SceneOptions::default()
    };
    let t = Instant::now();
    let vessels = match args.vessels {
        Some(Vessels::Auto) => match place_vessels(args, &ct.volume, &mut options, &spinner) {
            Ok(found) => Some(found),
            Err(e) => {
                spinner.finish_and_clear();
                return Err(e);
            }
        },
        None => None,
    };
    let vessels_s = t.elapsed().as_secs_f64();
    let name = stem(&args.ct);
    let t = Instant::now();
    let (mut scene, report) = scene_from_ct(&name, &ct.volume, &labels, &options, &mut |step| {
        spinner.set_message(step.to_owned());
    })
    .with_context(|| format!("cannot build a scene from {}", args.ct.display()))?;
    if let Some(v) = &vessels {
        spinner.set_message("meshing the vessels".to_owned());
        scene.tissues.extend(v.tissues(&options.surface)?);
    }
    let build_s = t.elapsed().as_secs_f64();
    spinner.set_message("checking the landmarks given".to_owned());
    check_landmarks(&scene, &args.landmark)?;
    spinner.set_message(format!("writing {}", dir.display()));
    write_scene(&scene, dir)?;
    spinner.finish_and_clear();
    for w in &ct.warnings {
        eprintln!("warning: {w}");
    }
    let built = BuiltScene {
        dir,
        scene: &scene,
        report: &report,
        dims: ct.volume.dims(),
        vessels: vessels.as_ref(),
        times_s: [read_s, vessels_s, build_s],
    };
    print_scene(args, &built)
}

/// The `--landmark NAME=X,Y,Z` arguments.
fn given_landmarks(args: &MeshArgs) -> Result<Vec<(String, clem_geom::DVec3)>> {
    let mut landmarks = Vec::new();
    for text in &args.landmark {
        let (name, point) = text
            .split_once('=')
            .ok_or_else(|| anyhow::anyhow!("--landmark '{text}': expected NAME=X,Y,Z"))?;
        let p = crate::parse::vec3(point).map_err(|e| anyhow::anyhow!("--landmark {name}: {e}"))?;
        landmarks.push((name.trim().to_owned(), p));
    }
    Ok(landmarks)
}

/// The `--labels FILE[:ROLE]` masks, each with the label table beside it when there is one.
fn read_labels(args: &MeshArgs, spinner: &ProgressBar) -> Result<Vec<LabelMap>> {
    let mut labels = Vec::new();
    for text in &args.labels {
        let (file, role) = label_arg(text)?;
        spinner.set_message(format!("reading {}", file.display()));
        let table = clem_io::label_table_beside(&file);
        let names = if table.is_file() {
            clem_io::read_label_table(&table)?
        } else {
            Default::default()
        };
        labels.push(LabelMap {
            name: stem(&file),
            role,
            values: read_nifti(&file)?,
            names,
        });
    }
    Ok(labels)
}

/// `--vessels auto`: the subclavian vessels placed in the CT's own bone and lung; the
/// landmarks found fill those the caller did not give.
fn place_vessels(
    args: &MeshArgs,
    ct: &Volume<f32>,
    options: &mut SceneOptions,
    spinner: &ProgressBar,
) -> Result<CtVessels> {
    let side = args.side.unwrap_or_default();
    let found = ct_vessels(ct, options, side, &mut |step| {
        spinner.set_message(step.to_owned());
    })
    .map_err(|e| {
        anyhow::anyhow!(
            "--ct {} --vessels auto ({} side): {e}",
            args.ct.display(),
            side.name()
        )
    })?;
    for (n, p) in &found.landmarks {
        if !options.landmarks.iter().any(|(m, _)| m == n) {
            options.landmarks.push((n.clone(), *p));
        }
    }
    Ok(found)
}

/// A scene `clem mesh --scene` has written, with what to report of it.
struct BuiltScene<'a> {
    dir: &'a Path,
    scene: &'a clem_scene::Scene,
    report: &'a clem_anatomy::SceneReport,
    dims: [usize; 3],
    vessels: Option<&'a CtVessels>,
    /// Reading the CT, placing the vessels, building the scene, s.
    times_s: [f64; 3],
}

/// Prints what was written: JSON with `--json`, else a table.
fn print_scene(args: &MeshArgs, b: &BuiltScene) -> Result<()> {
    let (dir, scene, report, vessels) = (b.dir, b.scene, b.report, b.vessels);
    let [read_s, vessels_s, build_s] = b.times_s;
    // The standard landmarks the data did not define and the user did not give.
    let notes: Vec<String> = report
        .notes
        .iter()
        .cloned()
        .chain(
            clem_scene::landmark::ALL
                .iter()
                .filter(|n| scene.landmark(n).is_none())
                .map(|n| format!("landmark {n} not placed (give it with --landmark)")),
        )
        .collect();
    if args.json {
        let tissues: Vec<serde_json::Value> = scene
            .tissues
            .iter()
            .map(|t| {
                serde_json::json!({
                    "name": t.name,
                    "role": t.role.name(),
                    "vertices": t.mesh.vertex_count(),
                    "faces": t.mesh.triangle_count(),
                    "area_mm2": t.mesh.area_mm2(),
                    "components": t.mesh.component_count(),
                })
            })
            .collect();
        let marks: serde_json::Map<String, serde_json::Value> = scene
            .landmarks
            .iter()
            .map(|(n, p)| (n.clone(), serde_json::json!(p.to_array())))
            .collect();
        outln!(
            "{}",
            serde_json::json!({
                "scene": dir.display().to_string(),
                "dims": b.dims,
                "tissues": tissues,
                "landmarks": marks,
                "bone_components": report.bone_components,
                "lung_components": report.lung_components,
                "notes": notes,
                "vessels": vessels.map(vessels_json),
                "read_s": read_s,
                "vessels_s": vessels_s,
                "build_s": build_s,
            })
        )?;
    } else {
        outln!(
            "scene {} from {} in {build_s:.1} s:",
            dir.display(),
            args.ct.display()
        )?;
        for t in &scene.tissues {
            outln!(
                "  {:<28} {:<7} {:>8} triangles, {:>3} pieces",
                t.name,
                t.role.name(),
                t.mesh.triangle_count(),
                t.mesh.component_count()
            )?;
        }
        for (n, p) in &scene.landmarks {
            outln!("  landmark {n} = ({:.1}, {:.1}, {:.1}) mm", p.x, p.y, p.z)?;
        }
        for n in notes {
            outln!("  note: {n}")?;
        }
        if let Some(v) = vessels {
            print_vessels(v, vessels_s)?;
        }
    }
    Ok(())
}

/// `(x, y, z)` in mm with one decimal.
fn mm(p: clem_geom::DVec3) -> String {
    format!("({:.1}, {:.1}, {:.1})", p.x, p.y, p.z)
}

/// What `--vessels auto` found and how the vessels lie, for a reader.
fn print_vessels(v: &CtVessels, seconds: f64) -> Result<()> {
    let f = &v.found;
    let c = &v.clearances;
    let (first, last) = (f.clavicle.first(), f.clavicle.last());
    outln!(
        "  vessels ({} side) placed in {seconds:.1} s:",
        v.side.name()
    )?;
    outln!("    midline x = {:.1} mm", f.midline_x_mm)?;
    outln!("    manubrium top {} mm", mm(f.manubrium_top))?;
    if let (Some(a), Some(b)) = (first, last) {
        outln!(
            "    clavicle {} to {} mm, {:.0} mm tracked{}",
            mm(*a),
            mm(*b),
            f.clavicle_length_mm(),
            if f.clavicle_cut {
                " (its lateral end leaves the scan)"
            } else {
                ""
            }
        )?;
    }
    if let (Some(a), Some(b)) = (f.first_rib.first(), f.first_rib.last()) {
        outln!("    first rib {} to {} mm", mm(*a), mm(*b))?;
    }
    outln!("    lung apex {} mm", mm(f.lung_apex))?;
    for (name, tube) in [("vein", &v.vein), ("artery", &v.artery)] {
        if let (Some(a), Some(b)) = (tube.first(), tube.last()) {
            outln!(
                "    {name} {} to {} mm, {:.1} mm across",
                mm(a.0),
                mm(b.0),
                2.0 * a.1
            )?;
        }
    }
    outln!(
        "    clear of bone by {:.1} mm (vein) and {:.1} mm (artery), of lung by {:.1} and {:.1} mm \
         (to voxel centres); artery-vein gap {:.1} mm; the needle meets the vein {:.1} mm from \
         the insertion site",
        c.vein_bone_mm,
        c.artery_bone_mm,
        c.vein_lung_mm,
        c.artery_lung_mm,
        c.artery_vein_gap_mm,
        c.needle_to_vein_mm
    )?;
    Ok(())
}

/// What `--vessels auto` found, as JSON (mm).
fn vessels_json(v: &CtVessels) -> serde_json::Value {
    let f = &v.found;
    let c = &v.clearances;
    let points =
        |ps: &[clem_geom::DVec3]| -> Vec<[f64; 3]> { ps.iter().map(|p| p.to_array()).collect() };
    let axis = |t: &[(clem_geom::DVec3, f64)]| -> Vec<[f64; 3]> {
        t.iter().map(|k| k.0.to_array()).collect()
    };
    serde_json::json!({
        "side": v.side.name(),
        "midline_x_mm": f.midline_x_mm,
        "manubrium_top": f.manubrium_top.to_array(),
        "clavicle": points(&f.clavicle),
        "clavicle_length_mm": f.clavicle_length_mm(),
        "clavicle_cut": f.clavicle_cut,
        "first_rib": points(&f.first_rib),
        "lung_apex": f.lung_apex.to_array(),
        "vein_axis": axis(&v.vein),
        "vein_diameter_mm": v.vein.first().map(|k| 2.0 * k.1),
        "artery_axis": axis(&v.artery),
        "artery_diameter_mm": v.artery.first().map(|k| 2.0 * k.1),
        "clearance_mm": {
            "vein_bone": c.vein_bone_mm,
            "vein_lung": c.vein_lung_mm,
            "artery_bone": c.artery_bone_mm,
            "artery_lung": c.artery_lung_mm,
            "artery_vein_gap": c.artery_vein_gap_mm,
        },
        "needle_to_vein_mm": c.needle_to_vein_mm,
    })
}

/// The landmarks that lie on the skin (the rest lie inside the body).
const SKIN_LANDMARKS: [&str; 3] = [
    clem_scene::landmark::INSERTION_SITE,
    clem_scene::landmark::STERNAL_NOTCH,
    clem_scene::landmark::CLAVICLE_POINT,
];

/// Refuses a `--landmark` on the skin farther than [`sanity::MAX_OFF_SURFACE_MM`] from the
/// scene's skin, and any other outside the scene's bounds.
fn check_landmarks(scene: &clem_scene::Scene, given: &[String]) -> Result<()> {
    if given.is_empty() {
        return Ok(());
    }
    let skin = scene.skin()?;
    let caster = clem_geom::RayCaster::new(&skin.mesh)?;
    let bounds = scene.bounds();
    for text in given {
        let name = text
            .split_once('=')
            .map_or(text.as_str(), |(n, _)| n.trim());
        let Some(p) = scene.landmark(name) else {
            continue;
        };
        let what = format!("--landmark {text}");
        if SKIN_LANDMARKS.contains(&name) {
            sanity::on_surface(&caster, p, &what, "the scene's skin")?;
        } else if let Some((lo, hi)) = bounds
            && (p.cmplt(lo).any() || p.cmpgt(hi).any())
        {
            anyhow::bail!(
                "{what} lies outside the scene ({:.0}..{:.0}, {:.0}..{:.0}, {:.0}..{:.0} mm): is \
                 it in another frame?",
                lo.x,
                hi.x,
                lo.y,
                hi.y,
                lo.z,
                hi.z
            );
        }
    }
    Ok(())
}

fn run_surface(args: &MeshArgs, out: &Path) -> Result<()> {
    let Some(iso) = args.iso else {
        anyhow::bail!("--iso HU is needed for one surface (e.g. --iso -300 for the skin)");
    };
    crate::paths::output_file(out, "--out", &crate::paths::MESH_EXTENSIONS)?;
    let format = MeshFormat::from_path(out)?;
    let spinner = spinner();
    spinner.set_message(format!("reading {}", args.ct.display()));
    let t = Instant::now();
    let ct = load_ct(&args.ct, args.series.as_deref())?;
    let read_s = t.elapsed().as_secs_f64();
    let values = sanity::CtValues::of(&ct.volume);
    let label = format!("--ct {}", args.ct.display());
    if !(values.min..=values.max).contains(&iso) {
        spinner.finish_and_clear();
        let cause = if values.looks_like_hu() {
            String::new()
        } else {
            format!("; {}", values.not_hu(&label))
        };
        anyhow::bail!(
            "--iso {iso} is outside the values of {} ({:.0}..{:.0}), so there is no surface{cause}",
            args.ct.display(),
            values.min,
            values.max
        );
    }
    if !values.looks_like_hu() {
        spinner.suspend(|| {
            eprintln!(
                "warning: {} (--iso {iso} is taken in the volume's own units)",
                values.not_hu(&label)
            );
        });
    }
    spinner.set_message(format!("marching cubes at {iso} HU"));
    let t = Instant::now();
    let context = || format!("{} at {iso} HU", args.ct.display());
    let mut mesh = if args.skin {
        spinner.set_message("body mask (largest component, enclosed air filled)");
        let mask = body_mask(&ct.volume, iso);
        let mut levels = mask.filled_like(0.0f32);
        for (l, &m) in levels.data_mut().iter_mut().zip(mask.data()) {
            *l = if m { 1.0 } else { 0.0 };
        }
        marching_cubes(&levels, 0.5).with_context(context)?
    } else {
        marching_cubes(&ct.volume, iso).with_context(context)?
    };
    if args.smooth > 0 {
        spinner.set_message(format!("Taubin smoothing, {} iterations", args.smooth));
        mesh = taubin_smooth(&mesh, args.smooth, TAUBIN_LAMBDA, TAUBIN_MU)?;
    }
    let surface_s = t.elapsed().as_secs_f64();
    spinner.set_message(format!("writing {}", out.display()));
    write_mesh(out, &mesh, format)?;
    spinner.finish_and_clear();
    for w in &ct.warnings {
        eprintln!("warning: {w}");
    }
    let dims = ct.volume.dims();
    let components = mesh.component_count();
    if args.json {
        outln!(
            "{}",
            serde_json::json!({
                "dims": dims,
                "spacing_mm": ct.volume.spacing_mm(),
                "vertices": mesh.vertex_count(),
                "faces": mesh.triangle_count(),
                "area_mm2": mesh.area_mm2(),
                "components": components,
                "read_s": read_s,
                "surface_s": surface_s,
                "warnings": ct.warnings,
                "out": out.display().to_string(),
            })
        )?;
    } else {
        outln!(
            "{} × {} × {} voxels read in {read_s:.2} s; {} vertices, {} triangles, {:.0} mm², {components} pieces in {surface_s:.3} s; wrote {}",
            dims[0],
            dims[1],
            dims[2],
            mesh.vertex_count(),
            mesh.triangle_count(),
            mesh.area_mm2(),
            out.display()
        )?;
    }
    Ok(())
}
