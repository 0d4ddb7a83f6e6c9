//! Weighted blended order-independent transparency.
//!
//! Morgan McGuire and Louis Bavoil, "Weighted Blended Order-Independent Transparency",
//! *Journal of Computer Graphics Techniques* 2(2), 122–141, 2013.
//!
//! The frame is drawn in three passes per eye:
//!
//! 1. **Opaque**: every drawn mesh with opacity 1, into the MSAA colour and depth targets.
//! 2. **Transparent accumulation**: every drawn mesh with opacity < 1, depth-tested against the
//!    opaque depth but not writing depth, into two targets: the accumulation target
//!    ([`ACCUM_FORMAT`], cleared to 0, blended additively) receives `(C·α, α)·w(z, α)` and the
//!    revealage target ([`REVEAL_FORMAT`], cleared to 1, blended as `dst·(1 − α)`) ends as
//!    `Π(1 − αᵢ)`. Both are sums and products, so the result does not depend on the order in
//!    which meshes or triangles are drawn: no sorting, no sorting artefacts.
//! 3. **Composite**: over the resolved opaque image, `dst = C̄·(1 − r) + dst·r` with the
//!    weighted average `C̄ = Σ Cᵢαᵢwᵢ / Σ αᵢwᵢ` and revealage `r`.
//!
//! The depth weight is the paper's eq. (9), `w = α · clamp(0.03 / (1e-5 + (z/200)⁴), 1e-2, 3e3)`,
//! with the view depth `z` mapped so that the scene's near..far range spans 0..200 units
//! (the renderer fits near and far to the scene each frame), so nearer layers dominate.

use crate::pipelines::{self, PipelineSpec};

/// Format of the accumulation target: premultiplied colour and alpha sums.
pub const ACCUM_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
/// Format of the revealage target: the product of (1 − alpha).
pub const REVEAL_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R16Float;

/// The transparent pass's depth bias: its fragments are tested as if about 0.2 mm (0.1–0.4 mm
/// over the depth range the renderer fits to the scene) further from the eye.
///
/// A transparent tissue's surface often coincides with an opaque one: a muscle region built
/// from a label map or from analytic regions wraps the bones and vessels inside it, so its mesh
/// has a surface on each bone's. Without the bias these coincident fragments pass or fail the
/// depth test by rounding, pixel by pixel, and speckle the bones and vessels with the muscle's
/// colour (the "beaded" ribs of the generated patients at skin opacity 0.3). With it they fail
/// and the bone shows clean; a transparent surface more than a few tenths of a millimetre in
/// front of an opaque one is unaffected.
///
/// The constant is in units of the depth value's last mantissa bit (Depth32Float, reversed Z):
/// 2¹⁴ units is 2⁻¹⁰ of depth for depths in [0.5, 1), the front half of the scene, where the
/// depth falls by about 0.005 per mm for a scene 400 mm away and 400 mm deep. The slope term
/// keeps the offset in depth along the view ray on surfaces seen obliquely. Negative: with
/// reversed Z a smaller depth is further away.
pub(crate) const BEHIND_COINCIDENT_OPAQUE: wgpu::DepthBiasState = wgpu::DepthBiasState {
    constant: -(1 << 14),
    slope_scale: -2.0,
    clamp: 0.0,
};

/// Additive blending for the accumulation target.
pub(crate) fn accum_blend() -> wgpu::BlendState {
    let add = wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::One,
        dst_factor: wgpu::BlendFactor::One,
        operation: wgpu::BlendOperation::Add,
    };
    wgpu::BlendState {
        color: add,
        alpha: add,
    }
}

/// `dst · (1 − src)` for the revealage target.
pub(crate) fn reveal_blend() -> wgpu::BlendState {
    let product = wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::Zero,
        dst_factor: wgpu::BlendFactor::OneMinusSrc,
        operation: wgpu::BlendOperation::Add,
    };
    wgpu::BlendState {
        color: product,
        alpha: product,
    }
}

/// `dst = src·(1 − src.a) + dst·src.a` where `src.a` carries the revealage; alpha kept.
pub(crate) fn composite_blend() -> wgpu::BlendState {
    wgpu::BlendState {
        color: wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
            dst_factor: wgpu::BlendFactor::SrcAlpha,
            operation: wgpu::BlendOperation::Add,
        },
        alpha: wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::Zero,
            dst_factor: wgpu::BlendFactor::One,
            operation: wgpu::BlendOperation::Add,
        },
    }
}

/// The accumulation pipeline: the mesh vertex shader, `fs_transparent`, both faces, depth
/// test without write.
pub(crate) fn transparent_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    samples: u32,
) -> wgpu::RenderPipeline {
    pipelines::build(
        device,
        &PipelineSpec {
            label: "clem transparent (OIT accumulation)",
            layout,
            module,
            vertex_entry: "vs_main",
            fragment_entry: "fs_transparent",
            mesh_vertices: true,
            cull_back_faces: false,
            depth_write: Some(false),
            depth_bias: BEHIND_COINCIDENT_OPAQUE,
            samples,
            targets: &[
                Some(wgpu::ColorTargetState {
                    format: ACCUM_FORMAT,
                    blend: Some(accum_blend()),
                    write_mask: wgpu::ColorWrites::ALL,
                }),
                Some(wgpu::ColorTargetState {
                    format: REVEAL_FORMAT,
                    blend: Some(reveal_blend()),
                    write_mask: wgpu::ColorWrites::ALL,
                }),
            ],
        },
    )
}

/// The bind group layout of the composite pass: the resolved accumulation and revealage.
pub(crate) fn composite_layout(device: &wgpu::Device) -> wgpu::BindGroupLayout {
    pipelines::bind_group_layout(
        device,
        "clem OIT composite",
        &[pipelines::texture_entry(0), pipelines::texture_entry(1)],
    )
}

/// The composite pipeline: a full-screen triangle blending the average transparent colour
/// over the resolved opaque image (`colour_format`, single-sampled).
pub(crate) fn composite_pipeline(
    device: &wgpu::Device,
    bind_group_layout: &wgpu::BindGroupLayout,
    colour_format: wgpu::TextureFormat,
) -> wgpu::RenderPipeline {
    let module = device.create_shader_module(wgpu::include_wgsl!("shaders/composite.wgsl"));
    pipelines::fullscreen(
        device,
        "clem OIT composite",
        &module,
        "fs_composite",
        bind_group_layout,
        wgpu::ColorTargetState {
            format: colour_format,
            blend: Some(composite_blend()),
            write_mask: wgpu::ColorWrites::ALL,
        },
    )
}
