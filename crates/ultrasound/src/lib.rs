//! A simulated B-mode ultrasound probe over clem's scenes that images the deformation: the
//! probe's press compresses the tissue and collapses the vein while the artery holds and
//! pulses, and a needle tents the vein's wall before it gives way.
//!
//! - [`UltrasoundScene`]: a scene's tissues indexed for ray casts; [`UltrasoundScene::place_probe`]
//!   puts the probe on the skin ([`ProbePose`]) for a short-axis, long-axis or needle plane
//!   ([`ProbePlane`]); [`UltrasoundScene::render`] makes a [`Frame`] (grey pixels, the tissue
//!   under each pixel, the structures crossed with their areas, the needle tip's pixel).
//! - [`Imaging`]: the imaging settings, and the beam's widths ([`ELEVATION_SIGMA_MM`]).
//! - [`ProbePose`]: where the probe sits on the skin and which plane ([`ProbePlane`]) it images.
//! - [`acoustics`]: impedance, attenuation and echogenicity per tissue, with sources.
//! - [`speckle`]: Rayleigh speckle fixed to the tissue's undeformed coordinates.
//! - [`press`]: the probe's force from the skin model, the pressure passed down, the tissue's
//!   compression, the vessels' tube law (Shapiro 1977) and their collapse.
//! - [`UltrasoundScene`]: the scan-line renderer (interfaces, shadowing, the pleura's
//!   reverberations, posterior enhancement, the needle, TGC and gain) — its docs say how.
//! - `bench_frames` (feature `bench`): the headline timing for `clem bench`.
//!
//! Physics free of GUI: no window, no GPU; frames are CPU-rendered with rayon over scan lines.
//!
//! # Example
//!
//! A frame across a vein under a flat skin: a skin sheet (the body below it) and a vein, a
//! tube of 5 mm radius 15 mm deep, with the probe on the skin over it imaging its short
//! axis.
//!
//! ```
//! use clem_geom::{DVec3, TriMesh};
//! use clem_scene::{Scene, Tissue, TissueRole};
//! use clem_ultrasound::{FrameRequest, Imaging, ProbePlane, UltrasoundScene};
//!
//! // The skin: 100 mm × 100 mm in the plane z = 0, its outward normal +z.
//! let skin = TriMesh::planar_grid(21, 21, 5.0)?;
//! // The vein: rings of 24 points every 2.5 mm along x, around the axis y = 50, z = -15.
//! let (rings, sides) = (41u32, 24u32);
//! let positions = (0..rings)
//!     .flat_map(|i| {
//!         (0..sides).map(move |k| {
//!             let a = std::f64::consts::TAU * f64::from(k) / f64::from(sides);
//!             DVec3::new(2.5 * f64::from(i), 50.0 + 5.0 * a.cos(), -15.0 + 5.0 * a.sin())
//!         })
//!     })
//!     .collect();
//! let v = move |i: u32, k: u32| i * sides + k % sides;
//! let triangles = (0..rings - 1)
//!     .flat_map(|i| {
//!         (0..sides).flat_map(move |k| {
//!             [[v(i, k), v(i + 1, k), v(i, k + 1)], [v(i, k + 1), v(i + 1, k), v(i + 1, k + 1)]]
//!         })
//!     })
//!     .collect();
//! let scene = Scene {
//!     name: "sheet and vein".to_owned(),
//!     tissues: vec![
//!         Tissue::new("skin", TissueRole::Skin, skin),
//!         Tissue::new("vein", TissueRole::Vein, TriMesh::new(positions, triangles)?),
//!     ],
//!     landmarks: Vec::new(),
//! };
//!
//! let us = UltrasoundScene::new(&scene)?;
//! let pose = us.place_probe(DVec3::new(51.0, 50.0, 0.0), ProbePlane::Short, None)?;
//! let frame = us.render(&FrameRequest {
//!     pose,
//!     press_mm: 0.0,
//!     needle: None,
//!     time_s: 0.0,
//!     imaging: Imaging {
//!         width_px: 128,
//!         height_px: 128,
//!         ..Imaging::default()
//!     },
//! })?;
//!
//! assert_eq!((frame.width, frame.height), (128, 128));
//! assert_eq!(frame.pixels.len(), 128 * 128);
//! // The vein is cut across: about the 24-gon's 77.6 mm² (π 5² = 78.5 mm²), 15 mm deep.
//! let vein = frame.structure("vein").ok_or("the vein is not in the frame")?;
//! assert!((vein.area_mm2 - 77.6).abs() < 5.0, "{} mm²", vein.area_mm2);
//! assert!((vein.centre_px[1] * frame.mm_per_px - 15.0).abs() < 0.5);
//! // Its lumen is anechoic: darker than the tissue beside it.
//! let [cx, cy] = vein.centre_px.map(|c| c as u32);
//! assert!(frame.pixel(cx, cy) < frame.pixel(cx + 20, cy));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod acoustics;
mod bmode;
mod echo;
mod error;
mod imaging;
mod lines;
pub mod press;
mod probe;
pub mod speckle;

pub use bmode::{
    Frame, FrameRequest, MAX_PRESS_MM, NO_TISSUE, NeedleState, Structure, UltrasoundScene,
    VeinWall, VesselState,
};
pub use error::UltrasoundError;
pub use imaging::{ELEVATION_SIGMA_MM, Imaging};
pub use probe::{MAX_OFF_SKIN_MM, ProbePlane, ProbePose, VESSEL_FRAME_RADIUS_MM};

/// Timing of frames of `size × size` pixels on `scene` at its insertion site (short axis,
/// 8 mm press): the median over `repeats` frames (after one warm-up frame), ms.
#[cfg(feature = "bench")]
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
