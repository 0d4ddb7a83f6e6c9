//! Headless rendering: a device of its own, frames captured to images, frame timing.

use crate::RenderError;
use crate::frame::{FrameDesc, FrameStats};
use crate::quality::{Quality, QualityChoice};
use crate::renderer::{OutputTexture, Renderer, RendererOptions};
use image::RgbaImage;
use std::path::Path;
use std::time::{Duration, Instant};

/// A wgpu device made without a window.
#[derive(Debug, Clone)]
pub struct HeadlessGpu {
    /// The adapter (name, backend, driver): on a machine without a GPU, Mesa's lavapipe
    /// (Vulkan) or llvmpipe (GL).
    pub adapter_info: wgpu::AdapterInfo,
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
}

fn backend_names(backends: wgpu::Backends) -> String {
    let names: Vec<&str> = [
        (wgpu::Backends::VULKAN, "Vulkan"),
        (wgpu::Backends::GL, "GL"),
        (wgpu::Backends::METAL, "Metal"),
        (wgpu::Backends::DX12, "DX12"),
    ]
    .iter()
    .filter(|(b, _)| {
        backends.contains(*b) && wgpu::Instance::enabled_backend_features().contains(*b)
    })
    .map(|&(_, n)| n)
    .collect();
    if names.is_empty() {
        "no backend: WGPU_BACKEND names none built into this program".to_owned()
    } else {
        names.join(", ")
    }
}

/// Creates a device without a window: the best adapter wgpu finds (a real GPU when there is
/// one, otherwise a software rasteriser), with the adapter's own limits. `WGPU_BACKEND`
/// (e.g. `vulkan`, `gl`) and `WGPU_ADAPTER_NAME` narrow the choice.
pub fn headless_gpu() -> Result<HeadlessGpu, RenderError> {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    if wgpu::Backends::from_env().is_none() {
        desc.backends = wgpu::Backends::VULKAN
            | wgpu::Backends::GL
            | wgpu::Backends::METAL
            | wgpu::Backends::DX12;
    }
    let backends = desc.backends;
    let instance = wgpu::Instance::new(desc);
    let adapter = match pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter: false,
        compatible_surface: None,
        apply_limit_buckets: false,
    })) {
        Ok(a) => a,
        Err(_) => pollster::block_on(instance.enumerate_adapters(backends))
            .into_iter()
            .next()
            .ok_or_else(|| RenderError::NoAdapter {
                backends: backend_names(backends),
            })?,
    };
    let adapter_info = adapter.get_info();
    let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("clem headless"),
        required_features: wgpu::Features::empty(),
        required_limits: adapter.limits(),
        ..wgpu::DeviceDescriptor::default()
    }))
    .map_err(|e| RenderError::NoDevice {
        adapter: format!("{} ({:?})", adapter_info.name, adapter_info.backend),
        message: e.to_string(),
    })?;
    Ok(HeadlessGpu {
        adapter_info,
        device,
        queue,
    })
}

/// How long one frame took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameTiming {
    /// CPU time to record the frame (uniform writes and command encoding).
    pub encode: Duration,
    /// From submit until the device finished the frame (on a software rasteriser: the drawing).
    pub gpu: Duration,
    /// What was drawn.
    pub stats: FrameStats,
}

impl FrameTiming {
    /// Encode plus GPU time.
    pub fn total(&self) -> Duration {
        self.encode + self.gpu
    }

    /// Frames per second at this frame time.
    pub fn fps(&self) -> f64 {
        1.0 / self.total().as_secs_f64().max(1e-9)
    }
}

struct Readback {
    output: OutputTexture,
    buffer: wgpu::Buffer,
    padded_row_bytes: u32,
}

/// A [`Renderer`] on its own headless device that captures frames as [`RgbaImage`]s: for
/// tests, `clem render` and benchmarks. It dereferences to the [`Renderer`] for meshes.
pub struct OffscreenRenderer {
    renderer: Renderer,
    adapter_info: wgpu::AdapterInfo,
    readback: Option<Readback>,
}

impl std::fmt::Debug for OffscreenRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OffscreenRenderer")
            .field("adapter", &self.adapter_info.name)
            .field("backend", &self.adapter_info.backend)
            .field("renderer", &self.renderer)
            .finish_non_exhaustive()
    }
}

impl std::ops::Deref for OffscreenRenderer {
    type Target = Renderer;
    fn deref(&self) -> &Renderer {
        &self.renderer
    }
}

impl std::ops::DerefMut for OffscreenRenderer {
    fn deref_mut(&mut self) -> &mut Renderer {
        &mut self.renderer
    }
}

impl OffscreenRenderer {
    /// Makes a headless device ([`headless_gpu`]) and a 4× MSAA renderer on it.
    pub fn new() -> Result<Self, RenderError> {
        Self::with_msaa(4)
    }

    /// The same with another MSAA sample count (1 or 4).
    pub fn with_msaa(msaa_samples: u32) -> Result<Self, RenderError> {
        Self::from_gpu(
            &headless_gpu()?,
            RendererOptions {
                msaa_samples,
                ..RendererOptions::default()
            },
        )
    }

    /// A renderer on a headless device at the quality `choice` gives on its adapter
    /// ([`Quality::resolve`]), and that quality.
    pub fn with_quality(choice: QualityChoice) -> Result<(Self, Quality), RenderError> {
        let gpu = headless_gpu()?;
        let quality = Quality::resolve(choice, &gpu.adapter_info);
        let options = quality.renderer_options(RendererOptions::default().target_format);
        let renderer = Self::from_gpu(&gpu, options)?;
        Ok((renderer, quality))
    }

