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
