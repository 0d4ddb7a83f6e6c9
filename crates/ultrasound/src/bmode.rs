//! The B-mode frame: scan lines from the probe face through the scene's tissues.
//!
//! Per frame, each scan line (one per image column inside the aperture, a linear array) is
//! cast once against every tissue mesh; the crossings give the line's media in order of
//! depth (the highest-priority tissue containing a point wins, as for the needle: vessels,
//! bone, lung, muscle, fat, skin). The line is cast in the *undeformed* tissue: the probe's
//! press moves material only along the beam ([`crate::press`]), so the pressed line is the
//! same straight line with its depths remapped, and the vessels' collapse is an affine map
//! of their cross-section, so a collapsed vessel is the rest mesh cast along a mapped line.
//! Then each pixel, walking down the line:
//!
//! - diffuse echo: the medium's echogenicity times the speckle of the undeformed point
//!   ([`crate::speckle`]), attenuated by the round trip through the media above
//!   (dB/cm/MHz × f × path, [`crate::acoustics`]) and each interface's transmission;
//! - specular echoes at interfaces, `|r| = |Z2 − Z1|/(Z2 + Z1)` times `cos²` of the incidence
//!   angle, drawn with the pulse's axial extent: bone's surface is bright and everything under
//!   it is lost (20 dB/cm/MHz), the pleura is bright and the lung beneath is replaced by its
//!   reverberations with the probe face (A-lines at multiples of the pleura's depth), a
//!   vessel's lumen is anechoic and the tissue under it brighter (blood attenuates less than
//!   the time-gain compensation assumes: posterior enhancement);
//! - the needle: its shaft a bright line where it lies within the elevation beam, with a
//!   ring-down tail under it, and its tip a bright spot;
//! - time-gain compensation (the nominal soft-tissue attenuation, undone with depth), the
//!   gain, and log compression into 8 bits over the dynamic range.

use crate::UltrasoundError;
use crate::acoustics::{Medium, STEEL_IMPEDANCE_MRAYL, reflection};
use crate::press::{
    ARTERIAL_MEAN_MMHG, ARTERIAL_PULSE_MMHG, ARTERY_KP_MMHG, FLOOR_MAX_MM, HEART_RATE_HZ,
    LineCompression, ProbeMaterial, VEIN_KP_MMHG, VENOUS_PRESSURE_MMHG, area_ratio,
};
use crate::probe::{ProbePlane, ProbePose, skin_point, tube_frame};
use crate::speckle::{septa, speckle};
use clem_geom::{DVec3, RayCaster, RayHit, TriMesh};
use clem_scene::{Scene, TissueRole};
use clem_sim::layers::{Layers, TissueIndex};
use clem_sim::tissue::NeedleModel;
use rayon::prelude::*;

/// The scan starts this far behind the rest face (outside the body), mm, so that every tissue
/// is entered from outside along the line.
const START_BACK_MM: f64 = 30.0;

/// Gain of a specular interface over the diffuse echo of muscle (chosen: a fat/muscle
/// interface, |r| = 0.10, shows about 10 dB over the muscle's speckle, as fascia does).
const SPECULAR_GAIN: f64 = 30.0;

/// The pulse's axial half-width (Gaussian σ), mm (chosen: a two-cycle pulse at 6 MHz is
/// 0.5 mm long).
const PULSE_SIGMA_MM: f64 = 0.2;

/// Reflection of the probe face for the A-lines' round trips (chosen: the lens and matching
/// layers return about half of the amplitude).
const FACE_REFLECTION: f64 = 0.5;

/// The elevation beam's Gaussian σ, mm: a linear array's slice thickness at its elevation
/// focus is about 1 mm (FWHM 1.4 mm with σ = 0.6 mm; Goldstein & Madrazo, "Slice-thickness
/// artifacts in gray-scale ultrasound", J. Clin. Ultrasound 9, 1981).
pub const ELEVATION_SIGMA_MM: f64 = 0.6;

/// The fat septa's echo over the fat's own, as an amplitude factor less one (chosen: septa
/// show about as bright as muscle).
const FAT_SEPTA_GAIN: f64 = 4.0;

/// The lateral point spread's Gaussian σ, mm (chosen: a linear array's lateral resolution
/// at 7.5 MHz is about 0.6 mm FWHM at the focus, Szabo 2014 ch. 7, against 0.5 mm axially).
const LATERAL_SIGMA_MM: f64 = 0.15;

/// The ring-down spacing under the needle, mm (chosen: one shaft diameter per round trip).
const RINGDOWN_MM: f64 = 1.27;

/// Echoes of the ring-down tail and their decay per echo (chosen).
const RINGDOWN_ECHOES: usize = 3;
const RINGDOWN_DECAY: f64 = 0.35;

/// The tip's echo over the shaft's (chosen: the bevel scatters back at any angle).
const TIP_GAIN: f64 = 2.0;

/// The displayed level that saturates white, dB over the muscle's diffuse echo (chosen so that
/// muscle speckle shows mid-grey at 0 dB gain).
const WHITE_DB: f64 = 34.0;

/// The deepest press a frame accepts, mm.
pub const MAX_PRESS_MM: f64 = 20.0;

/// Label of a pixel in no scene tissue (gel, air, generic soft tissue).
pub const NO_TISSUE: u16 = u16::MAX;

/// The probe's imaging settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Imaging {
    /// Aperture (the image's width), mm.
    pub width_mm: f64,
    /// Imaging depth, mm.
    pub depth_mm: f64,
    /// Centre frequency, MHz (chosen: 7.5 MHz, a linear vascular probe's middle).
    pub frequency_mhz: f64,
    /// Overall gain, dB.
    pub gain_db: f64,
    /// The attenuation the time-gain compensation undoes, dB/cm/MHz (one way; 0.7 chosen, the
    /// middle of soft tissue's 0.54–0.75 in Culjat et al. 2010).
    pub tgc_db_cm_mhz: f64,
    /// Displayed dynamic range, dB.
    pub dynamic_range_db: f64,
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
}

