//! The 3D view: the scene's meshes on a [`clem_render::Renderer`], the per-frame update from
//! the servo's snapshot (skin deformation, needle, tip), and the egui side (an offscreen
//! texture shown as a native egui texture, picking rays through the cursor).
//!
//! **Visual–haptic agreement.** [`apply_frame`] takes one [`LiveFrame`] — the servo thread's
//! latest published snapshot, the same one whose force the device is rendering, with the skin
//! deformed for its contact with the session's own profile ([`clem_sim::SkinView`]) — uploads
//! only the vertices that moved (with the normals around them, [`clem_render::SkinUploader`]) and places
//! the needle and the tip marker at its tool pose. Nothing of what is drawn comes from the
//! mouse directly.

use crate::panels::StereoSettings;
use anyhow::{Context, Result};
use clem_anatomy::decimate_within;
use clem_geom::TriMesh;
use clem_render::LIGHT_RELATIVE_ERROR;
use clem_render::palette;
use clem_render::primitives::needle_transform;
use clem_render::{
    Camera, Eye, FrameDesc, Material, MeshHandle, OutputTexture, Quality, Renderer, SkinUploader,
    UploadStats,
};
use clem_scene::Scene;
use clem_sim::{LiveFrame, Snapshot, ToolMode};
use eframe::egui;
use glam::{DMat4, DQuat, DVec3};
use std::borrow::Cow;

/// Length of the drawn needle, mm (an 18 G introducer needle is 60–70 mm).
pub const NEEDLE_LENGTH_MM: f64 = 64.0;
/// Radius of the drawn fingertip, mm (the finger profile's contact radius is about 5 mm).
pub const FINGER_RADIUS_MM: f64 = 5.0;
/// Radius of the marker at the needle tip, mm.
pub const TIP_MARKER_RADIUS_MM: f64 = 1.2;

/// The renderer's meshes for a scene.
#[derive(Debug, Clone)]
pub struct SceneMeshes {
    /// One per tissue, in scene order.
    pub tissues: Vec<MeshHandle>,
    /// Index of the skin in `tissues`.
    pub skin_index: usize,
    /// The needle (unit length; placed each frame).
    pub needle: MeshHandle,
    /// The tip marker / fingertip (unit sphere; placed and scaled each frame).
    pub tip: MeshHandle,
}

impl SceneMeshes {
    /// The skin's mesh.
    pub fn skin(&self) -> MeshHandle {
        self.tissues[self.skin_index]
    }
}

/// Adds every tissue of `scene` (its colour and opacity; the skin with `skin_opacity`), the
/// needle and the tip marker. At `quality` [`Quality::Light`] the tissues other than the skin
/// are shown with decimated meshes ([`display_mesh`]).
pub fn add_scene(
    renderer: &mut Renderer,
    scene: &Scene,
    skin_index: usize,
    skin_opacity: f32,
    quality: Quality,
) -> Result<SceneMeshes> {
    let mut tissues = Vec::with_capacity(scene.tissues.len());
    for (i, t) in scene.tissues.iter().enumerate() {
        let is_skin = i == skin_index;
        let opacity = if is_skin { skin_opacity } else { t.opacity };
        let material = Material::opaque(t.colour).with_opacity(opacity);
        let mesh = display_mesh(&t.mesh, is_skin, quality)
            .with_context(|| format!("cannot decimate the mesh of {} for display", t.name))?;
        tissues.push(
            renderer
                .add_mesh(&mesh, material)
                .with_context(|| format!("cannot upload the mesh of {}", t.name))?,
        );
    }
    let needle = renderer.add_needle(
        clem_sim::needle::NEEDLE_RADIUS_MM,
        Material::opaque(palette::NEEDLE),
    )?;
    let tip = renderer.add_stylus_tip(1.0, Material::opaque(palette::STYLUS_TIP))?;
    renderer.set_visible(needle, false)?;
    renderer.set_visible(tip, false)?;
    Ok(SceneMeshes {
        tissues,
        skin_index,
        needle,
        tip,
    })
}

/// The mesh a tissue is drawn with at `quality`: its own when it `deforms` (the skin: its
/// vertices are the deformer's) or is within the quality's budget, else decimated to it with
/// a shape error of at most [`LIGHT_RELATIVE_ERROR`] of its extent. Physics keeps the full
/// meshes; only the picture is lighter.
pub fn display_mesh(mesh: &TriMesh, deforms: bool, quality: Quality) -> Result<Cow<'_, TriMesh>> {
    match quality.display_triangles() {
        Some(budget) if !deforms && mesh.triangle_count() > budget => Ok(Cow::Owned(
            decimate_within(mesh, budget, LIGHT_RELATIVE_ERROR)?,
        )),
        _ => Ok(Cow::Borrowed(mesh)),
    }
}

/// Places the needle and the tip marker at the snapshot's tool: in needle mode the needle
/// along `direction` ending at the tip, with a small marker at the tip; in palpation mode a
/// fingertip sphere touching the tip from behind.
pub fn place_tools(renderer: &mut Renderer, meshes: &SceneMeshes, s: &Snapshot) -> Result<()> {
    if !(s.tip_mm.is_finite() && s.direction.is_finite()) || s.tick == 0 {
        renderer.set_visible(meshes.needle, false)?;
        renderer.set_visible(meshes.tip, false)?;
        return Ok(());
    }
    let dir = s.direction.normalize_or(DVec3::Y);
    match s.mode {
        ToolMode::Needle => {
            renderer.set_visible(meshes.needle, true)?;
            renderer.set_transform(
                meshes.needle,
                needle_transform(s.tip_mm, dir, NEEDLE_LENGTH_MM),
            )?;
            renderer.set_transform(
                meshes.tip,
                DMat4::from_scale_rotation_translation(
                    DVec3::splat(TIP_MARKER_RADIUS_MM),
                    DQuat::IDENTITY,
                    s.tip_mm,
                ),
            )?;
        }
        ToolMode::Palpate => {
            renderer.set_visible(meshes.needle, false)?;
            renderer.set_transform(
                meshes.tip,
                DMat4::from_scale_rotation_translation(
                    DVec3::splat(FINGER_RADIUS_MM),
                    DQuat::IDENTITY,
                    s.tip_mm - FINGER_RADIUS_MM * dir,
                ),
            )?;
        }
    }
    renderer.set_visible(meshes.tip, true)?;
    Ok(())
}

