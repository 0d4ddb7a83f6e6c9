//! `clem render`: an offscreen frame of a scene (the built-in phantom by default) as PNG, with
//! the skin's opacity, a stereo mode and optionally a contact pressing the skin.

use anyhow::{Context, Result, bail};
use clap::Args;
use clem_geom::{DVec3, RayCaster};
use clem_render::{
    Camera, FrameDesc, Material, MeshHandle, OffscreenRenderer, Quality, QualityChoice,
    SkinUploader, StereoMode, ViewPreset, save_png,
};
use clem_scene::{Scene, TissueRole};
use clem_sim::SkinMechanics;
use std::path::PathBuf;

/// Arguments of `clem render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// The scene folder; without it, the built-in phantom.
    #[arg(long)]
    scene: Option<PathBuf>,
    /// A generated patient's scene instead (`clem patient --seed SEED`, right side), built
    /// and cached on first use.
    #[arg(long, value_name = "SEED", conflicts_with = "scene")]
    patient: Option<u64>,
    /// The PNG to write (PNG only: the name must end in .png).
    #[arg(long)]
    out: PathBuf,
    /// The view: front (from anterior) or oblique.
    #[arg(long, default_value = "front")]
    view: String,
    /// Stereo: mono, anaglyph, side-by-side or top-bottom.
    #[arg(long, default_value = "mono")]
    stereo: String,
    /// Opacity of the skin, 0 to 1 (0.3 shows the vessels).
    #[arg(long, value_parser = crate::parse::finite, allow_hyphen_values = true)]
    skin_opacity: Option<f64>,
    /// A fingertip pressing the skin at the skin point nearest X,Y,Z (mm)...
    #[arg(long, value_parser = crate::parse::vec3, allow_hyphen_values = true, requires = "depth")]
    contact: Option<DVec3>,
    /// ...this deep along the skin's inward normal, mm (the C-LEM finger profile).
    #[arg(long, value_parser = crate::parse::finite, allow_hyphen_values = true, requires = "contact")]
    depth: Option<f64>,
    /// The detail: auto (light on a CPU rasteriser: no MSAA, the tissues under the skin
    /// decimated; full on a GPU), full or light.
    #[arg(long, default_value = "auto", value_parser = crate::sim_cmd::parse_quality)]
    quality: QualityChoice,
    /// Image size, WIDTHxHEIGHT pixels.
    #[arg(long, default_value = "1280x720")]
    size: String,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// Parses `WxH`.
fn size(text: &str) -> Result<(u32, u32)> {
    let (w, h) = text
        .split_once(['x', 'X'])
        .with_context(|| format!("--size '{text}': expected WIDTHxHEIGHT, e.g. 1280x720"))?;
    let parse = |s: &str| -> Result<u32> {
        let v: u32 = s
            .trim()
            .parse()
            .with_context(|| format!("--size '{text}': '{s}' is not a whole number"))?;
        if !(16..=8192).contains(&v) {
            bail!("--size '{text}': each side must be 16 to 8192 pixels");
        }
        Ok(v)
    };
    Ok((parse(w)?, parse(h)?))
}