impl Default for Imaging {
    fn default() -> Self {
        Self {
            width_mm: 40.0,
            depth_mm: 50.0,
            frequency_mhz: 7.5,
            gain_db: 0.0,
            tgc_db_cm_mhz: 0.7,
            dynamic_range_db: 60.0,
            width_px: 256,
            height_px: 256,
        }
    }
}

impl Imaging {
    /// Checks the ranges: aperture 10–80 mm, depth 10–150 mm, 16–4096 pixels a side, gain
    /// within ±60 dB, frequency 1–20 MHz.
    pub fn validate(&self) -> Result<(), UltrasoundError> {
        let bad = |m: String| Err(UltrasoundError::Parameter(m));
        if !(self.width_mm.is_finite() && (10.0..=80.0).contains(&self.width_mm)) {
            return bad(format!("width {} mm: must be 10 to 80 mm", self.width_mm));
        }
        if !(self.depth_mm.is_finite() && (10.0..=150.0).contains(&self.depth_mm)) {
            return bad(format!("depth {} mm: must be 10 to 150 mm", self.depth_mm));
        }
        if !(self.gain_db.is_finite() && (-60.0..=60.0).contains(&self.gain_db)) {
            return bad(format!(
                "gain {} dB: must be within -60 to 60 dB",
                self.gain_db
            ));
        }
        if !(self.frequency_mhz.is_finite() && (1.0..=20.0).contains(&self.frequency_mhz)) {
            return bad(format!(
                "frequency {} MHz: must be 1 to 20 MHz",
                self.frequency_mhz
            ));
        }
        for (name, v) in [("width", self.width_px), ("height", self.height_px)] {
            if !(16..=4096).contains(&v) {
                return bad(format!("image {name} {v} px: must be 16 to 4096 pixels"));
            }
        }
        if !(self.dynamic_range_db.is_finite() && self.dynamic_range_db > 1.0) {
            return bad(format!(
                "dynamic range {} dB: must be above 1 dB",
                self.dynamic_range_db
            ));
        }
        Ok(())
    }

    /// Millimetres per (square) pixel: the field (aperture × depth) fits the image.
    pub fn mm_per_px(&self) -> f64 {
        (self.width_mm / f64::from(self.width_px)).max(self.depth_mm / f64::from(self.height_px))
    }
}

/// A needle: a straight shaft from its entry on the skin along its axis to its tip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeedleState {
    /// Where the shaft enters the skin, mm.
    pub entry_mm: DVec3,
    /// Unit axis, into the body.
    pub direction: DVec3,
    /// The tip's depth past the entry along the axis, mm.
    pub depth_mm: f64,
}

impl NeedleState {
    /// The tip, mm.
    pub fn tip_mm(&self) -> DVec3 {
        self.entry_mm + self.depth_mm * self.direction
    }
}

/// Everything one frame depends on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameRequest {
    /// The probe at rest on the skin.
    pub pose: ProbePose,
    /// How far the face is pressed in along the beam, mm.
    pub press_mm: f64,
    /// The needle, if any.
    pub needle: Option<NeedleState>,
    /// Time, s (the artery's pulse).
    pub time_s: f64,
    /// Imaging settings.
    pub imaging: Imaging,
}

/// A tissue the plane crosses, measured in the frame (on the deformed geometry).
#[derive(Debug, Clone, PartialEq)]
pub struct Structure {
    /// The tissue's name in the scene.
    pub name: String,
    /// Its role.
    pub role: TissueRole,
    /// The centroid of its pixels, `[x, y]` in pixels from the image's top-left corner.
    pub centre_px: [f64; 2],
    /// Its area in the image plane, mm².
    pub area_mm2: f64,
}

/// The needle's membrane state at the vein, from the needle's layers and tissue table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VeinWall {
    /// No needle, or its tip short of the vein's wall.
    Untouched,
    /// The tip pushes the wall in by this much, mm (before it gives way).
    Tenting(f64),
    /// The wall has given way: the tip is through it.
    Punctured,
}

/// A vessel's drawn state.
#[derive(Debug, Clone, PartialEq)]
pub struct VesselState {
    /// The tissue's name.
    pub name: String,
    /// Vein or artery.
    pub role: TissueRole,
    /// The pressure the probe passes down to its centre, mmHg.
    pub external_mmhg: f64,
    /// Its lumen pressure now, mmHg.
    pub lumen_mmhg: f64,
    /// Its cross-section over the mesh's (the tube law).
    pub area_ratio: f64,
}

/// One B-mode frame.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Size of a (square) pixel, mm.
    pub mm_per_px: f64,
    /// Grey levels, row-major from the top-left, 0 black to 255 white.
    pub pixels: Vec<u8>,
    /// The scene tissue shown at each pixel (its index in the scene), or [`NO_TISSUE`].
    pub labels: Vec<u16>,
    /// Each tissue the plane crosses.
    pub structures: Vec<Structure>,
    /// The needle tip's projection into the image, `[x, y]` pixels, when it falls inside it.
    pub needle_tip_px: Option<[f64; 2]>,
    /// The tip's distance from the image plane, mm.
    pub needle_tip_elevation_mm: Option<f64>,
    /// The vein wall under the needle.
    pub vein_wall: VeinWall,
    /// The force on the probe, N (the same skin material as the tools').
    pub probe_force_n: f64,
    /// The vessels the press acts on.
    pub vessels: Vec<VesselState>,
}

impl Frame {
    /// The grey level at pixel `(x, y)`.
    pub fn pixel(&self, x: u32, y: u32) -> u8 {
        self.pixels[(y * self.width + x) as usize]
    }

    /// The frame as an 8-bit grey image.
    pub fn to_image(&self) -> image::GrayImage {
        image::GrayImage::from_fn(self.width, self.height, |x, y| {
            image::Luma([self.pixel(x, y)])
        })
    }

    /// The structure called `name`.
    pub fn structure(&self, name: &str) -> Option<&Structure> {
        self.structures.iter().find(|s| s.name == name)
    }
}

