//! Recording a frame: the per-eye and present uniforms, then per eye the opaque pass, the
//! transparent accumulation and the OIT composite, and last the present pass into the target.

use crate::frame::{FrameDesc, FrameStats};
use crate::mesh::GpuMesh;
use crate::pipelines::EYE_FLOATS;
use crate::stereo::{EyeView, StereoMode};
use crate::targets::{Attachment, Targets};
use glam::DVec3;

/// The drawn meshes of a frame, by pass.
pub(crate) struct DrawLists<'a> {
    /// Opacity 1: the opaque pass.
    pub opaque: Vec<&'a GpuMesh>,
    /// Opacity below 1: the OIT accumulation.
    pub transparent: Vec<&'a GpuMesh>,
}

impl<'a> DrawLists<'a> {
    /// The meshes split by whether their material is transparent, in the order given.
    pub fn new(drawn: impl Iterator<Item = &'a GpuMesh>) -> Self {
        let (transparent, opaque) = drawn.partition(|m| m.material.is_transparent());
        Self {
            opaque,
            transparent,
        }
    }
}

/// The per-eye uniform (see `shaders/mesh.wgsl`): the projection with near and far planes
/// fitted around `sphere` (the drawn meshes' bounding sphere, mm; 1 to 10 mm without one),
/// the eye, and the headlight and fill light from the camera.
pub(crate) fn eye_uniform(
    desc: &FrameDesc,
    ev: &EyeView,
    sphere: Option<(DVec3, f64)>,
) -> [f32; EYE_FLOATS] {
    let (near, far) = match sphere {
        Some((c, r)) => {
            let zc = ev.depth_mm(c);
            let far = (zc + 1.02 * r + 1.0).max(1.0);
            // Reversed Z keeps relative depth precision nearly uniform, so near may be small.
            let near = (zc - 1.02 * r - 1.0).max(far * 1e-5).max(1e-3);
            (near, far)
        }
        None => (1.0, 10.0),
    };
    let clip = ev.clip_from_world(near, far);
    let cam = &desc.camera;
    let key = -cam.forward();
    let fill = (0.6 * cam.up() - 0.5 * cam.right() - 0.4 * cam.forward()).normalize();
    let mut u = [0.0f32; EYE_FLOATS];
    for (dst, src) in u[..16].iter_mut().zip(clip.to_cols_array()) {
        *dst = src as f32;
    }
    let put = |u: &mut [f32; EYE_FLOATS], at: usize, v: DVec3, w: f64| {
        u[at..at + 4].copy_from_slice(&[v.x as f32, v.y as f32, v.z as f32, w as f32]);
    };
    put(&mut u, 16, ev.eye_mm, 1.0);
    put(&mut u, 20, ev.forward, 0.0);
    put(&mut u, 24, key, 0.72);
    put(&mut u, 28, fill, 0.28);
    u[32..36].copy_from_slice(&[near as f32, far as f32, 0.14, 0.22]);
    u
}

/// The present pass's uniform: stereo layout, whether to sRGB-encode (for a target format that
/// is not sRGB), and the eye image size, px.
pub(crate) fn present_uniform(
    stereo: StereoMode,
    target_is_srgb: bool,
    (eye_width, eye_height): (u32, u32),
) -> [u32; 4] {
    let mode = match stereo {
        StereoMode::Mono => 0u32,
        StereoMode::Anaglyph => 1,
        StereoMode::SideBySide => 2,
        StereoMode::TopBottom => 3,
    };
    [mode, u32::from(!target_is_srgb), eye_width, eye_height]
}

/// The clear colour of the background, linear, from sRGB components (clamped to `[0, 1]`, NaN
/// as 0).
pub(crate) fn background(srgb: [f32; 3]) -> wgpu::Color {
    let [r, g, b] = srgb.map(|x| {
        f64::from(crate::material::srgb_to_linear(if x.is_nan() {
            0.0
        } else {
            x.clamp(0.0, 1.0)
        }))
    });
    wgpu::Color { r, g, b, a: 1.0 }
}

/// A colour attachment cleared to `clear` (or loaded when `None`) and stored.
fn colour_attachment<'v>(
    view: &'v wgpu::TextureView,
    resolve_target: Option<&'v wgpu::TextureView>,
    clear: Option<wgpu::Color>,
    store: wgpu::StoreOp,
) -> Option<wgpu::RenderPassColorAttachment<'v>> {
    Some(wgpu::RenderPassColorAttachment {
        view,
        depth_slice: None,
        resolve_target,
        ops: wgpu::Operations {
            load: clear.map_or(wgpu::LoadOp::Load, wgpu::LoadOp::Clear),
            store,
        },
    })
}