    /// A renderer on an existing device. The target format must be `Rgba8UnormSrgb` (the
    /// default) or `Rgba8Unorm`; either way the images hold sRGB-encoded RGBA8.
    pub fn from_gpu(gpu: &HeadlessGpu, options: RendererOptions) -> Result<Self, RenderError> {
        use wgpu::TextureFormat::{Rgba8Unorm, Rgba8UnormSrgb};
        if !matches!(options.target_format, Rgba8Unorm | Rgba8UnormSrgb) {
            return Err(RenderError::BadParameter {
                name: "offscreen target_format",
                value: f64::NAN,
                why: "offscreen capture reads back Rgba8UnormSrgb or Rgba8Unorm only",
            });
        }
        Ok(Self {
            renderer: Renderer::with_options(&gpu.device, &gpu.queue, options),
            adapter_info: gpu.adapter_info.clone(),
            readback: None,
        })
    }

    /// The adapter in use (name, backend, driver).
    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.adapter_info
    }

    /// One line naming the adapter, e.g. "llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan)".
    pub fn adapter_summary(&self) -> String {
        format!(
            "{} ({:?})",
            self.adapter_info.name, self.adapter_info.backend
        )
    }

    fn ensure_readback(&mut self, width: u32, height: u32) {
        if self
            .readback
            .as_ref()
            .is_some_and(|r| (r.output.width(), r.output.height()) == (width, height))
        {
            return;
        }
        let output = self.renderer.create_output_texture(width, height);
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded_row_bytes = (4 * width).div_ceil(align) * align;
        let buffer = self
            .renderer
            .device()
            .create_buffer(&wgpu::BufferDescriptor {
                label: Some("clem readback"),
                size: u64::from(padded_row_bytes) * u64::from(height),
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            });
        self.readback = Some(Readback {
            output,
            buffer,
            padded_row_bytes,
        });
    }

    fn wait(&self, action: &'static str) -> Result<(), RenderError> {
        self.renderer
            .device()
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| RenderError::Gpu {
                action,
                message: e.to_string(),
            })
    }

    /// Waits until the device has finished all submitted work (e.g. vertex uploads).
    pub fn wait_idle(&self) -> Result<(), RenderError> {
        self.renderer.queue().submit([]);
        self.wait("waiting for the device")
    }

    /// Renders one frame and reads it back as an sRGB RGBA image of `desc.width × desc.height`.
    pub fn render_image(&mut self, desc: &FrameDesc) -> Result<RgbaImage, RenderError> {
        let (width, height) = (desc.width, desc.height);
        let device = self.renderer.device().clone();
        let oom_scope = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        self.ensure_readback(width.max(1), height.max(1));
        let Some(rb) = self.readback.as_ref() else {
            return Err(RenderError::Readback("no readback buffer".to_owned()));
        };
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("clem offscreen frame"),
        });
        self.renderer.encode(&mut encoder, rb.output.view(), desc)?;
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: rb.output.texture(),
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &rb.buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(rb.padded_row_bytes),
                    rows_per_image: Some(height),
                },
            },
            wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
        );
        self.renderer.queue().submit([encoder.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        rb.buffer
            .slice(..)
            .map_async(wgpu::MapMode::Read, move |r| {
                // The receiver waits below; a send error only means it gave up.
                let _ = tx.send(r);
            });
        self.wait("rendering a frame")?;
        let errors = [scope.pop(), oom_scope.pop()].map(pollster::block_on);
        if let Some(e) = errors.into_iter().flatten().next() {
            return Err(RenderError::Gpu {
                action: "rendering a frame",
                message: e.to_string(),
            });
        }
        match rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(RenderError::Readback(e.to_string())),
            Err(e) => return Err(RenderError::Readback(e.to_string())),
        }
        let row = 4 * width as usize;
        let mut pixels = Vec::with_capacity(row * height as usize);
        {
            let view = rb
                .buffer
                .slice(..)
                .get_mapped_range()
                .map_err(|e| RenderError::Readback(e.to_string()))?;
            for y in 0..height as usize {
                let start = y * rb.padded_row_bytes as usize;
                pixels.extend_from_slice(&view[start..start + row]);
            }
        }
        rb.buffer.unmap();
        RgbaImage::from_raw(width, height, pixels)
            .ok_or_else(|| RenderError::Readback("pixel buffer has the wrong length".to_owned()))
    }

    /// Renders one frame without reading it back and waits for the device: the frame time.
    pub fn render_timed(&mut self, desc: &FrameDesc) -> Result<FrameTiming, RenderError> {
        self.ensure_readback(desc.width.max(1), desc.height.max(1));
        let Some(rb) = self.readback.as_ref() else {
            return Err(RenderError::Readback("no readback buffer".to_owned()));
        };
        let start = Instant::now();
        let mut encoder =
            self.renderer
                .device()
                .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("clem timed frame"),
                });
        let stats = self.renderer.encode(&mut encoder, rb.output.view(), desc)?;
        let buffer = encoder.finish();
        let encoded = Instant::now();
        self.renderer.queue().submit([buffer]);
        self.wait("rendering a frame")?;
        Ok(FrameTiming {
            encode: encoded - start,
            gpu: encoded.elapsed(),
            stats,
        })
    }
}

/// Writes an image as PNG.
pub fn save_png(image: &RgbaImage, path: &Path) -> Result<(), RenderError> {
    image
        .save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| RenderError::Image {
            path: path.display().to_string(),
            message: e.to_string(),
        })
}