/// The frame's update from one [`LiveFrame`]: uploads the skin vertices that moved with the
/// normals around them ([`SkinUploader`]) and places the tools at the snapshot's pose. Returns
/// what was uploaded (`None`: the skin did not change).
pub fn apply_frame(
    renderer: &mut Renderer,
    meshes: &SceneMeshes,
    uploader: &mut SkinUploader,
    frame: &LiveFrame<'_>,
) -> Result<Option<UploadStats>> {
    let uploaded = if frame.moved.is_empty() {
        None
    } else {
        Some(uploader.upload(renderer, meshes.skin(), frame.positions, frame.moved)?)
    };
    place_tools(renderer, meshes, &frame.snapshot)?;
    Ok(uploaded)
}

/// Applies the panel's material settings: skin opacity and tissue visibility.
pub fn apply_materials(
    renderer: &mut Renderer,
    meshes: &SceneMeshes,
    skin_opacity: f32,
    visible: impl Iterator<Item = bool>,
) -> Result<()> {
    for (i, (h, v)) in meshes.tissues.iter().zip(visible).enumerate() {
        let mut m = renderer.material(*h)?;
        if i == meshes.skin_index {
            m = m.with_opacity(skin_opacity);
        }
        m.visible = v;
        if m != renderer.material(*h)? {
            renderer.set_material(*h, m)?;
        }
    }
    Ok(())
}

/// The starting camera: the oblique view (from the patient's right and above, the side of a
/// right subclavian puncture) centred on `focus_mm`, as far as the scene needs to fit.
pub fn home_camera(scene: &Scene, focus_mm: DVec3, aspect: f64) -> Camera {
    let (lo, hi) = scene
        .bounds()
        .unwrap_or((DVec3::splat(-100.0), DVec3::splat(100.0)));
    let mut c = Camera::oblique(lo, hi, aspect);
    // A little closer than the whole scene needs, looking at the insertion region.
    c.target_mm = focus_mm;
    c.distance_mm *= 0.8;
    c
}

/// The frame description for a view of `width × height` px.
pub fn frame_desc(width: u32, height: u32, camera: Camera, stereo: &StereoSettings) -> FrameDesc {
    let mut desc = FrameDesc::new(width.max(1), height.max(1), camera);
    desc.stereo = stereo.mode;
    desc.rig = Some(stereo.rig(&camera, desc.aspect()));
    desc
}

/// The picking ray (origin, unit direction) through the point `(x_px, y_px)` of the output
/// image (y down): in a stereo layout, the point's position inside its eye's image through the
/// centre eye.
pub fn pick_ray(desc: &FrameDesc, x_px: f64, y_px: f64) -> (DVec3, DVec3) {
    let (ew, eh) = desc.eye_size();
    let (x, y) = match desc.stereo {
        clem_render::StereoMode::SideBySide => (x_px.rem_euclid(f64::from(ew)), y_px),
        clem_render::StereoMode::TopBottom => (x_px, y_px.rem_euclid(f64::from(eh))),
        _ => (x_px, y_px),
    };
    desc.eye_view(Eye::Centre).ray_through_px(x, y, ew, eh)
}

/// The offscreen texture the view draws into and its egui id.
#[derive(Debug)]
pub struct ViewTexture {
    /// The texture.
    pub output: OutputTexture,
    /// Its id as an egui native texture.
    pub id: egui::TextureId,
}

impl ViewTexture {
    /// Makes sure a texture of `width × height` exists, registered with egui.
    pub fn ensure(
        slot: &mut Option<Self>,
        renderer: &Renderer,
        rs: &eframe::egui_wgpu::RenderState,
        width: u32,
        height: u32,
    ) {
        if slot
            .as_ref()
            .is_some_and(|t| t.output.width() == width && t.output.height() == height)
        {
            return;
        }
        let output = renderer.create_output_texture(width, height);
        let mut egui_renderer = rs.renderer.write();
        let id = match slot.take() {
            Some(old) => {
                egui_renderer.update_egui_texture_from_wgpu_texture(
                    &rs.device,
                    output.view(),
                    eframe::wgpu::FilterMode::Linear,
                    old.id,
                );
                old.id
            }
            None => egui_renderer.register_native_texture(
                &rs.device,
                output.view(),
                eframe::wgpu::FilterMode::Linear,
            ),
        };
        *slot = Some(Self { output, id });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn side_by_side_picks_through_either_half() {
        let camera = Camera::default();
        let stereo = StereoSettings {
            mode: clem_render::StereoMode::SideBySide,
            ..StereoSettings::default()
        };
        let desc = frame_desc(800, 400, camera, &stereo);
        let (o1, d1) = pick_ray(&desc, 100.0, 200.0);
        let (o2, d2) = pick_ray(&desc, 500.0, 200.0);
        assert!((o1 - o2).length() < 1e-9 && (d1 - d2).length() < 1e-9);
        // The centre of the view looks along the camera.
        let mono = frame_desc(800, 400, camera, &StereoSettings::default());
        let (_, d) = pick_ray(&mono, 400.0, 200.0);
        assert!((d - camera.forward()).length() < 1e-9);
    }
}
