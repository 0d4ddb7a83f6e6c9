//! The renderer: its options, the meshes' public operations, and recording a frame. The frame
//! description is in [`crate::frame`], the pipelines in [`crate::pipelines`], the meshes in
//! [`mesh_store`], the passes in [`crate::passes`].

mod mesh_store;

use crate::RenderError;
use crate::frame::{FrameDesc, FrameStats};
use crate::passes::{self, DrawLists, MeshPass};
use crate::pipelines::{self, EYE_FLOATS, PRESENT_UNIFORM_BYTES, Pipelines};
use crate::stereo::EyeView;
use crate::targets::Targets;
use mesh_store::MeshStore;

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
    pipelines: Pipelines,
    eye_uniforms: [wgpu::Buffer; 2],
    eye_bind_groups: [wgpu::BindGroup; 2],
    present_uniform: wgpu::Buffer,
    meshes: MeshStore,
    targets: Option<Targets>,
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
        let options = RendererOptions {
            msaa_samples: if options.msaa_samples == 1 { 1 } else { 4 },
            ..options
        };
        let pipelines = Pipelines::new(device, &options);
        let eye_bytes = (EYE_FLOATS * 4) as u64;
        let eye_uniforms = [
            pipelines::uniform_buffer(device, "clem eye 0", eye_bytes),
            pipelines::uniform_buffer(device, "clem eye 1", eye_bytes),
        ];
        let eye_bind_groups = eye_uniforms.each_ref().map(|buffer| {
            pipelines::uniform_bind_group(device, "clem eye", &pipelines.eye_layout, buffer)
        });
        let present_uniform =
            pipelines::uniform_buffer(device, "clem present", PRESENT_UNIFORM_BYTES);
        Self {
            device: device.clone(),
            queue: queue.clone(),
            options,
            pipelines,
            eye_uniforms,
            eye_bind_groups,
            present_uniform,
            meshes: MeshStore::default(),
            targets: None,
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

    /// What the last encoded frame drew.
    pub fn last_stats(&self) -> FrameStats {
        self.last_stats
    }

    // ----- drawing -----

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

    /// The intermediate targets in `slot` for eye images of `eye_size` px, made anew when
    /// there are none or of another size.
    fn sized_targets<'t>(
        slot: &'t mut Option<Targets>,
        device: &wgpu::Device,
        pipelines: &Pipelines,
        present_uniform: &wgpu::Buffer,
        samples: u32,
        eye_size: (u32, u32),
    ) -> &'t Targets {
        if slot
            .as_ref()
            .is_some_and(|t| (t.width, t.height) != eye_size)
        {
            *slot = None;
        }
        slot.get_or_insert_with(|| {
            Targets::new(
                device,
                eye_size,
                samples,
                &pipelines.composite_layout,
                &pipelines.present_layout,
                present_uniform,
            )
        })
    }

    /// Writes the uniforms of a frame: each eye's projection and lights, and the present
    /// pass's layout.
    fn write_uniforms(&self, desc: &FrameDesc, views: &[EyeView], eye_size: (u32, u32)) {
        let sphere = self.meshes.drawn_sphere();
        for (buffer, ev) in self.eye_uniforms.iter().zip(views) {
            let u = passes::eye_uniform(desc, ev, sphere);
            self.queue.write_buffer(buffer, 0, bytemuck::cast_slice(&u));
        }
        let present =
            passes::present_uniform(desc.stereo, self.options.target_format.is_srgb(), eye_size);
        self.queue
            .write_buffer(&self.present_uniform, 0, bytemuck::cast_slice(&present));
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
        let views = desc.eye_views();
        self.write_uniforms(desc, &views, eye_size);
        let targets = Self::sized_targets(
            &mut self.targets,
            &self.device,
            &self.pipelines,
            &self.present_uniform,
            self.options.msaa_samples,
            eye_size,
        );
        let lists = DrawLists::new(self.meshes.drawn());
        let background = passes::background(desc.background_srgb);
        let mut stats = FrameStats {
            eyes: views.len() as u32,
            transparent_meshes: lists.transparent.len() as u32,
            ..FrameStats::default()
        };
        let has_transparent = !lists.transparent.is_empty();
        for (colour, eye_bind_group) in targets
            .colour
            .iter()
            .zip(&self.eye_bind_groups)
            .take(views.len())
        {
            let opaque = MeshPass {
                pipeline: &self.pipelines.opaque,
                eye_bind_group,
                targets,
            };
            passes::opaque_pass(
                encoder,
                &opaque,
                colour,
                background,
                has_transparent,
                &lists.opaque,
                &mut stats,
            );
            if !has_transparent {
                continue;
            }
            let transparent = MeshPass {
                pipeline: &self.pipelines.transparent,
                ..opaque
            };
            passes::transparent_pass(encoder, &transparent, &lists.transparent, &mut stats);
            passes::fullscreen_pass(
                encoder,
                "clem OIT composite",
                colour.result(),
                None,
                &self.pipelines.composite,
                &targets.composite_bind_group,
            );
        }
        passes::fullscreen_pass(
            encoder,
            "clem present",
            target,
            Some(wgpu::Color::BLACK),
            &self.pipelines.present,
            &targets.present_bind_group,
        );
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