/// One tissue, ready for ray casts.
#[derive(Debug)]
struct Indexed {
    name: String,
    role: TissueRole,
    mesh: TriMesh,
    caster: RayCaster,
}

/// A scene's tissues indexed for B-mode frames.
#[derive(Debug)]
pub struct UltrasoundScene {
    tissues: Vec<Indexed>,
    skin: usize,
    skin_normals: Vec<DVec3>,
    layers: TissueIndex,
    needle_model: NeedleModel,
    /// The probe material without its face width (set per frame).
    material: ProbeMaterial,
    /// The last pose's static crossings.
    statics: std::sync::Mutex<Option<StaticLines>>,
}

/// What the static crossings of a frame's lines depend on.
#[derive(Debug, Clone, Copy, PartialEq)]
struct StaticKey {
    pose: ProbePose,
    width_px: u32,
    mm_per_px: f64,
    width_mm: f64,
    depth_mm: f64,
}

/// The static crossings of every line of the last pose: a held probe (pressing, a needle
/// moving) casts only against the vessels.
#[derive(Debug)]
struct StaticLines {
    key: StaticKey,
    lines: std::sync::Arc<Vec<Vec<Crossing>>>,
}

/// An affine map of a collapsed vessel's cross-section back to its rest shape.
#[derive(Debug, Clone, Copy)]
struct Collapse {
    tissue: usize,
    centre: DVec3,
    axis: DVec3,
    across_beam: DVec3,
    along_beam: DVec3,
    /// Scale of the cross-section along the beam and across it (deformed over rest).
    beta: f64,
    gamma: f64,
}

impl Collapse {
    /// The rest point of a deformed point.
    fn rest_point(&self, p: DVec3) -> DVec3 {
        self.centre + self.linear(p - self.centre)
    }

    /// The linear part.
    fn linear(&self, d: DVec3) -> DVec3 {
        self.axis * d.dot(self.axis)
            + self.along_beam * (d.dot(self.along_beam) / self.beta)
            + self.across_beam * (d.dot(self.across_beam) / self.gamma)
    }
}

/// One boundary crossed along a line, at rest depth `t` (from the rest face).
#[derive(Debug, Clone, Copy)]
struct Crossing {
    t: f64,
    tissue: usize,
    /// |cos| of the incidence angle.
    cos: f64,
}

/// A stretch of one medium along a line, from rest depth `t0`.
#[derive(Debug, Clone, Copy)]
struct Segment {
    t0: f64,
    medium: Medium,
    label: u16,
    /// |cos| of the incidence angle at its upper boundary.
    cos: f64,
}

/// One scan line's geometry.
#[derive(Debug, Clone, Default)]
struct Line {
    segments: Vec<Segment>,
    compression: LineCompression,
    /// Rest depth of the first vein entry, for the needle's tent.
    vein_entry: Option<f64>,
    /// Rest depth of the first vein exit after it.
    vein_exit: Option<f64>,
}

impl UltrasoundScene {
    /// Indexes the scene's tissues (it needs a skin).
    pub fn new(scene: &Scene) -> Result<Self, UltrasoundError> {
        let skin_tissue = scene
            .skin()
            .map_err(|e| UltrasoundError::Scene(e.to_string()))?;
        let mut tissues = Vec::with_capacity(scene.tissues.len());
        let mut skin = 0;
        for t in &scene.tissues {
            if std::ptr::eq(t, skin_tissue) {
                skin = tissues.len();
            }
            tissues.push(Indexed {
                name: t.name.clone(),
                role: t.role,
                mesh: t.mesh.clone(),
                caster: RayCaster::new(&t.mesh)?,
            });
        }
        Ok(Self {
            skin_normals: skin_tissue.mesh.vertex_normals(),
            skin,
            tissues,
            layers: TissueIndex::new(scene)?,
            needle_model: NeedleModel::default(),
            material: ProbeMaterial::shipped(Imaging::default().width_mm)?,
            statics: std::sync::Mutex::new(None),
        })
    }

    /// The skin point nearest `point` (within [`crate::probe::MAX_OFF_SKIN_MM`]) and its outward normal;
    /// `what` names the input in the error.
    pub fn on_skin(&self, point: DVec3, what: &str) -> Result<(DVec3, DVec3), UltrasoundError> {
        let skin = &self.tissues[self.skin];
        skin_point(&skin.caster, &skin.mesh, &self.skin_normals, point, what)
    }

    /// A needle entering the skin at the point nearest `entry` towards `aim`, its tip `depth_mm`
    /// past the entry.
    pub fn needle(
        &self,
        entry: DVec3,
        aim: DVec3,
        depth_mm: f64,
    ) -> Result<NeedleState, UltrasoundError> {
        let (entry_mm, _) = self.on_skin(entry, "the needle's entry")?;
        let direction = (aim - entry_mm).try_normalize().ok_or_else(|| {
            UltrasoundError::Probe("the needle's aim is its entry point: no direction".to_owned())
        })?;
        if !(depth_mm.is_finite() && (0.0..=clem_sim::layers::MAX_DEPTH_MM).contains(&depth_mm)) {
            return Err(UltrasoundError::Parameter(format!(
                "needle depth {depth_mm} mm: must be 0 to {} mm",
                clem_sim::layers::MAX_DEPTH_MM
            )));
        }
        Ok(NeedleState {
            entry_mm,
            direction,
            depth_mm,
        })
    }

    /// The first vessel of `role` and its local frame near `point`.
    fn vessel_frame(&self, role: TissueRole, point: DVec3) -> Option<(usize, DVec3, DVec3)> {
        self.tissues
            .iter()
            .enumerate()
            .filter(|(_, t)| t.role == role)
            .filter_map(|(i, t)| {
                tube_frame(&t.mesh, &t.caster, point, 12.0).map(|(c, a)| (i, c, a))
            })
            .min_by(|a, b| a.1.distance(point).total_cmp(&b.1.distance(point)))
    }

