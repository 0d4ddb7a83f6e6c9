use crate::UltrasoundError;
use crate::echo;
use crate::imaging::Imaging;
use crate::lines::{LineCache, tent};
use crate::press::ProbeMaterial;
use crate::probe::ProbePose;
use clem_geom::{DVec3, RayCaster, TriMesh};
use clem_scene::{Scene, TissueRole};
use clem_sim::layers::{Layers, TissueIndex};
use clem_sim::tissue::NeedleModel;

/// The deepest press a frame accepts, mm.
pub const MAX_PRESS_MM: f64 = 20.0;

/// Label of a pixel in no scene tissue (gel, air, generic soft tissue).
pub const NO_TISSUE: u16 = u16::MAX;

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
pub(crate) struct Indexed {
    /// Its name in the scene.
    pub(crate) name: String,
    /// Its role.
    pub(crate) role: TissueRole,
    /// Its (rest) mesh, mm.
    pub(crate) mesh: TriMesh,
    /// The mesh indexed for ray casts.
    pub(crate) caster: RayCaster,
}

/// A scene's tissues indexed for B-mode frames.
///
/// The B-mode frame: scan lines from the probe face through the scene's tissues.
///
/// Per frame, each scan line (one per image column inside the aperture, a linear array) is
/// cast once against every tissue mesh; the crossings give the line's media in order of
/// depth (the highest-priority tissue containing a point wins, as for the needle: vessels,
/// bone, lung, muscle, fat, skin). The line is cast in the *undeformed* tissue: the probe's
/// press moves material only along the beam ([`crate::press`]), so the pressed line is the
/// same straight line with its depths remapped, and the vessels' collapse is an affine map
/// of their cross-section, so a collapsed vessel is the rest mesh cast along a mapped line.
/// Then each pixel, walking down the line:
///
/// - diffuse echo: the medium's echogenicity times the speckle of the undeformed point
///   ([`crate::speckle`]), attenuated by the round trip through the media above
///   (dB/cm/MHz × f × path, [`crate::acoustics`]) and each interface's transmission;
/// - specular echoes at interfaces, `|r| = |Z2 − Z1|/(Z2 + Z1)` times `cos²` of the incidence
///   angle, drawn with the pulse's axial extent: bone's surface is bright and everything under
///   it is lost (20 dB/cm/MHz), the pleura is bright and the lung beneath is replaced by its
///   reverberations with the probe face (A-lines at multiples of the pleura's depth), a
///   vessel's lumen is anechoic and the tissue under it brighter (blood attenuates less than
///   the time-gain compensation assumes: posterior enhancement);
/// - the needle: its shaft a bright line where it lies within the elevation beam, with a
///   ring-down tail under it, and its tip a bright spot;
/// - time-gain compensation (the nominal soft-tissue attenuation, undone with depth), the
///   gain, and log compression into 8 bits over the dynamic range.
///
/// The work is split by concern: `imaging.rs` holds the settings ([`crate::Imaging`]) and the beam's
/// widths; the scan lines' crossings, media, compression and the held probe's cache are in
/// `lines.rs`, the pixels (the walk down each line, the echoes, the needle, TGC, the lateral
/// spread and log compression) in `echo.rs`; `probe.rs` places the probe ([`crate::ProbePose`]) and
/// [`crate::press`] collapses the vessels.
#[derive(Debug)]
pub struct UltrasoundScene {
    /// The scene's tissues, in its order (a label is an index here).
    pub(crate) tissues: Vec<Indexed>,
    /// The skin's index in `tissues`.
    pub(crate) skin: usize,
    /// The skin mesh's vertex normals.
    pub(crate) skin_normals: Vec<DVec3>,
    /// The tissues indexed for the needle's layers.
    layers: TissueIndex,
    /// The needle's tissue table and the skin's thickness.
    pub(crate) needle_model: NeedleModel,
    /// The probe material without its face width (set per frame).
    material: ProbeMaterial,
    /// The last pose's static crossings.
    pub(crate) statics: LineCache,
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
            statics: LineCache::default(),
        })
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
        let (collapses, vessels) = self.collapses(req, &material);
        let mut lines = self.lines(req, &material, &collapses);
        // The needle tents the vein's upper wall towards its tip (see `tent`).
        let vein_wall = req
            .needle
            .as_ref()
            .map_or(VeinWall::Untouched, |n| self.vein_wall(n));
        if let (Some(n), VeinWall::Tenting(_)) = (req.needle.as_ref(), vein_wall) {
            tent(&mut lines, req, n);
        }
        let (pixels, labels) = echo::image(&lines, req);
        let mm = im.mm_per_px();
        let structures = self.structures(&labels, im.width_px as usize, mm);
        let (tip_px, needle_tip_elevation_mm) =
            req.needle.as_ref().map(|n| needle_tip(req, n)).unzip();
        Ok(Frame {
            width: im.width_px,
            height: im.height_px,
            mm_per_px: mm,
            pixels,
            labels,
            structures,
            needle_tip_px: tip_px.flatten(),
            needle_tip_elevation_mm,
            vein_wall,
            probe_force_n: material.force_n(req.press_mm),
            vessels,
        })
    }

    /// The tissues shown in a frame's `labels` (`w` pixels a row, `mm` per pixel): each
    /// one's centroid and area.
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

/// The needle `n`'s tip in a frame: its projection into the image, `[x, y]` pixels, when it
/// falls inside it, and its distance from the image plane, mm.
fn needle_tip(req: &FrameRequest, n: &NeedleState) -> (Option<[f64; 2]>, f64) {
    let im = &req.imaging;
    let (w, h) = (f64::from(im.width_px), f64::from(im.height_px));
    let mm = im.mm_per_px();
    let local = req.pose.local(n.tip_mm());
    let px = [local.x / mm + w / 2.0, (local.y - req.press_mm) / mm];
    let inside = px[0] >= 0.0 && px[0] < w && px[1] >= 0.0 && px[1] < h;
    (inside.then_some(px), local.z.abs())
}
