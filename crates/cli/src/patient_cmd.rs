//! `clem patient`: a generated patient (clem-anatomy's patient generator): its landmarks and
//! its anatomy measured on the generated geometry, and with `--scene DIR` its scene folder.
//! Also the scene folder behind `--patient SEED` of `clem sim` and `clem render`.

use anyhow::{Context, Result};
use clap::Args;
use clem_anatomy::patient::{Patient, PatientOptions, Side, generate_patient};
use clem_anatomy::{BUILTIN_SURFACE, PATIENT_VOXEL_MM, patient_scene};
use clem_app::scene_cache::{default_cache_root, patient_scene_cached, patient_scene_dir};
use clem_io::write_scene;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The end of `clem patient --help`.
pub const HELP: &str = "\
Examples:
  # Patient 7's landmarks and measured anatomy as JSON
  clem patient --seed 7 --json
  # A heavy left-sided patient's scene folder, then the trainer on it
  clem patient --seed 7 --bmi 35 --side left --scene patient-7
  # Then: clem sim --scene patient-7 (or clem sim --patient 7, built and cached)";

/// Arguments of `clem patient`.
#[derive(Debug, Args)]
pub struct PatientArgs {
    /// The seed: the same seed (with the same --bmi and --side) gives the same patient.
    #[arg(long)]
    seed: u64,
    /// Body mass index, kg/m² (17–45); drawn from the population when left out.
    #[arg(long, value_parser = crate::parse::finite, allow_hyphen_values = true)]
    bmi: Option<f64>,
    /// The procedure side: right or left.
    #[arg(long, default_value = "right", value_parser = parse_side)]
    side: Side,
    /// Write the patient's scene folder here (meshed at 1 mm; takes a few seconds).
    #[arg(long, value_name = "DIR")]
    scene: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

fn parse_side(text: &str) -> Result<Side, String> {
    Side::parse(text).map_err(|e| e.to_string())
}

/// Runs `clem patient`.
pub fn run(args: &PatientArgs) -> Result<()> {
    let options = PatientOptions {
        seed: args.seed,
        bmi: args.bmi,
        side: args.side,
    };
    let t = Instant::now();
    let patient = generate_patient(&options)
        .with_context(|| format!("cannot generate patient {}", args.seed))?;
    let generate_s = t.elapsed().as_secs_f64();
    if let Some(dir) = &args.scene {
        let scene = patient_scene(&patient, PATIENT_VOXEL_MM, &BUILTIN_SURFACE)?;
        write_scene(&scene, dir)?;
    }
    let m = &patient.measurements;
    if args.json {
        let landmarks: serde_json::Map<String, serde_json::Value> = patient
            .landmarks
            .iter()
            .map(|(n, p)| (n.clone(), serde_json::json!(p.to_array())))
            .collect();
        outln!(
            "{}",
            serde_json::json!({
                "seed": args.seed,
                "bmi": patient.params.bmi,
                "side": args.side.name(),
                "landmarks": landmarks,
                "measurements": {
                    "vein_depth_mm": m.vein_depth_mm,
                    "vein_diameter_mm": m.vein_diameter_mm,
                    "vein_pleura_mm": m.vein_pleura_mm,
                    "artery_vein_gap_mm": m.artery_vein_gap_mm,
                    "fat_thickness_mm": m.fat_thickness_mm,
                },
                "redraws": patient.redraws,
                "scene": args.scene.as_ref().map(|d| d.display().to_string()),
                "generate_s": generate_s,
            })
        )?;
    } else {
        outln!(
            "patient {} ({} side, BMI {:.1}) in {generate_s:.2} s: vein {:.1} mm deep, {:.1} mm across, {:.1} mm from the lung; artery {:.1} mm from the vein; fat {:.1} mm",
            args.seed,
            args.side.name(),
            patient.params.bmi,
            m.vein_depth_mm,
            m.vein_diameter_mm,
            m.vein_pleura_mm,
            m.artery_vein_gap_mm,
            m.fat_thickness_mm
        )?;
        for (n, p) in &patient.landmarks {
            outln!("  landmark {n} = ({:.1}, {:.1}, {:.1}) mm", p.x, p.y, p.z)?;
        }
        if let Some(dir) = &args.scene {
            outln!("  wrote {}", dir.display())?;
        }
    }
    Ok(())
}

/// The scene folder a command reads: `--scene DIR` as given, or for `--patient SEED` the
/// patient's (right side, BMI drawn) cached scene folder, built there first when needed;
/// `None` for the built-in phantom.
pub fn scene_dir(scene: Option<&Path>, patient: Option<u64>) -> Result<Option<PathBuf>> {
    match (scene, patient) {
        (Some(dir), _) => Ok(Some(dir.to_path_buf())),
        (None, Some(seed)) => {
            let root = default_cache_root().unwrap_or_else(|| std::env::temp_dir().join("clem"));
            let options = PatientOptions {
                seed,
                ..PatientOptions::default()
            };
            let (patient, _, _): (Patient, _, _) = patient_scene_cached(&options, Some(&root))
                .with_context(|| format!("cannot build patient {seed}'s scene"))?;
            let dir = patient_scene_dir(&root, &patient);
            anyhow::ensure!(
                dir.join(clem_scene::SCENE_FILE).is_file(),
                "cannot write patient {seed}'s scene to {}",
                dir.display()
            );
            Ok(Some(dir))
        }
        (None, None) => Ok(None),
    }
}