    /// The probe on the skin at the point nearest `point`, along the skin's normal, imaging
    /// `plane`: `short` across the vein, `long` along it (image left is the patient's right
    /// in a plane nearer transverse, cephalad in one nearer sagittal), `needle` the plane
    /// holding the needle's axis (the needle advances left to right; the probe slides across
    /// onto that plane).
    pub fn place_probe(
        &self,
        point: DVec3,
        plane: ProbePlane,
        needle: Option<&NeedleState>,
    ) -> Result<ProbePose, UltrasoundError> {
        let (origin, normal) = self.on_skin(point, "the probe point")?;
        let axial = -normal;
        // Screen conventions: in a plane closer to transverse, image left is the patient's
        // right (lateral towards +x, patient left, in LPS); closer to sagittal, image left is
        // cephalad (lateral towards -z, inferior).
        let towards_left = |v: DVec3| {
            let flip = if v.x.abs() >= v.z.abs() {
                v.x < 0.0
            } else {
                v.z > 0.0
            };
            if flip { -v } else { v }
        };
        match plane {
            ProbePlane::Short | ProbePlane::Long => {
                let (_, _, axis) =
                    self.vessel_frame(TissueRole::Vein, origin).ok_or_else(|| {
                        UltrasoundError::Scene(format!(
                            "the {} plane follows the vein, but the scene has no vein tissue",
                            plane.name()
                        ))
                    })?;
                let along = axis - axis.dot(axial) * axial;
                if along.length() < 0.2 {
                    return Err(UltrasoundError::Probe(
                        "the vein runs along the beam here: no short or long axis plane".to_owned(),
                    ));
                }
                let lateral = match plane {
                    ProbePlane::Short => axial.cross(along),
                    _ => along,
                };
                ProbePose::new(origin, axial, towards_left(lateral))
            }
            ProbePlane::Needle => {
                let n = needle.ok_or_else(|| {
                    UltrasoundError::Probe("the needle plane needs a needle (--needle)".to_owned())
                })?;
                let lateral = n.direction - n.direction.dot(axial) * axial;
                if lateral.length() < 0.05 {
                    return Err(UltrasoundError::Probe(
                        "the needle is along the probe's beam: no plane holds both".to_owned(),
                    ));
                }
                let pose = ProbePose::new(origin, axial, lateral)?;
                // Slide the probe across its plane onto the needle's entry.
                let off = (origin - n.entry_mm).dot(pose.elevation);
                ProbePose::new(origin - off * pose.elevation, axial, lateral)
            }
        }
    }

    /// The vessels' collapse (and the artery's pulse) for a request.
    fn collapses(
        &self,
        req: &FrameRequest,
        material: &ProbeMaterial,
    ) -> (Vec<Collapse>, Vec<VesselState>) {
        let mut collapses = Vec::new();
        let mut states = Vec::new();
        let pose = &req.pose;
        for (i, t) in self.tissues.iter().enumerate() {
            let (rest_lumen, lumen, kp) = match t.role {
                TissueRole::Vein => (VENOUS_PRESSURE_MMHG, VENOUS_PRESSURE_MMHG, VEIN_KP_MMHG),
                TissueRole::Artery => (
                    ARTERIAL_MEAN_MMHG,
                    ARTERIAL_MEAN_MMHG
                        + ARTERIAL_PULSE_MMHG
                            * (2.0 * std::f64::consts::PI * HEART_RATE_HZ * req.time_s).sin(),
                    ARTERY_KP_MMHG,
                ),
                _ => continue,
            };
            // The vessel's cross-section under the probe (nearest the plane's axis).
            let probe_point = pose.point(0.0, 20.0, 0.0);
            let Some((centre, axis)) = tube_frame(&t.mesh, &t.caster, probe_point, 12.0) else {
                continue;
            };
            let local = pose.local(centre);
            let z = local.y;
            let footprint = local.x.abs() <= 0.5 * (material.face_width_mm + z)
                && local.z.abs() <= 0.5 * (material.face_elevation_mm + z);
            let external = if footprint && z > 0.0 {
                material.pressure_mmhg(req.press_mm, z)
            } else {
                0.0
            };
            let ratio = area_ratio(lumen, rest_lumen, external, kp);
            states.push(VesselState {
                name: t.name.clone(),
                role: t.role,
                external_mmhg: external,
                lumen_mmhg: lumen,
                area_ratio: ratio,
            });
            let along = pose.axial - pose.axial.dot(axis) * axis;
            let Some(along_beam) = along.try_normalize() else {
                continue;
            };
            // A flattening tube keeps its perimeter (semi-axes γR, βR with β + γ ≈ 2), widening
            // at most by half (chosen: the tissue beside it resists).
            let (beta, gamma) = if ratio < 1.0 {
                let gamma = (1.0 + (1.0 - ratio).sqrt()).min(1.5);
                ((ratio / gamma).max(0.01), gamma)
            } else {
                (ratio.sqrt(), ratio.sqrt())
            };
            collapses.push(Collapse {
                tissue: i,
                centre,
                axis,
                across_beam: axis.cross(along_beam),
                along_beam,
                beta,
                gamma,
            });
        }
        (collapses, states)
    }

    /// The needle's state at the vein wall: the layers along its axis and the vein's tissue
    /// table (it tents by up to `puncture_n / boundary_stiffness` before it gives way, as in
    /// `clem_sim::needle`).
    pub fn vein_wall(&self, needle: &NeedleState) -> VeinWall {
        let mut layers = Layers::with_capacity();
        self.layers
            .layers_along(needle.entry_mm, needle.direction, &mut layers);
        let wall = layers
            .items()
            .iter()
            .filter(|l| l.role == TissueRole::Vein)
            .map(|l| l.start_mm)
            .reduce(f64::min);
        let Some(b) = wall else {
            return VeinWall::Untouched;
        };
        let vein = self.needle_model.tissue(TissueRole::Vein);
        let reach = vein.puncture_n / vein.boundary_stiffness_n_per_mm;
        let s = needle.depth_mm;
        if s <= b {
            VeinWall::Untouched
        } else if s < b + reach {
            VeinWall::Tenting(s - b)
        } else {
            VeinWall::Punctured
        }
    }

