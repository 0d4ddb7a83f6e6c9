//! The renderer's bind group layouts and render pipelines, built once by one builder
//! ([`build`]) that the OIT passes ([`crate::oit`]) use too.

use crate::mesh;
use crate::oit;
use crate::renderer::RendererOptions;
use crate::targets::{DEPTH_FORMAT, EYE_COLOUR_FORMAT};

/// Floats in the per-eye uniform (see `shaders/mesh.wgsl`): clip-from-world, eye, forward,
/// key and fill lights, near and far (mm) and the ambient terms.
pub(crate) const EYE_FLOATS: usize = 36;

/// Bytes of the present pass's uniform: stereo mode, sRGB encoding flag, eye width and height
/// (px), 4 × u32.
pub(crate) const PRESENT_UNIFORM_BYTES: u64 = 16;

/// What sets one pipeline apart; the rest (triangle lists wound counter-clockwise, reversed Z
/// with `Greater`, no stencil) is the same for all of them.
pub(crate) struct PipelineSpec<'a> {
    /// For debuggers and validation messages.
    pub label: &'a str,
    /// The bind groups it reads.
    pub layout: &'a wgpu::PipelineLayout,
    /// The WGSL module holding both entry points.
    pub module: &'a wgpu::ShaderModule,
    /// Vertex shader entry point.
    pub vertex_entry: &'a str,
    /// Fragment shader entry point.
    pub fragment_entry: &'a str,
    /// Whether it reads mesh vertices ([`mesh::vertex_layout`]); otherwise it draws a
    /// full-screen triangle from the vertex index.
    pub mesh_vertices: bool,
    /// Skip back faces.
    pub cull_back_faces: bool,
    /// `None`: no depth test; `Some(write)`: test against [`DEPTH_FORMAT`], writing or not.
    pub depth_write: Option<bool>,
    /// The depth bias applied before the test (none for [`wgpu::DepthBiasState::default`]).
    pub depth_bias: wgpu::DepthBiasState,
    /// MSAA sample count.
    pub samples: u32,
    /// The colour targets, with their formats and blending.
    pub targets: &'a [Option<wgpu::ColorTargetState>],
}

/// Builds the pipeline `spec` describes.
pub(crate) fn build(device: &wgpu::Device, spec: &PipelineSpec) -> wgpu::RenderPipeline {
    let mesh_buffers = [Some(mesh::vertex_layout())];
    let buffers: &[Option<wgpu::VertexBufferLayout>] = if spec.mesh_vertices {
        &mesh_buffers
    } else {
        &[]
    };
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(spec.label),
        layout: Some(spec.layout),
        vertex: wgpu::VertexState {
            module: spec.module,
            entry_point: Some(spec.vertex_entry),
            compilation_options: wgpu::PipelineCompilationOptions::default(),
            buffers,
        },
        primitive: wgpu::PrimitiveState {
            front_face: wgpu::FrontFace::Ccw,
            cull_mode: spec.cull_back_faces.then_some(wgpu::Face::Back),
            ..wgpu::PrimitiveState::default()
        },
        depth_stencil: spec.depth_write.map(|write| wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(write),
            depth_compare: Some(wgpu::CompareFunction::Greater),
            stencil: wgpu::StencilState::default(),
            bias: spec.depth_bias,
        }),
        multisample: wgpu::MultisampleState {
            count: spec.samples,
            ..wgpu::MultisampleState::default()
        },
        fragment: Some(wgpu::FragmentState {
            module: spec.module,
            entry_point: Some(spec.fragment_entry),
            compilation_options: wgpu::PipelineCompilationOptions::default(),
            targets: spec.targets,
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// A single-sample pipeline drawing a full-screen triangle (`vs_fullscreen`) with fragment
/// entry `fragment_entry` of `module` into one `target`, reading the bind group `layout`.
pub(crate) fn fullscreen(
    device: &wgpu::Device,
    label: &str,
    module: &wgpu::ShaderModule,
    fragment_entry: &str,
    layout: &wgpu::BindGroupLayout,
    target: wgpu::ColorTargetState,
) -> wgpu::RenderPipeline {
    build(
        device,
        &PipelineSpec {
            label,
            layout: &pipeline_layout(device, label, &[layout]),
            module,
            vertex_entry: "vs_fullscreen",
            fragment_entry,
            mesh_vertices: false,
            cull_back_faces: false,
            depth_write: None,
            depth_bias: wgpu::DepthBiasState::default(),
            samples: 1,
            targets: &[Some(target)],
        },
    )
}

/// A pipeline layout of these bind groups (0, 1, …), no immediates.
fn pipeline_layout(
    device: &wgpu::Device,
    label: &str,
    groups: &[&wgpu::BindGroupLayout],
) -> wgpu::PipelineLayout {
    let groups: Vec<Option<&wgpu::BindGroupLayout>> = groups.iter().copied().map(Some).collect();
    device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &groups,
        immediate_size: 0,
    })
}

