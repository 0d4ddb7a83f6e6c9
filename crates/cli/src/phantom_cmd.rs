//! `clem phantom`: the built-in synthetic CT of the right upper chest, written as NIfTI.

use anyhow::{Context, Result};
use clap::{ArgGroup, Args};
use clem_anatomy::phantom::LABEL_NAMES;
use clem_anatomy::phantom::{PhantomOptions, thorax_phantom};
use clem_anatomy::{BUILTIN_SURFACE, phantom_scene};
use clem_io::write_scene;
use clem_io::{write_nifti_f32, write_nifti_u8};
use std::path::PathBuf;

/// Arguments of `clem phantom`.
#[derive(Debug, Args)]
#[command(group(ArgGroup::new("output").args(["out", "scene"]).multiple(true).required(true)))]
pub struct PhantomArgs {
    /// The CT (HU, FLOAT32) to write: `.nii` or `.nii.gz`.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Write the phantom's scene folder (the built-in default scene: every tissue from the
    /// ground-truth labels, and the landmarks) instead of, or as well as, the CT.
    #[arg(long, value_name = "DIR")]
    scene: Option<PathBuf>,
    /// Also write the ground-truth label map (UINT8): `.nii` or `.nii.gz`, with the names of
    /// its values beside it (NAME.txt, an ITK-SNAP label description file).
    #[arg(long)]
    labels: Option<PathBuf>,
    /// Voxel size (isotropic), mm: 0.4 to 5.
    #[arg(long, default_value_t = 1.0, value_parser = crate::parse::finite, allow_hyphen_values = true)]
    voxel: f64,
    /// Standard deviation of the image noise, HU (0 for none).
    #[arg(long, default_value_t = 10.0, value_parser = crate::parse::finite, allow_hyphen_values = true)]
    noise: f64,
    /// Blood without contrast (40 HU) instead of the venous phase (vein 160, artery 150 HU).
    #[arg(long)]
    no_contrast: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// Runs `clem phantom`.
pub fn run(args: &PhantomArgs) -> Result<()> {
    let options = PhantomOptions {
        voxel_mm: args.voxel,
        noise_hu: args.noise,
        contrast: !args.no_contrast,
        ..PhantomOptions::default()
    };
    for (flag, path) in [("--out", &args.out), ("--labels", &args.labels)] {
        if let Some(path) = path {
            crate::paths::output_file(path, flag, &["nii", "nii.gz"])?;
        }
    }
    let phantom = thorax_phantom(&options).context("cannot build the phantom")?;
    if let Some(out) = &args.out {
        write_nifti_f32(out, &phantom.ct)?;
    }
    if let Some(dir) = &args.scene {
        let scene =
            phantom_scene(&phantom, &BUILTIN_SURFACE).context("cannot build the phantom scene")?;
        write_scene(&scene, dir)?;
    }
    if let Some(labels) = &args.labels {
        write_nifti_u8(labels, &phantom.labels)?;
        // The names of its values beside it (ITK-SNAP label description file), coloured by
        // the tissue role the name implies.
        let entries: Vec<clem_io::LabelEntry> = LABEL_NAMES
            .iter()
            .map(|&(value, name)| clem_io::LabelEntry {
                value: i64::from(value),
                name: name.to_owned(),
                rgb: clem_scene::TissueRole::from_structure_name(name).map_or([0, 0, 0], |r| {
                    r.default_colour().map(|c| (c * 255.0).round() as u8)
                }),
            })
            .collect();
        clem_io::write_itksnap_labels(&clem_io::label_table_beside(labels), &entries)?;
    }
    let ct = &phantom.ct;
    if args.json {
        let landmarks: serde_json::Map<String, serde_json::Value> = phantom
            .landmarks
            .iter()
            .map(|(n, p)| (n.clone(), serde_json::json!([p.x, p.y, p.z])))
            .collect();
        let labels: serde_json::Map<String, serde_json::Value> = LABEL_NAMES
            .iter()
            .map(|(v, n)| ((*n).to_owned(), serde_json::json!(v)))
            .collect();
        outln!(
            "{}",
            serde_json::json!({
                "dims": ct.dims(),
                "spacing_mm": ct.spacing_mm(),
                "origin_mm": ct.origin_mm().to_array(),
                "frame": "LPS",
                "contrast": options.contrast,
                "out": args.out.as_ref().map(|p| p.display().to_string()),
                "scene": args.scene.as_ref().map(|p| p.display().to_string()),
                "labels": args.labels.as_ref().map(|p| p.display().to_string()),
                "label_values": labels,
                "landmarks": landmarks,
            })
        )?;
    } else {
        let [nx, ny, nz] = ct.dims();
        let written: Vec<String> = [&args.out, &args.scene]
            .into_iter()
            .flatten()
            .map(|p| p.display().to_string())
            .collect();
        outln!(
            "wrote {} ({nx}×{ny}×{nz} voxels of {} mm, LPS){}",
            written.join(" and "),
            options.voxel_mm,
            args.labels
                .as_ref()
                .map(|p| format!(" and labels {}", p.display()))
                .unwrap_or_default()
        )?;
        for (name, p) in &phantom.landmarks {
            outln!("  {name:15} ({:.1}, {:.1}, {:.1}) mm", p.x, p.y, p.z)?;
        }
    }
    Ok(())
}