/// The shared depth target, cleared to the far plane (0, reversed Z) or loaded.
fn depth_attachment(
    targets: &Targets,
    load: wgpu::LoadOp<f32>,
    store: wgpu::StoreOp,
) -> Option<wgpu::RenderPassDepthStencilAttachment<'_>> {
    Some(wgpu::RenderPassDepthStencilAttachment {
        view: &targets.depth,
        depth_ops: Some(wgpu::Operations { load, store }),
        stencil_ops: None,
    })
}

/// Begins a pass with these attachments.
fn begin<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    color_attachments: &[Option<wgpu::RenderPassColorAttachment<'_>>],
    depth_stencil_attachment: Option<wgpu::RenderPassDepthStencilAttachment<'_>>,
) -> wgpu::RenderPass<'e> {
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments,
        depth_stencil_attachment,
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// What a mesh pass draws with: its pipeline, the eye's bind group, the intermediate targets.
pub(crate) struct MeshPass<'a> {
    /// The opaque or the transparent pipeline.
    pub pipeline: &'a wgpu::RenderPipeline,
    /// Group 0: this eye's uniform.
    pub eye_bind_group: &'a wgpu::BindGroup,
    /// The depth and OIT targets shared by the eyes.
    pub targets: &'a Targets,
}

/// Opaque meshes into the eye's colour (cleared to `background`, resolved when MSAA) and the
/// depth; the depth is kept for a transparent pass when `keep_depth`.
pub(crate) fn opaque_pass(
    encoder: &mut wgpu::CommandEncoder,
    pass: &MeshPass,
    colour: &Attachment,
    background: wgpu::Color,
    keep_depth: bool,
    meshes: &[&GpuMesh],
    stats: &mut FrameStats,
) {
    // The MSAA samples are not needed once resolved.
    let colour_store = if colour.resolve.is_some() {
        wgpu::StoreOp::Discard
    } else {
        wgpu::StoreOp::Store
    };
    let depth_store = if keep_depth {
        wgpu::StoreOp::Store
    } else {
        wgpu::StoreOp::Discard
    };
    let mut rp = begin(
        encoder,
        "clem opaque",
        &[colour_attachment(
            &colour.draw,
            colour.resolve.as_ref(),
            Some(background),
            colour_store,
        )],
        depth_attachment(pass.targets, wgpu::LoadOp::Clear(0.0), depth_store),
    );
    draw_meshes(&mut rp, pass, meshes, stats);
}

/// Transparent meshes into the accumulation (cleared to 0) and revealage (cleared to 1)
/// targets, tested against the opaque depth.
pub(crate) fn transparent_pass(
    encoder: &mut wgpu::CommandEncoder,
    pass: &MeshPass,
    meshes: &[&GpuMesh],
    stats: &mut FrameStats,
) {
    let targets = pass.targets;
    let store = wgpu::StoreOp::Store;
    let mut rp = begin(
        encoder,
        "clem transparent",
        &[
            colour_attachment(
                &targets.accum.draw,
                targets.accum.resolve.as_ref(),
                Some(wgpu::Color::TRANSPARENT),
                store,
            ),
            colour_attachment(
                &targets.reveal.draw,
                targets.reveal.resolve.as_ref(),
                Some(wgpu::Color::WHITE),
                store,
            ),
        ],
        depth_attachment(targets, wgpu::LoadOp::Load, wgpu::StoreOp::Discard),
    );
    draw_meshes(&mut rp, pass, meshes, stats);
}

/// A full-screen triangle with `pipeline` and `bind_group` into `view`, cleared to `clear`
/// first or drawn over when `None`: the OIT composite and the present pass.
pub(crate) fn fullscreen_pass(
    encoder: &mut wgpu::CommandEncoder,
    label: &str,
    view: &wgpu::TextureView,
    clear: Option<wgpu::Color>,
    pipeline: &wgpu::RenderPipeline,
    bind_group: &wgpu::BindGroup,
) {
    let mut rp = begin(
        encoder,
        label,
        &[colour_attachment(view, None, clear, wgpu::StoreOp::Store)],
        None,
    );
    rp.set_pipeline(pipeline);
    rp.set_bind_group(0, bind_group, &[]);
    rp.draw(0..3, 0..1);
}

/// Draws `meshes` in a mesh pass, counting them in `stats`.
fn draw_meshes(
    rp: &mut wgpu::RenderPass<'_>,
    pass: &MeshPass,
    meshes: &[&GpuMesh],
    stats: &mut FrameStats,
) {
    rp.set_pipeline(pass.pipeline);
    rp.set_bind_group(0, pass.eye_bind_group, &[]);
    for m in meshes {
        rp.set_bind_group(1, &m.bind_group, &[]);
        rp.set_vertex_buffer(0, m.vertices.slice(..));
        rp.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
        rp.draw_indexed(0..m.index_count, 0, 0..1);
        stats.triangles += u64::from(m.index_count / 3);
        stats.draw_calls += 1;
    }
}
