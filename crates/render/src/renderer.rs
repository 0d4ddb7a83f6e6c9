//! The renderer: pipelines, the tissue meshes, and drawing a frame.

use crate::RenderError;
use crate::camera::Camera;
use crate::material::Material;
use crate::mesh::{self, GpuMesh, MeshHandle, OBJECT_FLOATS, VERTEX_STRIDE};
use crate::oit;
use crate::primitives;
use crate::stereo::{Eye, EyeView, StereoMode, StereoRig};
use crate::targets::{DEPTH_FORMAT, EYE_COLOUR_FORMAT, Targets};
use clem_geom::TriMesh;
use glam::{DMat4, DVec3};

/// Eye separation of the virtual rig used when a frame names no physical rig, mm.
pub const DEFAULT_EYE_SEPARATION_MM: f64 = 63.0;

/// Floats in the per-eye uniform (see `shaders/mesh.wgsl`).
const EYE_FLOATS: usize = 36;

/// How the renderer is built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RendererOptions {
    /// Format of the texture views [`Renderer::encode`] draws the finished frame into. sRGB
    /// formats get linear values (the hardware encodes); other formats get sRGB-encoded values.
    pub target_format: wgpu::TextureFormat,
    /// MSAA sample count, 4 (default) or 1.
    pub msaa_samples: u32,
    /// Skip back faces (clockwise seen from the eye) of opaque meshes: about half the raster
    /// work for closed, consistently wound meshes, but open meshes (a skin surface cut at the
    /// CT boundary) then show holes from behind. Off by default. Transparent meshes always
    /// draw both faces.
    pub cull_back_faces: bool,
}

impl Default for RendererOptions {
    fn default() -> Self {
        Self {
            target_format: wgpu::TextureFormat::Rgba8UnormSrgb,
            msaa_samples: 4,
            cull_back_faces: false,
        }
    }
}

/// One frame to draw: output size, camera, stereo layout, rig and background.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameDesc {
    /// Output width, px.
    pub width: u32,
    /// Output height, px.
    pub height: u32,
    /// The camera; its target is the stereo screen plane.
    pub camera: Camera,
    /// How the eyes are laid out.
    pub stereo: StereoMode,
    /// The physical screen and viewer for real-scale projection (used in every mode, mono
    /// included, with the centre eye): the eyes then sit at the rig's viewing distance from
    /// the target, so the camera's distance and field of view (and zoom) have no effect.
    /// `None`: a virtual rig fitted to the camera's distance and field of view
    /// ([`StereoRig::fitted`], [`DEFAULT_EYE_SEPARATION_MM`]): free zoom, not real scale.
    pub rig: Option<StereoRig>,
    /// Background colour, sRGB components in `[0, 1]`.
    pub background_srgb: [f32; 3],
}

impl FrameDesc {
    /// A mono frame of this size and camera on the default background.
    pub fn new(width: u32, height: u32, camera: Camera) -> Self {
        Self {
            width,
            height,
            camera,
            stereo: StereoMode::Mono,
            rig: None,
            background_srgb: [0.09, 0.1, 0.12],
        }
    }

    /// Width over height of the whole output (the display the rig describes).
    pub fn aspect(&self) -> f64 {
        f64::from(self.width.max(1)) / f64::from(self.height.max(1))
    }

    /// The rig in effect: the given one or the camera-fitted virtual one.
    pub fn effective_rig(&self) -> StereoRig {
        self.rig.unwrap_or_else(|| {
            StereoRig::fitted(&self.camera, self.aspect(), DEFAULT_EYE_SEPARATION_MM)
        })
    }

    /// The view of one eye.
    pub fn eye_view(&self, eye: Eye) -> EyeView {
        self.effective_rig().eye_view(&self.camera, eye)
    }

    /// The views of the eyes the stereo mode draws, in order (left first).
    pub fn eye_views(&self) -> Vec<EyeView> {
        let rig = self.effective_rig();
        self.stereo
            .eyes()
            .iter()
            .map(|&e| rig.eye_view(&self.camera, e))
            .collect()
    }

    /// Millimetres at the target (screen) plane per output pixel, vertically: for turning a
    /// mouse drag into [`Camera::pan`] in either the fitted or the physical rig.
    pub fn target_mm_per_px(&self) -> f64 {
        self.effective_rig().screen_height_mm / f64::from(self.height.max(1))
    }