/// Runs `clem render`.
pub fn run(args: &RenderArgs) -> Result<()> {
    let (width, height) = size(&args.size)?;
    let view = ViewPreset::parse(&args.view)
        .with_context(|| format!("--view '{}': expected front or oblique", args.view))?;
    let stereo = StereoMode::parse(&args.stereo).with_context(|| {
        format!(
            "--stereo '{}': expected mono, anaglyph, side-by-side or top-bottom",
            args.stereo
        )
    })?;
    if let Some(o) = args.skin_opacity
        && !(0.0..=1.0).contains(&o)
    {
        bail!("--skin-opacity {o}: must be within 0 to 1");
    }
    if let Some(d) = args.depth
        && !(0.0..=30.0).contains(&d)
    {
        bail!("--depth {d}: must be within 0 to 30 mm");
    }
    crate::paths::output_file(&args.out, "--out", &["png"])?;
    let (scene, _) = crate::sim_cmd::load_scene(
        crate::patient_cmd::scene_dir(args.scene.as_deref(), args.patient)?.as_deref(),
    )?;
    // The contact is found on the skin before the GPU starts, so a wrong point is one line.
    let press = match (args.contact, args.depth) {
        (Some(contact), Some(depth)) => Some(press_skin(&scene, contact, depth)?),
        _ => None,
    };
    let (mut gpu, quality) = OffscreenRenderer::with_quality(args.quality)?;
    let skin_handle = add_scene(&mut gpu, &scene, args, quality)?;
    let contact_tip = press.as_ref().map(|p| p.tip);
    if let (Some(handle), Some(press)) = (skin_handle, press) {
        let mut press = press;
        press
            .uploader
            .upload(&mut gpu, handle, &press.positions, &press.moved)?;
        let tip_mesh = gpu.add_stylus_tip(2.0, Material::opaque([0.85, 0.85, 0.9]))?;
        gpu.set_transform(tip_mesh, glam::DMat4::from_translation(press.tip))?;
    }
    let (lo, hi) = scene.bounds().context("the scene has no vertices")?;
    let camera = Camera::preset(view, lo, hi, f64::from(width) / f64::from(height));
    let desc = FrameDesc {
        stereo,
        ..FrameDesc::new(width, height, camera)
    };
    let t = std::time::Instant::now();
    let image = gpu.render_image(&desc)?;
    let frame_ms = t.elapsed().as_secs_f64() * 1e3;
    save_png(&image, &args.out)?;
    if args.json {
        outln!(
            "{}",
            serde_json::json!({
                "out": args.out.display().to_string(),
                "width": width,
                "height": height,
                "stereo": stereo.name(),
                "view": args.view,
                "adapter": gpu.adapter_summary(),
                "quality": quality.name(),
                "frame_ms": frame_ms,
                "tissues": scene.tissues.len(),
                "contact_tip_mm": contact_tip.map(|p| p.to_array()),
            })
        )?;
    } else {
        outln!(
            "wrote {} ({width}×{height}, {}, {} tissues, {quality} detail) in {frame_ms:.0} ms on {}",
            args.out.display(),
            stereo.name(),
            scene.tissues.len(),
            gpu.adapter_summary()
        )?;
    }
    Ok(())
}

/// The skin pressed by the fingertip: what to upload and where the tip is.
struct Press {
    /// Uploads the moved vertices with their normals.
    uploader: SkinUploader,
    /// The deformed skin positions, mm.
    positions: Vec<DVec3>,
    /// The vertices that moved (none when the dent is too shallow to move one).
    moved: Vec<u32>,
    /// The fingertip's centre, mm.
    tip: DVec3,
}

/// The scene's skin deformed (C-LEM, finger profile) by a fingertip pressed `depth_mm` along
/// the inward normal at the skin point nearest `contact`.
fn press_skin(scene: &Scene, contact: DVec3, depth_mm: f64) -> Result<Press> {
    let skin = scene.skin()?;
    let caster = RayCaster::new(&skin.mesh)?;
    let near = caster
        .nearest_point(contact, 100.0)
        .with_context(|| format!("--contact {contact}: no skin within 100 mm"))?;
    let normal = near.normal;
    let pressed = near.point - normal * depth_mm;
    let mechanics = SkinMechanics::shipped()?;
    let mut deformer = clem_model::Deformer::new(
        std::sync::Arc::clone(skin.mesh.shared_positions()),
        mechanics.finger.profile,
    )?;
    let moved = deformer.apply(near.point, pressed).to_vec();
    Ok(Press {
        uploader: SkinUploader::new(&skin.mesh),
        positions: deformer.positions().to_vec(),
        moved,
        tip: pressed + normal * 2.0,
    })
}

/// Adds every tissue and returns the skin's handle (the first skin tissue, the one
/// [`Scene::skin`] gives).
fn add_scene(
    gpu: &mut OffscreenRenderer,
    scene: &Scene,
    args: &RenderArgs,
    quality: Quality,
) -> Result<Option<MeshHandle>> {
    let mut skin = None;
    for tissue in &scene.tissues {
        let is_skin = tissue.role == TissueRole::Skin;
        let mut material = Material::opaque(tissue.colour).with_opacity(tissue.opacity);
        if is_skin && let Some(o) = args.skin_opacity {
            material = material.with_opacity(o as f32);
        }
        let mesh = clem_app::display_mesh(&tissue.mesh, is_skin, quality)?;
        let handle = gpu.add_mesh(&mesh, material)?;
        if tissue.role == TissueRole::Skin && skin.is_none() {
            skin = Some(handle);
        }
    }
    Ok(skin)
}