    /// The geometry of one scan line at lateral `x_mm`.
    /// The crossings of one line with the tissues that do not change with the press (all
    /// but the vessels), as rest depths from the face. They depend on the pose and the line
    /// only, so a held probe reuses them ([`StaticLines`]).
    fn static_crossings(
        &self,
        pose: &ProbePose,
        depth_mm: f64,
        x_mm: f64,
        scratch: &mut Vec<RayHit>,
    ) -> Vec<Crossing> {
        let dir = pose.axial;
        let start = pose.point(x_mm, -START_BACK_MM, 0.0);
        let reach = START_BACK_MM + MAX_PRESS_MM + depth_mm + 1.0;
        let mut crossings: Vec<Crossing> = Vec::with_capacity(32);
        for (i, t) in self.tissues.iter().enumerate() {
            if matches!(t.role, TissueRole::Vein | TissueRole::Artery) {
                continue;
            }
            t.caster.crossings(start, dir, reach, scratch);
            for h in scratch.iter() {
                crossings.push(Crossing {
                    t: h.t_mm - START_BACK_MM,
                    tissue: i,
                    cos: h.normal.dot(dir).abs(),
                });
            }
        }
        crossings
    }

    /// The geometry of one scan line at lateral `x_mm`, from its static crossings and the
    /// vessels' (cast along the line mapped by each vessel's collapse).
    fn line(
        &self,
        req: &FrameRequest,
        material: &ProbeMaterial,
        collapses: &[Collapse],
        statics: &[Crossing],
        x_mm: f64,
        scratch: &mut Vec<RayHit>,
    ) -> Line {
        let pose = &req.pose;
        let dir = pose.axial;
        let start = pose.point(x_mm, -START_BACK_MM, 0.0);
        let reach = START_BACK_MM + req.press_mm + req.imaging.depth_mm + 1.0;
        let mut crossings: Vec<Crossing> = Vec::with_capacity(statics.len() + 8);
        crossings.extend_from_slice(statics);
        for (i, t) in self.tissues.iter().enumerate() {
            if !matches!(t.role, TissueRole::Vein | TissueRole::Artery) {
                continue;
            }
            if let Some(c) = collapses.iter().find(|c| c.tissue == i) {
                let o = c.rest_point(start);
                let d = c.linear(dir);
                let scale = d.length();
                t.caster.crossings(o, d, reach * scale, scratch);
                for h in scratch.iter() {
                    let n = h.normal;
                    // Normals map with the transpose of the deformed-to-rest map.
                    let nd = c.linear(n).normalize_or(n);
                    crossings.push(Crossing {
                        t: h.t_mm / scale - START_BACK_MM,
                        tissue: i,
                        cos: nd.dot(dir).abs(),
                    });
                }
            } else {
                t.caster.crossings(start, dir, reach, scratch);
                for h in scratch.iter() {
                    crossings.push(Crossing {
                        t: h.t_mm - START_BACK_MM,
                        tissue: i,
                        cos: h.normal.dot(dir).abs(),
                    });
                }
            }
        }
        crossings.sort_by(|a, b| a.t.total_cmp(&b.t));
        let mut inside = vec![false; self.tissues.len()];
        let mut segments = vec![Segment {
            t0: f64::NEG_INFINITY,
            medium: Medium::Gel,
            label: NO_TISSUE,
            cos: 1.0,
        }];
        let mut skin_entry: Option<f64> = None;
        let mut floor: Option<f64> = None;
        let mut vein_entry = None;
        let mut vein_exit = None;
        let skin_mm = self.needle_model.skin_thickness_mm;
        for c in &crossings {
            inside[c.tissue] = !inside[c.tissue];
            let role = self.tissues[c.tissue].role;
            if c.tissue == self.skin && inside[c.tissue] && skin_entry.is_none() {
                skin_entry = Some(c.t);
            }
            if inside[c.tissue]
                && matches!(role, TissueRole::Bone | TissueRole::Lung)
                && floor.is_none()
            {
                floor = Some(c.t);
            }
            if role == TissueRole::Vein {
                if inside[c.tissue] && vein_entry.is_none() {
                    vein_entry = Some(c.t);
                } else if !inside[c.tissue] && vein_entry.is_some() && vein_exit.is_none() {
                    vein_exit = Some(c.t);
                }
            }
            let winner = (0..self.tissues.len())
                .filter(|&k| inside[k])
                .max_by_key(|&k| clem_sim::tissue::priority(self.tissues[k].role));
            let (medium, label) = match winner {
                None => (Medium::Gel, NO_TISSUE),
                Some(k) if k == self.skin => (Medium::Tissue(TissueRole::Skin), k as u16),
                Some(k) => (Medium::Tissue(self.tissues[k].role), k as u16),
            };
            let last = segments.last().map(|s| (s.medium, s.label));
            if last != Some((medium, label)) {
                segments.push(Segment {
                    t0: c.t,
                    medium,
                    label,
                    cos: c.cos,
                });
            }
        }
        // Below the skin's thickness, the skin's own segments are generic soft tissue.
        if let Some(entry) = skin_entry {
            let deep = entry + skin_mm;
            let mut out = Vec::with_capacity(segments.len() + 2);
            for (k, s) in segments.iter().enumerate() {
                let end = segments.get(k + 1).map_or(f64::INFINITY, |n| n.t0);
                if s.medium == Medium::Tissue(TissueRole::Skin) && s.t0 < deep && end > deep {
                    out.push(*s);
                    out.push(Segment {
                        t0: deep,
                        medium: Medium::SoftTissue,
                        label: NO_TISSUE,
                        cos: s.cos,
                    });
                } else if s.medium == Medium::Tissue(TissueRole::Skin) && s.t0 >= deep {
                    out.push(Segment {
                        medium: Medium::SoftTissue,
                        label: NO_TISSUE,
                        ..*s
                    });
                } else {
                    out.push(*s);
                }
            }
            segments = out;
        }
        let skin_t = skin_entry.unwrap_or(f64::INFINITY);
        let compression = if skin_entry.is_some() {
            let floor_mm = floor.map_or(FLOOR_MAX_MM, |f| f - skin_t);
            LineCompression::new(material, req.press_mm, skin_t, floor_mm)
        } else {
            LineCompression::default()
        };
        Line {
            segments,
            compression,
            vein_entry,
            vein_exit,
        }
    }

