//! `clem mesh`: an isosurface of a CT (DICOM series folder or NIfTI file) as a mesh file.

use anyhow::{Context, Result};
use clap::Args;
use clem_anatomy::{TAUBIN_LAMBDA, TAUBIN_MU, body_mask, marching_cubes, taubin_smooth};
use clem_geom::Volume;
use clem_io::{MeshFormat, read_dicom_series, read_nifti, write_mesh};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Arguments of `clem mesh`.
#[derive(Debug, Args)]
pub struct MeshArgs {
    /// The CT: a folder of DICOM files, or a NIfTI file (.nii, .nii.gz).
    #[arg(long)]
    ct: PathBuf,
    /// The DICOM series to read when the folder holds several (SeriesInstanceUID).
    #[arg(long)]
    series: Option<String>,
    /// The iso-value, HU (e.g. −300 for the skin against air, +200 for bone).
    #[arg(long, allow_hyphen_values = true, value_parser = crate::parse::finite)]
    iso: f64,
    /// Only the skin: the outer surface of the body (the largest component above --iso, with
    /// the air it encloses filled), instead of every surface at --iso.
    #[arg(long)]
    skin: bool,
    /// Taubin smoothing iterations applied to the surface (0: none).
    #[arg(long, default_value_t = 0)]
    smooth: usize,
    /// The mesh to write (OBJ, PLY, STL by extension), in patient LPS mm.
    #[arg(long)]
    out: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// A CT and what reading it said.
pub struct LoadedCt {
    /// HU in the patient frame (LPS, mm).
    pub volume: Volume<f32>,
    /// Warnings from the reader (resampling, skipped files).
    pub warnings: Vec<String>,
}

/// Reads a DICOM series folder or a NIfTI file.
pub fn load_ct(path: &Path, series: Option<&str>) -> Result<LoadedCt> {
    if path.is_dir() {
        let ct = read_dicom_series(path, series)?;
        Ok(LoadedCt {
            volume: ct.volume,
            warnings: ct.warnings,
        })
    } else {
        Ok(LoadedCt {
            volume: read_nifti(path)?,
            warnings: Vec::new(),
        })
    }
}

/// Runs `clem mesh`.
pub fn run(args: &MeshArgs) -> Result<()> {
    let format = MeshFormat::from_path(&args.out)?;
    let spinner = ProgressBar::new_spinner();
    spinner.set_style(
        ProgressStyle::with_template("{spinner} {msg} [{elapsed}]")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    spinner.enable_steady_tick(Duration::from_millis(120));
    spinner.set_message(format!("reading {}", args.ct.display()));
    let t = Instant::now();
    let ct = load_ct(&args.ct, args.series.as_deref())?;
    let read_s = t.elapsed().as_secs_f64();
    spinner.set_message(format!("marching cubes at {} HU", args.iso));
    let t = Instant::now();
    let context = || format!("{} at {} HU", args.ct.display(), args.iso);
    let mut mesh = if args.skin {
        spinner.set_message("body mask (largest component, enclosed air filled)");
        let mask = body_mask(&ct.volume, args.iso);
        let mut levels = mask.filled_like(0.0f32);
        for (l, &m) in levels.data_mut().iter_mut().zip(mask.data()) {
            *l = if m { 1.0 } else { 0.0 };
        }
        marching_cubes(&levels, 0.5).with_context(context)?
    } else {
        marching_cubes(&ct.volume, args.iso).with_context(context)?
    };
    if args.smooth > 0 {
        spinner.set_message(format!("Taubin smoothing, {} iterations", args.smooth));
        mesh = taubin_smooth(&mesh, args.smooth, TAUBIN_LAMBDA, TAUBIN_MU)?;
    }
    let surface_s = t.elapsed().as_secs_f64();
    spinner.set_message(format!("writing {}", args.out.display()));
    write_mesh(&args.out, &mesh, format)?;
    spinner.finish_and_clear();
    for w in &ct.warnings {
        eprintln!("warning: {w}");
    }
    let dims = ct.volume.dims();
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "dims": dims,
                "spacing_mm": ct.volume.spacing_mm(),
                "vertices": mesh.vertex_count(),
                "faces": mesh.triangle_count(),
                "area_mm2": mesh.area_mm2(),
                "read_s": read_s,
                "surface_s": surface_s,
                "warnings": ct.warnings,
                "out": args.out.display().to_string(),
            })
        );
    } else {
        println!(
            "{} × {} × {} voxels read in {read_s:.2} s; {} vertices, {} triangles, {:.0} mm² in {surface_s:.3} s; wrote {}",
            dims[0],
            dims[1],
            dims[2],
            mesh.vertex_count(),
            mesh.triangle_count(),
            mesh.area_mm2(),
            args.out.display()
        );
    }
    Ok(())
}
