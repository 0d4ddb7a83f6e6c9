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
//! - Transparency: every mesh with opacity < 1 goes through weighted blended OIT (the `oit` module,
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
//!
//! # Example
//!
//! A skin-coloured ball rendered offscreen (on Mesa's lavapipe where there is no GPU) and
//! read back as pixels:
//!
//! ```
//! use clem_geom::DVec3;
//! use clem_render::primitives::uv_sphere_mesh;
//! use clem_render::{Camera, FrameDesc, Material, OffscreenRenderer};
//!
//! let mut renderer = OffscreenRenderer::new()?;
//! let ball = uv_sphere_mesh(DVec3::ZERO, 60.0, 24, 48)?;
//! renderer.add_mesh(&ball, Material::opaque([0.92, 0.74, 0.64]))?;
//! let (lo, hi) = renderer.scene_bounds().expect("one mesh");
//! let desc = FrameDesc::new(160, 120, Camera::front(lo, hi, 160.0 / 120.0));
//! let image = renderer.render_image(&desc)?;
//! let [r, _, b, _] = image.get_pixel(80, 60).0;
//! assert!(r > b + 30, "skin in the middle: {r} vs {b}");
//! assert_ne!(image.get_pixel(0, 0).0, image.get_pixel(80, 60).0, "background in the corner");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod camera;
mod error;
mod frame;
mod material;
mod mesh;
mod normals;
mod offscreen;
mod oit;
mod passes;
mod pipelines;
pub mod primitives;
mod quality;
mod renderer;
mod skin_upload;
mod stereo;
mod targets;

pub use camera::{Camera, ViewPreset};
pub use error::RenderError;
pub use frame::{DEFAULT_EYE_SEPARATION_MM, FrameDesc, FrameStats};
pub use material::{Material, linear_to_srgb, palette, srgb_to_linear};
pub use mesh::MeshHandle;
pub use normals::VertexNormals;
pub use offscreen::{FrameTiming, HeadlessGpu, OffscreenRenderer, headless_gpu, save_png};
pub use quality::{
    LIGHT_RELATIVE_ERROR, LIGHT_TISSUE_TRIANGLES, Quality, QualityChoice, is_cpu_adapter,
};
pub use renderer::{OutputTexture, Renderer, RendererOptions};
pub use skin_upload::{RUN_GAP, SkinUploader, UploadStats};
pub use stereo::{Eye, EyeView, StereoMode, StereoRig, off_axis_projection};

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