    /// Renders one frame.
    pub fn render(&self, req: &FrameRequest) -> Result<Frame, UltrasoundError> {
        let im = &req.imaging;
        im.validate()?;
        if !(req.press_mm.is_finite() && (0.0..=MAX_PRESS_MM).contains(&req.press_mm)) {
            return Err(UltrasoundError::Parameter(format!(
                "press {} mm: must be 0 to {MAX_PRESS_MM} mm",
                req.press_mm
            )));
        }
        let material = ProbeMaterial {
            face_width_mm: im.width_mm,
            ..self.material
        };
        let (w, h) = (im.width_px as usize, im.height_px as usize);
        let mm = im.mm_per_px();
        let x_of = |i: usize| (i as f64 + 0.5 - w as f64 / 2.0) * mm;
        let in_aperture = |i: usize| x_of(i).abs() <= 0.5 * im.width_mm;
        let (collapses, vessels) = self.collapses(req, &material);
        let key = StaticKey {
            pose: req.pose,
            width_px: im.width_px,
            mm_per_px: mm,
            width_mm: im.width_mm,
            depth_mm: im.depth_mm,
        };
        let cached = self
            .statics
            .lock()
            .ok()
            .and_then(|c| c.as_ref().filter(|c| c.key == key).map(|c| c.lines.clone()));
        let statics: std::sync::Arc<Vec<Vec<Crossing>>> = match cached {
            Some(lines) => lines,
            None => {
                let lines: Vec<Vec<Crossing>> = (0..w)
                    .into_par_iter()
                    .map_init(Vec::new, |scratch, i| {
                        if in_aperture(i) {
                            self.static_crossings(&req.pose, im.depth_mm, x_of(i), scratch)
                        } else {
                            Vec::new()
                        }
                    })
                    .collect();
                let lines = std::sync::Arc::new(lines);
                if let Ok(mut c) = self.statics.lock() {
                    *c = Some(StaticLines {
                        key,
                        lines: lines.clone(),
                    });
                }
                lines
            }
        };
        let mut lines: Vec<Option<Line>> = (0..w)
            .into_par_iter()
            .map_init(Vec::new, |scratch, i| {
                in_aperture(i)
                    .then(|| self.line(req, &material, &collapses, &statics[i], x_of(i), scratch))
            })
            .collect();
        // The needle tents the vein's upper wall towards its tip (see `tent`).
        let vein_wall = req
            .needle
            .as_ref()
            .map_or(VeinWall::Untouched, |n| self.vein_wall(n));
        if let (Some(n), VeinWall::Tenting(_)) = (req.needle.as_ref(), vein_wall) {
            tent(&mut lines, req, n, &x_of);
        }
        let pose = req.pose;
        let needle = req.needle;
        let mut pixels = vec![0u8; w * h];
        let mut labels = vec![NO_TISSUE; w * h];
        // Columns in parallel: each writes its own column into a column-major buffer, then
        // the buffers are transposed.
        let columns: Vec<(Vec<f32>, Vec<u16>)> = lines
            .par_iter()
            .enumerate()
            .map(|(i, line)| match line {
                Some(line) => column(line, req, x_of(i), h, mm, &pose, needle.as_ref()),
                None => (vec![0.0; h], vec![NO_TISSUE; h]),
            })
            .collect();
        // The lateral point spread: the beam is wider than the pulse is long, so the speckle
        // and the echoes are smeared across neighbouring lines.
        let sigma_px = LATERAL_SIGMA_MM / mm;
        let radius = (2.0 * sigma_px).ceil() as usize;
        let kernel: Vec<f32> = (0..=radius)
            .map(|k| (-0.5 * (k as f64 / sigma_px.max(1e-6)).powi(2)).exp() as f32)
            .collect();
        let norm: f32 = kernel[0] + 2.0 * kernel[1..].iter().sum::<f32>();
        let floor_level = (WHITE_DB - im.dynamic_range_db) as f32;
        let range = im.dynamic_range_db as f32;
        let mut rows = vec![0.0f32; w * h];
        for (i, (col, col_labels)) in columns.iter().enumerate() {
            for j in 0..h {
                rows[j * w + i] = col[j];
                labels[j * w + i] = col_labels[j];
            }
        }
        let lit: Vec<bool> = lines.iter().map(Option::is_some).collect();
        pixels
            .par_chunks_mut(w)
            .zip(rows.par_chunks(w))
            .for_each(|(row, src)| {
                for i in 0..w {
                    if !lit[i] {
                        continue;
                    }
                    let mut acc = kernel[0] * src[i];
                    for (k, &g) in kernel.iter().enumerate().skip(1) {
                        let left = i.checked_sub(k).map_or(0.0, |l| src[l]);
                        let right = src.get(i + k).copied().unwrap_or(0.0);
                        acc += g * (left + right);
                    }
                    let level = 10.0 * (acc / norm).max(1e-30).log10();
                    let v = (level - floor_level) / range;
                    row[i] = (255.0 * v.clamp(0.0, 1.0)).round() as u8;
                }
            });
        let structures = self.structures(&labels, w, mm);
        let (needle_tip_px, needle_tip_elevation_mm) = match needle {
            Some(n) => {
                let local = pose.local(n.tip_mm());
                let px = [local.x / mm + w as f64 / 2.0, (local.y - req.press_mm) / mm];
                let inside = px[0] >= 0.0 && px[0] < w as f64 && px[1] >= 0.0 && px[1] < h as f64;
                (inside.then_some(px), Some(local.z.abs()))
            }
            None => (None, None),
        };
        Ok(Frame {
            width: im.width_px,
            height: im.height_px,
            mm_per_px: mm,
            pixels,
            labels,
            structures,
            needle_tip_px,
            needle_tip_elevation_mm,
            vein_wall,
            probe_force_n: material.force_n(req.press_mm),
            vessels,
        })
    }

