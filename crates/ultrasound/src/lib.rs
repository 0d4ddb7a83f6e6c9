//! A simulated B-mode ultrasound probe over clem's scenes that images the deformation: the
//! probe's press compresses the tissue and collapses the vein while the artery holds and
//! pulses, and a needle tents the vein's wall before it gives way.
//!
//! - [`UltrasoundScene`]: a scene's tissues indexed for ray casts; [`UltrasoundScene::place_probe`]
//!   puts the probe on the skin ([`ProbePose`]) for a short-axis, long-axis or needle plane
//!   ([`ProbePlane`]); [`UltrasoundScene::render`] makes a [`Frame`] (grey pixels, the tissue
//!   under each pixel, the structures crossed with their areas, the needle tip's pixel).
//! - [`acoustics`]: impedance, attenuation and echogenicity per tissue, with sources.
//! - [`speckle`]: Rayleigh speckle fixed to the tissue's undeformed coordinates.
//! - [`press`]: the probe's force from the skin model, the pressure passed down, the tissue's
//!   compression and the vessels' tube law (Shapiro 1977).
//! - [`bmode`]: the scan-line renderer (interfaces, shadowing, the pleura's reverberations,
//!   posterior enhancement, the needle, TGC and gain) — its docs say how.
//! - [`bench_frames`]: the headline timing for `clem bench`.
//!
//! Physics free of GUI: no window, no GPU; frames are CPU-rendered with rayon over scan lines.

pub mod acoustics;
pub mod bmode;
mod error;
pub mod press;
pub mod probe;
pub mod speckle;

pub use bmode::{
    Frame, FrameRequest, Imaging, NO_TISSUE, NeedleState, Structure, UltrasoundScene, VeinWall,
    VesselState,
};
pub use error::UltrasoundError;
pub use probe::{ProbePlane, ProbePose};

/// Timing of frames of `size × size` pixels on `scene` at its insertion site (short axis,
/// 8 mm press): the median over `repeats` frames (after one warm-up frame), ms.
pub fn bench_frames(
    scene: &UltrasoundScene,
    at_mm: glam::DVec3,
    size: u32,
    repeats: usize,
) -> Result<f64, UltrasoundError> {
    let pose = scene.place_probe(at_mm, ProbePlane::Short, None)?;
    let req = FrameRequest {
        pose,
        press_mm: 8.0,
        needle: None,
        time_s: 0.0,
        imaging: Imaging {
            width_px: size,
            height_px: size,
            ..Imaging::default()
        },
    };
    let mut last = Ok(());
    let median = clem_geom::timing::median_time(repeats, |_| {
        last = scene.render(&req).map(|frame| {
            std::hint::black_box(frame);
        });
    });
    last?;
    Ok(clem_geom::timing::ms(median))
}