/// A uniform buffer of `size` bytes, written with `Queue::write_buffer`.
pub(crate) fn uniform_buffer(device: &wgpu::Device, label: &str, size: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

/// A uniform buffer at `binding`.
fn uniform_entry(binding: u32, visibility: wgpu::ShaderStages) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// A single-sample, non-filtered 2D float texture at `binding`, read by the fragment shader.
pub(crate) fn texture_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable: false },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

/// A bind group layout of these entries.
pub(crate) fn bind_group_layout(
    device: &wgpu::Device,
    label: &str,
    entries: &[wgpu::BindGroupLayoutEntry],
) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries,
    })
}

/// A bind group of one uniform buffer at binding 0.
pub(crate) fn uniform_bind_group(
    device: &wgpu::Device,
    label: &str,
    layout: &wgpu::BindGroupLayout,
    buffer: &wgpu::Buffer,
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout,
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: buffer.as_entire_binding(),
        }],
    })
}

/// The bind group layouts and pipelines of a renderer, built once.
pub(crate) struct Pipelines {
    /// Group 0 of the mesh pipelines: the per-eye uniform.
    pub eye_layout: wgpu::BindGroupLayout,
    /// Group 1 of the mesh pipelines: the per-mesh uniform.
    pub object_layout: wgpu::BindGroupLayout,
    /// The composite pass's resolved accumulation and revealage.
    pub composite_layout: wgpu::BindGroupLayout,
    /// The present pass's eye images and its uniform.
    pub present_layout: wgpu::BindGroupLayout,
    /// Opaque meshes into the MSAA colour and depth targets.
    pub opaque: wgpu::RenderPipeline,
    /// Transparent meshes into the OIT accumulation and revealage targets.
    pub transparent: wgpu::RenderPipeline,
    /// The OIT composite over an eye's resolved image.
    pub composite: wgpu::RenderPipeline,
    /// The eye images into the final target, laid out by stereo mode.
    pub present: wgpu::RenderPipeline,
}

impl Pipelines {
    /// Builds every layout and pipeline for `options` (whose MSAA count is 1 or 4).
    pub fn new(device: &wgpu::Device, options: &RendererOptions) -> Self {
        let vs_fs = wgpu::ShaderStages::VERTEX_FRAGMENT;
        let eye_layout = bind_group_layout(device, "clem eye", &[uniform_entry(0, vs_fs)]);
        let object_layout = bind_group_layout(device, "clem object", &[uniform_entry(0, vs_fs)]);
        let mesh_layout = pipeline_layout(device, "clem mesh", &[&eye_layout, &object_layout]);
        let module = device.create_shader_module(wgpu::include_wgsl!("shaders/mesh.wgsl"));
        let opaque = build(
            device,
            &PipelineSpec {
                label: "clem opaque",
                layout: &mesh_layout,
                module: &module,
                vertex_entry: "vs_main",
                fragment_entry: "fs_opaque",
                mesh_vertices: true,
                cull_back_faces: options.cull_back_faces,
                depth_write: Some(true),
                depth_bias: wgpu::DepthBiasState::default(),
                samples: options.msaa_samples,
                targets: &[Some(wgpu::ColorTargetState {
                    format: EYE_COLOUR_FORMAT,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            },
        );
        let transparent =
            oit::transparent_pipeline(device, &mesh_layout, &module, options.msaa_samples);
        let composite_layout = oit::composite_layout(device);
        let composite = oit::composite_pipeline(device, &composite_layout, EYE_COLOUR_FORMAT);
        let present_layout = bind_group_layout(
            device,
            "clem present",
            &[
                texture_entry(0),
                texture_entry(1),
                uniform_entry(2, wgpu::ShaderStages::FRAGMENT),
            ],
        );
        let present_module =
            device.create_shader_module(wgpu::include_wgsl!("shaders/present.wgsl"));
        let present = fullscreen(
            device,
            "clem present",
            &present_module,
            "fs_present",
            &present_layout,
            wgpu::ColorTargetState {
                format: options.target_format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            },
        );
        Self {
            eye_layout,
            object_layout,
            composite_layout,
            present_layout,
            opaque,
            transparent,
            composite,
            present,
        }
    }
}