    fn structures(&self, labels: &[u16], w: usize, mm: f64) -> Vec<Structure> {
        let mut count = vec![0usize; self.tissues.len()];
        let mut sx = vec![0.0f64; self.tissues.len()];
        let mut sy = vec![0.0f64; self.tissues.len()];
        for (k, &l) in labels.iter().enumerate() {
            if l != NO_TISSUE {
                let l = l as usize;
                count[l] += 1;
                sx[l] += (k % w) as f64 + 0.5;
                sy[l] += (k / w) as f64 + 0.5;
            }
        }
        (0..self.tissues.len())
            .filter(|&k| count[k] > 0)
            .map(|k| Structure {
                name: self.tissues[k].name.clone(),
                role: self.tissues[k].role,
                centre_px: [sx[k] / count[k] as f64, sy[k] / count[k] as f64],
                area_mm2: count[k] as f64 * mm * mm,
            })
            .collect()
    }
}

/// The vein's upper wall pushed ahead of a tenting needle: on the lines near the tip's lateral
/// position, the wall's rest depth moves down by a Gaussian bump (σ = 2 mm, chosen: about the
/// dent a needle makes in a vein's wall on video) whose peak puts the wall at the tip, faded
/// with the tip's distance from the plane. An approximation of the membrane's 3D tent: only
/// the wall's position along each line moves, not the tissue beside it.
fn tent(
    lines: &mut [Option<Line>],
    req: &FrameRequest,
    n: &NeedleState,
    x_of: &dyn Fn(usize) -> f64,
) {
    const SIGMA_MM: f64 = 2.0;
    let tip = req.pose.local(n.tip_mm());
    let nearest = (0..lines.len())
        .filter(|&i| lines[i].as_ref().is_some_and(|l| l.vein_entry.is_some()))
        .min_by(|&a, &b| (x_of(a) - tip.x).abs().total_cmp(&(x_of(b) - tip.x).abs()));
    let Some(k) = nearest else {
        return;
    };
    let Some(wall) = lines[k].as_ref().and_then(|l| l.vein_entry) else {
        return;
    };
    let fade = (-0.5 * (tip.z / SIGMA_MM).powi(2)).exp();
    let peak = (tip.y - wall).max(0.0) * fade;
    if peak <= 0.0 {
        return;
    }
    for (i, line) in lines.iter_mut().enumerate() {
        let Some(line) = line else { continue };
        let (Some(entry), Some(exit)) = (line.vein_entry, line.vein_exit) else {
            continue;
        };
        let bump = peak * (-0.5 * ((x_of(i) - tip.x) / SIGMA_MM).powi(2)).exp();
        let moved = (entry + bump).min(exit - 0.3);
        if moved <= entry {
            continue;
        }
        // Every segment boundary at the entry moves down to `moved`; what was between is the
        // tissue above the vein.
        let above = line.segments.iter().rev().find(|s| s.t0 < entry).copied();
        for s in line.segments.iter_mut() {
            if (s.t0 - entry).abs() < 1e-9 {
                s.t0 = moved;
            } else if s.t0 > entry
                && s.t0 < moved
                && let Some(a) = above
            {
                s.medium = a.medium;
                s.label = a.label;
            }
        }
        line.vein_entry = Some(moved);
    }
}

/// One image column: intensities after time-gain compensation and gain, and labels, top to
/// bottom.
fn column(
    line: &Line,
    req: &FrameRequest,
    x_mm: f64,
    h: usize,
    mm: f64,
    pose: &ProbePose,
    needle: Option<&NeedleState>,
) -> (Vec<f32>, Vec<u16>) {
    let im = &req.imaging;
    let f = im.frequency_mhz;
    let depth_px = ((im.depth_mm / mm).floor() as usize).min(h);
    let mut out = vec![0.0f32; h];
    let mut label = vec![NO_TISSUE; h];
    // Amplitude (linear) per pixel, before TGC.
    let mut intensity = vec![0.0f64; depth_px];
    let mut att_db = vec![0.0f64; depth_px];
    // Specular echoes: (pressed image depth, amplitude).
    let mut echoes: Vec<(f64, f64)> = Vec::with_capacity(16);
    let comp = &line.compression;
    let mut seg = 0usize;
    let mut att = 0.0f64; // one-way, dB
    let mut prev_z: Option<f64> = None; // image depth of the previous pixel
    let mut pleura: Option<(f64, f64, f64)> = None; // (depth, amplitude, |r|)
    let sigma = PULSE_SIGMA_MM.max(0.6 * mm);
    for j in 0..depth_px {
        let zeta = (j as f64 + 0.5) * mm;
        let t = comp.rest_of(req.press_mm + zeta);
        // Cross every boundary up to t: attenuate over the stretch, then the interface.
        let mut z_from = prev_z.unwrap_or(0.0);
        while seg + 1 < line.segments.len() && line.segments[seg + 1].t0 <= t {
            let next = line.segments[seg + 1];
            let zb = (comp.pressed_of(next.t0) - req.press_mm).clamp(z_from, zeta);
            att += line.segments[seg].medium.acoustic().attenuation_db_cm_mhz * f * (zb - z_from)
                / 10.0;
            z_from = zb;
            let z1 = line.segments[seg].medium.acoustic().impedance_mrayl;
            let z2 = next.medium.acoustic().impedance_mrayl;
            let r = reflection(z1, z2);
            let amp = SPECULAR_GAIN * r.abs() * next.cos * next.cos * db(-2.0 * att);
            if zb > 0.0 {
                echoes.push((zb, amp));
            }
            if matches!(next.medium, Medium::Tissue(TissueRole::Lung)) && pleura.is_none() {
                pleura = Some((zb, amp, r.abs()));
            }
            att += -10.0 * (1.0 - r * r).max(1e-6).log10();
            seg += 1;
        }
        let s = line.segments[seg];
        att += s.medium.acoustic().attenuation_db_cm_mhz * f * (zeta - z_from) / 10.0;
        prev_z = Some(zeta);
        att_db[j] = att;
        let material = pose.point(x_mm, t, 0.0);
        let a = s.medium.acoustic();
        let texture = if s.medium == Medium::Tissue(TissueRole::Fat) {
            1.0 + FAT_SEPTA_GAIN * septa(material)
        } else {
            1.0
        };
        let diffuse = if a.echo_db > -60.0 {
            db(a.echo_db) * texture * speckle(material) * db(-2.0 * att)
        } else {
            0.0
        };
        intensity[j] = diffuse * diffuse;
        label[j] = s.label;
    }
    // The lung's reverberations: the pleural echo comes back again after each round trip
    // between the pleura and the face.
    if let Some((zp, amp, r)) = pleura
        && zp > 1.0
    {
        let mut a = amp;
        let round_trip = db(-2.0 * att_at(&att_db, zp, mm));
        for k in 2..=8 {
            a *= r * FACE_REFLECTION * round_trip;
            let z = zp * k as f64;
            if z > im.depth_mm {
                break;
            }
            echoes.push((z, a));
        }
    }
    for &(zb, amp) in &echoes {
        let lo = (((zb - 4.0 * sigma) / mm).floor().max(0.0)) as usize;
        let hi = (((zb + 4.0 * sigma) / mm).ceil() as usize).min(depth_px);
        for (j, v) in intensity.iter_mut().enumerate().take(hi).skip(lo) {
            let z = (j as f64 + 0.5) * mm;
            let g = (-0.5 * ((z - zb) / sigma).powi(2)).exp();
            *v += (amp * g).powi(2);
        }
    }
    if let Some(n) = needle {
        needle_echoes(&mut intensity, &att_db, req, x_mm, mm, pose, n);
    }
    let tgc = 2.0 * im.tgc_db_cm_mhz * f / 10.0;
    for j in 0..depth_px {
        let zeta = (j as f64 + 0.5) * mm;
        out[j] = (intensity[j] * db(2.0 * (tgc * zeta + im.gain_db))) as f32;
    }
    (out, label)
}

