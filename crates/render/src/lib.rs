//! The wgpu renderer: lit tissue meshes, order-independent transparent skin, stereo, offscreen capture.
//!
//! Scene quantities are f64 millimetres in the patient frame (LPS: x to the patient's left,
//! y posterior, z superior); they become f32 only at the GPU boundary.
//!
//! # Pieces
//!
//! - [`Renderer`]: pipelines and meshes on a `wgpu::Device` the caller owns. Meshes per
//!   tissue ([`Renderer::add_mesh`]) with a [`Material`] (sRGB colour, opacity, visibility),
//!   live updates of a vertex sub-range ([`Renderer::update_vertices`]), a world transform
//!   per mesh ([`Renderer::set_transform`]) for the built-in needle and stylus tip
//!   ([`primitives`]).
//! - Lighting: two-sided Blinn-Phong with a headlight at the camera and a fill light from
//!   above-left; 4× MSAA.
//! - Transparency: every mesh with opacity < 1 goes through weighted blended OIT ([`oit`],
//!   McGuire & Bavoil 2013), so the skin can be made see-through over the vessels without
//!   sorting.
//! - [`Camera`] (orbit/pan/zoom, `front`/`oblique` presets), [`StereoMode`] and
//!   [`StereoRig`] (off-axis projection from the physical screen, real scale).
//! - [`OffscreenRenderer`]: its own headless device, frames as [`image::RgbaImage`], frame timing.
//!
//! # Embedding in egui (eframe with the wgpu backend)
//!
//! Draw into an offscreen texture and show it as a native egui texture:
//!
//! ```ignore
//! let rs = frame.wgpu_render_state().unwrap();           // eframe::egui_wgpu::RenderState
//! let mut renderer = Renderer::new(&rs.device, &rs.queue, wgpu::TextureFormat::Rgba8UnormSrgb);
//! let out = renderer.create_output_texture(w, h);        // recreate when the panel resizes
//! let id = rs.renderer.write().register_native_texture(&rs.device, out.view(), wgpu::FilterMode::Linear);
//! // each frame:
//! renderer.render(out.view(), &FrameDesc { width: w, height: h, ..desc })?;
//! ui.image(egui::load::SizedTexture::new(id, [w as f32 / ppp, h as f32 / ppp]));
//! ```
//!
//! After a resize, create a new output texture and call
//! `update_egui_texture_from_wgpu_texture(&device, out.view(), FilterMode::Linear, id)`.
//! Inside an `egui_wgpu::CallbackTrait::prepare`, [`Renderer::encode`] records into the
//! `egui_encoder` instead. The output texture is `Rgba8UnormSrgb`, which egui samples correctly.

pub mod camera;
mod error;
mod frame;
pub mod material;
mod mesh;
pub mod normals;
pub mod offscreen;
pub mod oit;
mod passes;
mod pipelines;
pub mod primitives;
pub mod quality;
mod renderer;
mod skin_upload;
pub mod stereo;
mod targets;

pub use camera::{Camera, ViewPreset};
pub use error::RenderError;
pub use frame::{DEFAULT_EYE_SEPARATION_MM, FrameDesc, FrameStats};
pub use material::Material;
pub use mesh::MeshHandle;
pub use normals::VertexNormals;
pub use offscreen::{FrameTiming, HeadlessGpu, OffscreenRenderer, headless_gpu, save_png};
pub use quality::{Quality, QualityChoice, is_cpu_adapter};
pub use renderer::{OutputTexture, Renderer, RendererOptions};
pub use skin_upload::{RUN_GAP, SkinUploader, UploadStats};
pub use stereo::{Eye, EyeView, StereoMode, StereoRig};

/// Re-exported so that callers name the same wgpu and image versions.
pub use {image, wgpu};

#[cfg(test)]
mod tests {
    fn send_sync<T: Send + Sync>() {}

    #[test]
    fn renderer_can_live_in_egui_callback_resources() {
        // egui_wgpu::CallbackResources holds `Send + Sync + 'static` values.
        send_sync::<crate::Renderer>();
        send_sync::<crate::OffscreenRenderer>();
    }
}