    /// Size of each eye's image, px.
    pub fn eye_size(&self) -> (u32, u32) {
        self.stereo.eye_size(self.width, self.height)
    }
}

/// What the last frame drew.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameStats {
    /// Triangles submitted, summed over eyes.
    pub triangles: u64,
    /// Draw calls of meshes, summed over eyes.
    pub draw_calls: u32,
    /// Meshes drawn in the transparent pass (per eye).
    pub transparent_meshes: u32,
    /// Eyes drawn (1 mono, 2 stereo).
    pub eyes: u32,
}

/// A texture the renderer can draw into and egui (or anything else) can sample:
/// `RENDER_ATTACHMENT | TEXTURE_BINDING | COPY_SRC`, in the renderer's target format.
#[derive(Debug)]
pub struct OutputTexture {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
}

impl OutputTexture {
    /// The texture.
    pub fn texture(&self) -> &wgpu::Texture {
        &self.texture
    }
    /// A view of the whole texture, to pass to [`Renderer::encode`] and to register with egui.
    pub fn view(&self) -> &wgpu::TextureView {
        &self.view
    }
    /// Width, px.
    pub fn width(&self) -> u32 {
        self.texture.width()
    }
    /// Height, px.
    pub fn height(&self) -> u32 {
        self.texture.height()
    }
}

struct Slot {
    generation: u32,
    mesh: Option<GpuMesh>,
}

/// Draws lit tissue meshes with order-independent transparency, MSAA and stereo.
///
/// Build it on any wgpu device: [`Renderer::new`] takes the device, queue and the format of
/// the final target; [`crate::OffscreenRenderer`] makes a headless device itself. Each frame,
/// [`Renderer::encode`] records all passes into a command encoder the caller provides and
/// writes the finished image into a target view of `desc.width × desc.height` (for example an
/// [`OutputTexture`] that an egui window shows as a native texture); [`Renderer::render`] does
/// the same with its own encoder and submits.
///
/// Mesh and uniform uploads use `Queue::write_buffer`, which takes effect at the next
/// `Queue::submit`; encode at most one frame per submission.
pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    options: RendererOptions,
    object_layout: wgpu::BindGroupLayout,
    composite_layout: wgpu::BindGroupLayout,
    present_layout: wgpu::BindGroupLayout,
    opaque_pipeline: wgpu::RenderPipeline,
    transparent_pipeline: wgpu::RenderPipeline,
    composite_pipeline: wgpu::RenderPipeline,
    present_pipeline: wgpu::RenderPipeline,
    eye_uniforms: [wgpu::Buffer; 2],
    eye_bind_groups: [wgpu::BindGroup; 2],
    present_uniform: wgpu::Buffer,
    slots: Vec<Slot>,
    targets: Option<Targets>,
    scratch: Vec<[f32; 6]>,
    last_stats: FrameStats,
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("options", &self.options)
            .field("meshes", &self.mesh_count())
            .finish_non_exhaustive()
    }
}

fn uniform_buffer(device: &wgpu::Device, label: &str, size: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    })
}

fn uniform_layout(
    device: &wgpu::Device,
    label: &str,
    visibility: wgpu::ShaderStages,
) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries: &[wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        }],
    })
}

fn linear(c: [f32; 3]) -> [f64; 3] {
    c.map(|x| {
        f64::from(crate::material::srgb_to_linear(if x.is_nan() {
            0.0
        } else {
            x.clamp(0.0, 1.0)
        }))
    })
}