/// The attenuation at image depth `z` from the per-pixel table.
fn att_at(att_db: &[f64], z: f64, mm: f64) -> f64 {
    let j = ((z / mm).floor() as usize).min(att_db.len().saturating_sub(1));
    att_db.get(j).copied().unwrap_or(0.0)
}

/// Amplitude of a level in dB.
fn db(level_db: f64) -> f64 {
    (level_db * (std::f64::consts::LN_10 / 20.0)).exp()
}

/// The needle's shaft, ring-down and tip on one column.
fn needle_echoes(
    intensity: &mut [f64],
    att_db: &[f64],
    req: &FrameRequest,
    x_mm: f64,
    mm: f64,
    pose: &ProbePose,
    n: &NeedleState,
) {
    let e0 = pose.local(n.entry_mm);
    let tip = pose.local(n.tip_mm());
    // Quick reject: the column far from the shaft's lateral span.
    let (xa, xb) = (e0.x.min(tip.x), e0.x.max(tip.x));
    if x_mm < xa - 3.0 || x_mm > xb + 3.0 {
        return;
    }
    let r_steel = reflection(1.7, STEEL_IMPEDANCE_MRAYL);
    // Specular return off the shaft: cos⁴ of the angle between the beam and the shaft's normal
    // in the plane (chosen; a steep needle returns less, as on scanners).
    let dir = DVec3::new(
        n.direction.dot(pose.lateral),
        n.direction.dot(pose.axial),
        0.0,
    );
    let cos_beam = (1.0 - dir.y * dir.y / dir.length_squared().max(1e-12))
        .max(0.0)
        .sqrt();
    let shaft_amp = SPECULAR_GAIN * r_steel * (0.15 + 0.85 * cos_beam.powi(4));
    let seg = tip - e0;
    let len2 = seg.length_squared().max(1e-12);
    let elevation_weight = |e: f64| {
        let d = (e.abs() - clem_sim::needle::NEEDLE_RADIUS_MM).max(0.0);
        (-0.5 * (d / ELEVATION_SIGMA_MM).powi(2)).exp()
    };
    let shaft = |p: DVec3| {
        let s = ((p - e0).dot(seg) / len2).clamp(0.0, 1.0);
        let c = e0 + s * seg;
        let d = p - c;
        let in_plane = (d.x * d.x + d.y * d.y).sqrt();
        let r = (in_plane - clem_sim::needle::NEEDLE_RADIUS_MM * 0.5).max(0.0);
        elevation_weight(c.z) * (-0.5 * (r / PULSE_SIGMA_MM.max(0.5 * mm)).powi(2)).exp()
    };
    let tip_sigma = 0.5f64.max(mm);
    for (j, v) in intensity.iter_mut().enumerate() {
        let zeta = (j as f64 + 0.5) * mm;
        // The image point in the probe frame (world, the face pressed in).
        let p = DVec3::new(x_mm, req.press_mm + zeta, 0.0);
        let loss = db(-2.0 * att_db[j]);
        let mut a = shaft_amp * shaft(p);
        let mut decay = 1.0;
        for k in 1..=RINGDOWN_ECHOES {
            decay *= RINGDOWN_DECAY;
            a += shaft_amp * decay * shaft(p - DVec3::new(0.0, RINGDOWN_MM * k as f64, 0.0));
        }
        let dt = p - tip;
        let tip_r2 = dt.x * dt.x + dt.y * dt.y;
        a += TIP_GAIN
            * SPECULAR_GAIN
            * r_steel
            * elevation_weight(tip.z)
            * (-0.5 * tip_r2 / (tip_sigma * tip_sigma)).exp();
        *v += (a * loss).powi(2);
    }
}
