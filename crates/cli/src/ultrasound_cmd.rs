//! `clem ultrasound`: a simulated B-mode frame of a scene (the built-in phantom by default)
//! from a probe on the skin, pressed and with a needle, as PNG (and JSON).

use anyhow::{Context, Result, bail};
use clap::Args;
use clem_geom::DVec3;
use clem_scene::Scene;
use clem_ultrasound::{
    Frame, FrameRequest, Imaging, NeedleState, ProbePlane, ProbePose, UltrasoundScene, VeinWall,
};
use std::path::PathBuf;

/// The examples at the end of `clem ultrasound --help`.
pub const HELP: &str = "\
Examples:
  # The short-axis view at the insertion site of the built-in phantom
  clem ultrasound --probe insertion_site --out us-short.png
  # The probe pressed 8 mm: the vein collapses, the artery holds (areas in the JSON)
  clem ultrasound --probe -63.5,4.7,-10.2 --press-mm 8 --width-mm 50 --depth-mm 60 --out us-press.png --json
  # A needle from the insertion site towards the vein, imaged in its plane: the wall tents
  clem ultrasound --probe -47.3,4.9,-16.4 --plane needle --needle insertion_site:vein_target:38 --out us-needle.png --json";

/// Arguments of `clem ultrasound`.
#[derive(Debug, Args)]
pub struct UltrasoundArgs {
    /// The scene folder; without it, the built-in phantom.
    #[arg(long)]
    scene: Option<PathBuf>,
    /// A generated patient's scene instead (`clem patient --seed SEED`, right side).
    #[arg(long, value_name = "SEED", conflicts_with = "scene")]
    patient: Option<u64>,
    /// Where the probe sits: a landmark (e.g. insertion_site) or X,Y,Z (mm); the probe goes
    /// on the skin point nearest it, along the skin's normal.
    #[arg(long, value_name = "POINT", allow_hyphen_values = true)]
    probe: String,
    /// The image plane: short (across the vein), long (along it) or needle (holding the
    /// needle's axis, the in-plane technique).
    #[arg(long, default_value = "short")]
    plane: String,
    /// How far the probe is pressed into the skin, mm.
    #[arg(long, default_value_t = 0.0, value_parser = crate::parse::finite, allow_hyphen_values = true)]
    press_mm: f64,
    /// A needle: ENTRY:AIM:DEPTH, entry and aim each a landmark or X,Y,Z (mm), its tip DEPTH
    /// mm past the skin along the line from the entry to the aim.
    #[arg(long, value_name = "ENTRY:AIM:DEPTH", allow_hyphen_values = true)]
    needle: Option<String>,
    /// Imaging depth, mm.
    #[arg(long, default_value_t = 50.0, value_parser = crate::parse::finite, allow_hyphen_values = true)]
    depth_mm: f64,
    /// The probe's aperture (the image's width), mm.
    #[arg(long, default_value_t = 40.0, value_parser = crate::parse::finite, allow_hyphen_values = true)]
    width_mm: f64,
    /// Overall gain, dB.
    #[arg(long, default_value_t = 0.0, value_parser = crate::parse::finite, allow_hyphen_values = true)]
    gain: f64,
    /// Time, s (the artery pulses at 1 Hz).
    #[arg(long, default_value_t = 0.0, value_parser = crate::parse::finite, allow_hyphen_values = true)]
    time_s: f64,
    /// Image size, WIDTHxHEIGHT pixels.
    #[arg(long, default_value = "512x512")]
    size: String,
    /// The PNG to write (the name must end in .png).
    #[arg(long)]
    out: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// Parses `WxH` (16 to 4096 pixels a side).
fn size(text: &str) -> Result<(u32, u32)> {
    let (w, h) = text
        .split_once(['x', 'X'])
        .with_context(|| format!("--size '{text}': expected WIDTHxHEIGHT, e.g. 512x512"))?;
    let parse = |s: &str| -> Result<u32> {
        let v: u32 = s
            .trim()
            .parse()
            .with_context(|| format!("--size '{text}': '{s}' is not a whole number"))?;
        if !(16..=4096).contains(&v) {
            bail!("--size '{text}': each side must be 16 to 4096 pixels");
        }
        Ok(v)
    };
    Ok((parse(w)?, parse(h)?))
}

/// A landmark of the scene or `X,Y,Z`.
fn point(scene: &Scene, text: &str, flag: &str) -> Result<DVec3> {
    if let Ok(p) = crate::parse::vec3(text) {
        return Ok(p);
    }
    if let Some(p) = scene.landmark(text.trim()) {
        return Ok(p);
    }
    let names: Vec<&str> = scene.landmarks.iter().map(|(n, _)| n.as_str()).collect();
    bail!(
        "{flag} '{text}': not X,Y,Z and no landmark of that name in scene '{}' (landmarks: {})",
        scene.name,
        names.join(", ")
    )
}

/// Runs `clem ultrasound`.
pub fn run(args: &UltrasoundArgs) -> Result<()> {
    let plane = ProbePlane::parse(&args.plane)
        .with_context(|| format!("--plane '{}': expected short, long or needle", args.plane))?;
    let imaging = imaging(args)?;
    if plane == ProbePlane::Needle && args.needle.is_none() {
        bail!("--plane needle: needs --needle ENTRY:AIM:DEPTH (the plane holds the needle's axis)");
    }
    crate::paths::output_file(&args.out, "--out", &["png"])?;
    let (scene, _) = crate::sim_cmd::load_scene(
        crate::patient_cmd::scene_dir(args.scene.as_deref(), args.patient)?.as_deref(),
    )?;
    let probe_point = point(&scene, &args.probe, "--probe")?;
    let us = UltrasoundScene::new(&scene)?;
    let needle = match &args.needle {
        Some(text) => Some(needle(&scene, &us, text)?),
        None => None,
    };
    let pose = us
        .place_probe(probe_point, plane, needle.as_ref())
        .with_context(|| format!("--probe '{}'", args.probe))?;
    let req = FrameRequest {
        pose,
        press_mm: args.press_mm,
        needle,
        time_s: args.time_s,
        imaging,
    };
    let t = std::time::Instant::now();
    let frame = us.render(&req)?;
    let frame_ms = t.elapsed().as_secs_f64() * 1e3;
    frame
        .to_image()
        .save(&args.out)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    print_frame(args, plane, &pose, &frame, frame_ms)
}

/// The image settings the arguments give, checked (`--press-mm`, `--width-mm`, `--depth-mm`,
/// `--gain`, `--size`), each refusal naming its flag.
fn imaging(args: &UltrasoundArgs) -> Result<Imaging> {
    let (width_px, height_px) = size(&args.size)?;
    if args.press_mm < 0.0 {
        bail!(
            "--press-mm {}: must not be negative (the probe presses into the skin, 0 to 20 mm)",
            args.press_mm
        );
    }
    if args.press_mm > 20.0 {
        bail!("--press-mm {}: must be 0 to 20 mm", args.press_mm);
    }
    let imaging = Imaging {
        width_mm: args.width_mm,
        depth_mm: args.depth_mm,
        gain_db: args.gain,
        width_px,
        height_px,
        ..Imaging::default()
    };
    imaging.validate().map_err(|e| {
        let text = e.to_string();
        let flag = if text.starts_with("width") {
            "--width-mm"
        } else if text.starts_with("depth") {
            "--depth-mm"
        } else if text.starts_with("gain") {
            "--gain"
        } else {
            "--size"
        };
        anyhow::anyhow!("{flag}: {text}")
    })?;
    Ok(imaging)
}

/// The needle `--needle ENTRY:AIM:DEPTH` describes in `scene`.
fn needle(scene: &Scene, us: &UltrasoundScene, text: &str) -> Result<NeedleState> {
    let parts: Vec<&str> = text.split(':').collect();
    let [entry, aim, depth] = parts[..] else {
        bail!("--needle '{text}': expected ENTRY:AIM:DEPTH (e.g. insertion_site:vein_target:35)");
    };
    let entry = point(scene, entry, "--needle entry")?;
    let aim = point(scene, aim, "--needle aim")?;
    let depth =
        crate::parse::finite(depth).map_err(|e| anyhow::anyhow!("--needle '{text}': depth {e}"))?;
    if depth < 0.0 {
        bail!("--needle '{text}': the depth {depth} mm must not be negative");
    }
    us.needle(entry, aim, depth)
        .with_context(|| format!("--needle '{text}'"))
}

/// Prints what the frame shows: JSON with `--json`, else one line.
fn print_frame(
    args: &UltrasoundArgs,
    plane: ProbePlane,
    pose: &ProbePose,
    frame: &Frame,
    frame_ms: f64,
) -> Result<()> {
    let wall = match frame.vein_wall {
        VeinWall::Untouched => serde_json::json!("untouched"),
        VeinWall::Tenting(mm) => serde_json::json!({ "tenting_mm": mm }),
        VeinWall::Punctured => serde_json::json!("punctured"),
    };
    if args.json {
        let structures: Vec<_> = frame
            .structures
            .iter()
            .map(|s| {
                serde_json::json!({
                    "name": s.name,
                    "role": s.role.name(),
                    "centre_px": s.centre_px,
                    "area_mm2": s.area_mm2,
                })
            })
            .collect();
        let vessels: Vec<_> = frame
            .vessels
            .iter()
            .map(|v| {
                serde_json::json!({
                    "name": v.name,
                    "role": v.role.name(),
                    "external_mmhg": v.external_mmhg,
                    "lumen_mmhg": v.lumen_mmhg,
                    "area_ratio": v.area_ratio,
                })
            })
            .collect();
        outln!(
            "{}",
            serde_json::json!({
                "out": args.out.display().to_string(),
                "frame_ms": frame_ms,
                "width": frame.width,
                "height": frame.height,
                "mm_per_px": frame.mm_per_px,
                "plane": plane.name(),
                "probe_mm": pose.origin_mm.to_array(),
                "press_mm": args.press_mm,
                "probe_force_n": frame.probe_force_n,
                "structures": structures,
                "needle_tip_px": frame.needle_tip_px,
                "needle_tip_elevation_mm": frame.needle_tip_elevation_mm,
                "vein_wall": wall,
                "vessels": vessels,
            })
        )?;
    } else {
        let areas: Vec<String> = frame
            .structures
            .iter()
            .map(|s| format!("{} {:.0} mm²", s.name, s.area_mm2))
            .collect();
        outln!(
            "wrote {} ({}×{}, {} plane, {:.3} mm/px) in {frame_ms:.1} ms; probe force {:.1} N; {}",
            args.out.display(),
            frame.width,
            frame.height,
            plane.name(),
            frame.mm_per_px,
            frame.probe_force_n,
            areas.join(", ")
        )?;
    }
    Ok(())
}