impl Renderer {
    /// A renderer drawing into views of `target_format`, with 4× MSAA.
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        target_format: wgpu::TextureFormat,
    ) -> Self {
        Self::with_options(
            device,
            queue,
            RendererOptions {
                target_format,
                ..RendererOptions::default()
            },
        )
    }

    /// A renderer with these options (an MSAA count other than 1 or 4 is taken as 4).
    pub fn with_options(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        options: RendererOptions,
    ) -> Self {
        let samples = if options.msaa_samples == 1 { 1 } else { 4 };
        let options = RendererOptions {
            msaa_samples: samples,
            ..options
        };
        let vs_fs = wgpu::ShaderStages::VERTEX_FRAGMENT;
        let eye_layout = uniform_layout(device, "clem eye", vs_fs);
        let object_layout = uniform_layout(device, "clem object", vs_fs);
        let mesh_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("clem mesh"),
            bind_group_layouts: &[Some(&eye_layout), Some(&object_layout)],
            immediate_size: 0,
        });
        let module = device.create_shader_module(wgpu::include_wgsl!("shaders/mesh.wgsl"));
        let buffers = [Some(mesh::vertex_layout())];
        let opaque_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("clem opaque"),
            layout: Some(&mesh_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                buffers: &buffers,
            },
            primitive: wgpu::PrimitiveState {
                front_face: wgpu::FrontFace::Ccw,
                cull_mode: options.cull_back_faces.then_some(wgpu::Face::Back),
                ..wgpu::PrimitiveState::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Greater),
                stencil: wgpu::StencilState::default(),
                bias: wgpu::DepthBiasState::default(),
            }),
            multisample: wgpu::MultisampleState {
                count: samples,
                ..wgpu::MultisampleState::default()
            },
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_opaque"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: EYE_COLOUR_FORMAT,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let transparent_pipeline =
            oit::transparent_pipeline(device, &mesh_layout, &module, DEPTH_FORMAT, samples);
        let composite_layout = oit::composite_layout(device);
        let composite_pipeline =
            oit::composite_pipeline(device, &composite_layout, EYE_COLOUR_FORMAT);

        let texture_entry = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable: false },
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: false,
            },
            count: None,
        };
        let present_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("clem present"),
            entries: &[
                texture_entry(0),
                texture_entry(1),
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
            ],
        });
        let present_module =
            device.create_shader_module(wgpu::include_wgsl!("shaders/present.wgsl"));
        let present_pipeline_layout =
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("clem present"),
                bind_group_layouts: &[Some(&present_layout)],
                immediate_size: 0,
            });
        let present_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("clem present"),
            layout: Some(&present_pipeline_layout),
            vertex: wgpu::VertexState {
                module: &present_module,
                entry_point: Some("vs_fullscreen"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &present_module,
                entry_point: Some("fs_present"),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: options.target_format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });

        let eye_size = (EYE_FLOATS * 4) as u64;
        let eye_uniforms = [
            uniform_buffer(device, "clem eye 0", eye_size),
            uniform_buffer(device, "clem eye 1", eye_size),
        ];
        let eye_bind_groups = [0, 1].map(|i| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("clem eye"),
                layout: &eye_layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: eye_uniforms[i].as_entire_binding(),
                }],
            })
        });
        let present_uniform = uniform_buffer(device, "clem present", 16);
        Self {
            device: device.clone(),
            queue: queue.clone(),
            options,
            object_layout,
            composite_layout,
            present_layout,
            opaque_pipeline,
            transparent_pipeline,
            composite_pipeline,
            present_pipeline,
            eye_uniforms,
            eye_bind_groups,
            present_uniform,
            slots: Vec::new(),
            targets: None,
            scratch: Vec::new(),
            last_stats: FrameStats::default(),
        }
    }

    /// The device the renderer draws with.
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The queue it submits to.
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// The options it was built with.
    pub fn options(&self) -> RendererOptions {
        self.options
    }

    /// A texture of the target format to draw frames into and to show (e.g. as an egui native
    /// texture). Sizes are clamped to 1..=the device's largest 2D texture.
    pub fn create_output_texture(&self, width: u32, height: u32) -> OutputTexture {
        let max = self.device.limits().max_texture_dimension_2d;
        let texture = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("clem output"),
            size: wgpu::Extent3d {
                width: width.clamp(1, max),
                height: height.clamp(1, max),
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: self.options.target_format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        OutputTexture { texture, view }
    }

    // ----- meshes -----

    /// Adds a mesh with area-weighted vertex normals ([`TriMesh::vertex_normals`]).
    pub fn add_mesh(
        &mut self,
        mesh: &TriMesh,
        material: Material,
    ) -> Result<MeshHandle, RenderError> {
        self.add_mesh_raw(
            mesh.positions(),
            &mesh.vertex_normals(),
            mesh.triangles(),
            material,
        )
    }

    /// Adds a mesh from positions (mm), per-vertex normals and triangles.
    pub fn add_mesh_raw(
        &mut self,
        positions: &[DVec3],
        normals: &[DVec3],
        triangles: &[[u32; 3]],
        material: Material,
    ) -> Result<MeshHandle, RenderError> {
        mesh::check_vertices(positions, normals)?;
        mesh::check_indices(triangles, positions.len())?;
        let max = self.device.limits().max_buffer_size;
        let vertex_bytes = positions.len() as u64 * VERTEX_STRIDE;
        let index_bytes = triangles.len() as u64 * 12;
        for bytes in [vertex_bytes, index_bytes] {
            if bytes > max {
                return Err(RenderError::MeshTooLarge { bytes, max });
            }
        }
        let index_count = u32::try_from(triangles.len() * 3).map_err(|_| {
            RenderError::BadVertices(format!("{} triangles are too many", triangles.len()))
        })?;
        let vertices = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("clem mesh vertices"),
            size: vertex_bytes.max(VERTEX_STRIDE),
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        mesh::pack_vertices(positions, normals, &mut self.scratch);
        if !self.scratch.is_empty() {
            self.queue
                .write_buffer(&vertices, 0, bytemuck::cast_slice(&self.scratch));
        }
        let indices = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("clem mesh indices"),
            size: index_bytes.max(12),
            usage: wgpu::BufferUsages::INDEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        if !triangles.is_empty() {
            self.queue
                .write_buffer(&indices, 0, bytemuck::cast_slice(triangles));
        }
        let material = material.sanitised();
        let world_from_model = DMat4::IDENTITY;
        let uniform = uniform_buffer(&self.device, "clem object", (OBJECT_FLOATS * 4) as u64);
        self.queue.write_buffer(
            &uniform,
            0,
            bytemuck::cast_slice(&mesh::object_uniform(&world_from_model, &material)),
        );
        let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("clem object"),
            layout: &self.object_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            }],
        });
        let gpu = GpuMesh {
            vertices,
            indices,
            index_count,
            vertex_count: positions.len() as u32,
            material,
            world_from_model,
            uniform,
            bind_group,
            bounds: mesh::bounds_of(positions),
        };
        let slot = match self.slots.iter().position(|s| s.mesh.is_none()) {
            Some(i) => i,
            None => {
                self.slots.push(Slot {
                    generation: 0,
                    mesh: None,
                });
                self.slots.len() - 1
            }
        };
        self.slots[slot].mesh = Some(gpu);
        Ok(MeshHandle {
            slot: slot as u32,
            generation: self.slots[slot].generation,
        })
    }

    /// Adds the built-in needle ([`primitives::needle_mesh`], unit length; place it with
    /// [`Renderer::set_transform`] and [`primitives::needle_transform`]).
    pub fn add_needle(
        &mut self,
        radius_mm: f64,
        material: Material,
    ) -> Result<MeshHandle, RenderError> {
        self.add_mesh(&primitives::needle_mesh(radius_mm, 24), material)
    }

    /// Adds the built-in stylus tip, a sphere of `radius_mm` about the origin; place it with
    /// [`Renderer::set_transform`]`(h, DMat4::from_translation(tip_mm))`.
    pub fn add_stylus_tip(
        &mut self,
        radius_mm: f64,
        material: Material,
    ) -> Result<MeshHandle, RenderError> {
        self.add_mesh(&primitives::sphere_mesh(radius_mm, 3), material)
    }

    fn get(&self, h: MeshHandle) -> Result<&GpuMesh, RenderError> {
        self.slots
            .get(h.slot as usize)
            .filter(|s| s.generation == h.generation)
            .and_then(|s| s.mesh.as_ref())
            .ok_or(RenderError::UnknownMesh(h.slot))
    }

    fn get_mut(&mut self, h: MeshHandle) -> Result<&mut GpuMesh, RenderError> {
        self.slots
            .get_mut(h.slot as usize)
            .filter(|s| s.generation == h.generation)
            .and_then(|s| s.mesh.as_mut())
            .ok_or(RenderError::UnknownMesh(h.slot))
    }

    /// Removes a mesh and frees its buffers; the handle becomes invalid.
    pub fn remove_mesh(&mut self, h: MeshHandle) -> Result<(), RenderError> {
        self.get(h)?;
        let slot = &mut self.slots[h.slot as usize];
        slot.mesh = None;
        slot.generation = slot.generation.wrapping_add(1);
        Ok(())
    }

    /// Number of meshes held.
    pub fn mesh_count(&self) -> usize {
        self.slots.iter().filter(|s| s.mesh.is_some()).count()
    }

    /// Number of vertices of a mesh.
    pub fn vertex_count(&self, h: MeshHandle) -> Result<usize, RenderError> {
        Ok(self.get(h)?.vertex_count as usize)
    }

    /// Overwrites vertices `first_vertex .. first_vertex + positions.len()` of a mesh with new
    /// positions (mm) and normals, uploading only that range (one `Queue::write_buffer`).
    /// [`VertexNormals`] computes the normals of a changed range.
    pub fn update_vertices(
        &mut self,
        h: MeshHandle,
        first_vertex: usize,
        positions: &[DVec3],
        normals: &[DVec3],
    ) -> Result<(), RenderError> {
        mesh::check_vertices(positions, normals)?;
        let count = self.get(h)?.vertex_count as usize;
        let end = first_vertex.checked_add(positions.len());
        if end.is_none_or(|e| e > count) {
            return Err(RenderError::BadVertices(format!(
                "range {first_vertex}..{first_vertex}+{} exceeds the mesh's {count} vertices",
                positions.len(),
            )));
        }
        if positions.is_empty() {
            return Ok(());
        }
        mesh::pack_vertices(positions, normals, &mut self.scratch);
        let gpu = self.get(h)?;
        self.queue.write_buffer(
            &gpu.vertices,
            first_vertex as u64 * VERTEX_STRIDE,
            bytemuck::cast_slice(&self.scratch),
        );
        let range_bounds = mesh::bounds_of(positions);
        let gpu = self.get_mut(h)?;
        gpu.bounds = match (gpu.bounds, range_bounds) {
            (Some((lo, hi)), Some((a, b))) => Some((lo.min(a), hi.max(b))),
            (b, None) | (None, b) => b,
        };
        Ok(())
    }

    fn write_object(&self, h: MeshHandle) -> Result<(), RenderError> {
        let gpu = self.get(h)?;
        self.queue.write_buffer(
            &gpu.uniform,
            0,
            bytemuck::cast_slice(&mesh::object_uniform(&gpu.world_from_model, &gpu.material)),
        );
        Ok(())
    }

    /// The material of a mesh.
    pub fn material(&self, h: MeshHandle) -> Result<Material, RenderError> {
        Ok(self.get(h)?.material)
    }

    /// Replaces the material of a mesh (takes effect at the next frame).
    pub fn set_material(&mut self, h: MeshHandle, material: Material) -> Result<(), RenderError> {
        self.get_mut(h)?.material = material.sanitised();
        self.write_object(h)
    }

    /// Shows or hides a mesh.
    pub fn set_visible(&mut self, h: MeshHandle, visible: bool) -> Result<(), RenderError> {
        let m = Material {
            visible,
            ..self.material(h)?
        };
        self.set_material(h, m)
    }

    /// Sets a mesh's opacity (clamped to `[0, 1]`); below 1 it is drawn in the transparent pass.
    pub fn set_opacity(&mut self, h: MeshHandle, opacity: f32) -> Result<(), RenderError> {
        let m = self.material(h)?.with_opacity(opacity);
        self.set_material(h, m)
    }

    /// Sets a mesh's base colour (sRGB).
    pub fn set_colour(&mut self, h: MeshHandle, colour_srgb: [f32; 3]) -> Result<(), RenderError> {
        let m = Material {
            colour_srgb,
            ..self.material(h)?
        };
        self.set_material(h, m)
    }

    /// Places a mesh in the world (default identity), e.g. the needle each frame with
    /// [`primitives::needle_transform`]. A non-finite matrix is refused.
    pub fn set_transform(
        &mut self,
        h: MeshHandle,
        world_from_model: DMat4,
    ) -> Result<(), RenderError> {
        if !world_from_model.is_finite() {
            return Err(RenderError::BadParameter {
                name: "world_from_model",
                value: f64::NAN,
                why: "all matrix entries must be finite",
            });
        }
        self.get_mut(h)?.world_from_model = world_from_model;
        self.write_object(h)
    }

    /// The world bounds `(min, max)` of the drawn meshes (conservative), `None` when nothing is drawn.
    pub fn scene_bounds(&self) -> Option<(DVec3, DVec3)> {
        self.drawn_bounds(|_| true)
    }

    fn drawn_bounds(&self, keep: impl Fn(&GpuMesh) -> bool) -> Option<(DVec3, DVec3)> {
        self.slots
            .iter()
            .filter_map(|s| s.mesh.as_ref())
            .filter(|m| m.is_drawn() && keep(m))
            .filter_map(GpuMesh::world_bounds)
            .reduce(|(a, b), (c, d)| (a.min(c), b.max(d)))
    }

    /// What the last encoded frame drew.
    pub fn last_stats(&self) -> FrameStats {
        self.last_stats
    }

    // ----- drawing -----

    fn scene_sphere(&self) -> Option<(DVec3, f64)> {
        let mut spheres = self
            .slots
            .iter()
            .filter_map(|s| s.mesh.as_ref())
            .filter(|m| m.is_drawn())
            .filter_map(GpuMesh::world_sphere);
        let first = spheres.next()?;
        // Grow a sphere to hold all spheres (Ritter-style merge).
        Some(spheres.fold(first, |(c, r), (c2, r2)| {
            let d = (c2 - c).length();
            if d + r2 <= r {
                (c, r)
            } else if d + r <= r2 {
                (c2, r2)
            } else {
                let nr = 0.5 * (d + r + r2);
                let nc = if d > 0.0 {
                    c + (c2 - c) * ((nr - r) / d)
                } else {
                    c
                };
                (nc, nr)
            }
        }))
    }

    fn eye_uniform(
        &self,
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

    fn validate(&self, desc: &FrameDesc) -> Result<(), RenderError> {
        let max = self.device.limits().max_texture_dimension_2d;
        if desc.width == 0 || desc.height == 0 || desc.width > max || desc.height > max {
            return Err(RenderError::BadSize {
                width: desc.width,
                height: desc.height,
                max,
            });
        }
        desc.camera.validate()?;
        desc.effective_rig().validate()
    }

    /// Records one frame into `encoder`, writing the finished image into `target` (a
    /// single-sample view of the renderer's target format, `desc.width × desc.height`).
    /// Submit the encoder before encoding another frame.
    pub fn encode(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        target: &wgpu::TextureView,
        desc: &FrameDesc,
    ) -> Result<FrameStats, RenderError> {
        self.validate(desc)?;
        let eye_size = desc.eye_size();
        let samples = self.options.msaa_samples;
        if self
            .targets
            .as_ref()
            .is_none_or(|t| (t.width, t.height) != eye_size)
        {
            self.targets = Some(Targets::new(
                &self.device,
                eye_size,
                samples,
                &self.composite_layout,
                &self.present_layout,
                &self.present_uniform,
            ));
        }
        let sphere = self.scene_sphere();
        let views = desc.eye_views();
        for (i, ev) in views.iter().enumerate() {
            let u = self.eye_uniform(desc, ev, sphere);
            self.queue
                .write_buffer(&self.eye_uniforms[i], 0, bytemuck::cast_slice(&u));
        }
        let mode = match desc.stereo {
            StereoMode::Mono => 0u32,
            StereoMode::Anaglyph => 1,
            StereoMode::SideBySide => 2,
            StereoMode::TopBottom => 3,
        };
        let encode_srgb = u32::from(!self.options.target_format.is_srgb());
        self.queue.write_buffer(
            &self.present_uniform,
            0,
            bytemuck::cast_slice(&[mode, encode_srgb, eye_size.0, eye_size.1]),
        );

        let [br, bg, bb] = linear(desc.background_srgb);
        let background = wgpu::Color {
            r: br,
            g: bg,
            b: bb,
            a: 1.0,
        };
        let meshes: Vec<&GpuMesh> = self
            .slots
            .iter()
            .filter_map(|s| s.mesh.as_ref())
            .filter(|m| m.is_drawn())
            .collect();
        let transparent: Vec<&GpuMesh> = meshes
            .iter()
            .copied()
            .filter(|m| m.material.is_transparent())
            .collect();
        let opaque: Vec<&GpuMesh> = meshes
            .iter()
            .copied()
            .filter(|m| !m.material.is_transparent())
            .collect();
        let mut stats = FrameStats {
            eyes: views.len() as u32,
            transparent_meshes: transparent.len() as u32,
            ..FrameStats::default()
        };
        // Invariant: targets were created above.
        let Some(targets) = self.targets.as_ref() else {
            return Ok(stats);
        };
        for i in 0..views.len() {
            let colour = &targets.colour[i];
            {
                let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("clem opaque"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: &colour.draw,
                        depth_slice: None,
                        resolve_target: colour.resolve.as_ref(),
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(background),
                            store: if colour.resolve.is_some() {
                                wgpu::StoreOp::Discard
                            } else {
                                wgpu::StoreOp::Store
                            },
                        },
                    })],
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: &targets.depth,
                        depth_ops: Some(wgpu::Operations {
                            load: wgpu::LoadOp::Clear(0.0),
                            store: if transparent.is_empty() {
                                wgpu::StoreOp::Discard
                            } else {
                                wgpu::StoreOp::Store
                            },
                        }),
                        stencil_ops: None,
                    }),
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                pass.set_pipeline(&self.opaque_pipeline);
                pass.set_bind_group(0, &self.eye_bind_groups[i], &[]);
                for m in &opaque {
                    draw_mesh(&mut pass, m, &mut stats);
                }
            }
            if transparent.is_empty() {
                continue;
            }
            {
                let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("clem transparent"),
                    color_attachments: &[
                        Some(wgpu::RenderPassColorAttachment {
                            view: &targets.accum.draw,
                            depth_slice: None,
                            resolve_target: targets.accum.resolve.as_ref(),
                            ops: wgpu::Operations {
                                load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                                store: wgpu::StoreOp::Store,
                            },
                        }),
                        Some(wgpu::RenderPassColorAttachment {
                            view: &targets.reveal.draw,
                            depth_slice: None,
                            resolve_target: targets.reveal.resolve.as_ref(),
                            ops: wgpu::Operations {
                                load: wgpu::LoadOp::Clear(wgpu::Color::WHITE),
                                store: wgpu::StoreOp::Store,
                            },
                        }),
                    ],
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: &targets.depth,
                        depth_ops: Some(wgpu::Operations {
                            load: wgpu::LoadOp::Load,
                            store: wgpu::StoreOp::Discard,
                        }),
                        stencil_ops: None,
                    }),
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                pass.set_pipeline(&self.transparent_pipeline);
                pass.set_bind_group(0, &self.eye_bind_groups[i], &[]);
                for m in &transparent {
                    draw_mesh(&mut pass, m, &mut stats);
                }
            }
            {
                let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("clem OIT composite"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: colour.result(),
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Load,
                            store: wgpu::StoreOp::Store,
                        },
                    })],
                    depth_stencil_attachment: None,
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                pass.set_pipeline(&self.composite_pipeline);
                pass.set_bind_group(0, &targets.composite_bind_group, &[]);
                pass.draw(0..3, 0..1);
            }
        }
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("clem present"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: target,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.present_pipeline);
            pass.set_bind_group(0, &targets.present_bind_group, &[]);
            pass.draw(0..3, 0..1);
        }
        self.last_stats = stats;
        Ok(stats)
    }

    /// Encodes one frame into `target` with its own encoder and submits it.
    pub fn render(
        &mut self,
        target: &wgpu::TextureView,
        desc: &FrameDesc,
    ) -> Result<(FrameStats, wgpu::SubmissionIndex), RenderError> {
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("clem frame"),
            });
        let stats = self.encode(&mut encoder, target, desc)?;
        let index = self.queue.submit([encoder.finish()]);
        Ok((stats, index))
    }
}

fn draw_mesh(pass: &mut wgpu::RenderPass<'_>, m: &GpuMesh, stats: &mut FrameStats) {
    pass.set_bind_group(1, &m.bind_group, &[]);
    pass.set_vertex_buffer(0, m.vertices.slice(..));
    pass.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
    pass.draw_indexed(0..m.index_count, 0, 0..1);
    stats.triangles += u64::from(m.index_count / 3);
    stats.draw_calls += 1;
}
