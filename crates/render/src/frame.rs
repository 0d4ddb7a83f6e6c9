//! The description of a frame: what it draws (size, camera, stereo layout, rig, background)
//! and what it drew ([`FrameStats`]).

use crate::camera::Camera;
use crate::stereo::{Eye, EyeView, StereoMode, StereoRig};

/// Eye separation of the virtual rig used when a frame names no physical rig, mm.
pub const DEFAULT_EYE_SEPARATION_MM: f64 = 63.0;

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
