//! Subclavian vessels placed in a real CT that does not show them (no contrast, no masks):
//! the clavicle, the first rib, the manubrium and the lung apex are found in the CT's own bone
//! and lung, and the vein and the artery are routed between them by the rules of the patient
//! generator ([`crate::patient`]), as tubes clear of bone and lung; the landmarks are placed
//! on them by straight lines through the labels, as the generator places its own.
//!
//! **Tissues by HU.** The masks are those of [`crate::scene_from_ct`] with the same
//! [`SceneOptions`]: the body above −300 HU (tissue against air), the table detached by an
//! opening; bone by hysteresis, components at or above 200 HU holding cortex at or above
//! 600 HU (cancellous bone is about +300 to +400 HU and cortex +500 to +1900 HU, soft tissue
//! +20 to +80 HU; the Hounsfield scale, e.g. Buzug, *Computed Tomography*, 2008); lung as air
//! below −400 HU inside the body (aerated lung is about −900 to −500 HU).
//!
//! **What is found** (patient LPS mm; `u` is the distance from the midline towards the
//! procedure side):
//! - the midline: the mean x of the body in the top 120 mm of the scan;
//! - the manubrium: bone within 8 mm of the midline in the front 35 % of the body's depth
//!   (the vertebrae lie behind it); its top (the 20th highest voxel, so a speck does not count)
//!   is the sternal notch's level, and `sternal_notch` is where a line from the front at that
//!   level on the midline meets the skin;
//! - the clavicle: tracked in sagittal slabs every 2 mm from u = 45 mm (the middle of its
//!   medial third; the sternoclavicular joint lies about 20 mm from the midline, as in the
//!   generator, and medially of about 35 mm the clavicle's head, the manubrium and the first
//!   costal cartilage are one piece of bone in a slab), medially and laterally. A
//!   bone section is an 8-connected piece of bone in the slab (a clavicle's section is a ring
//!   of cortex round cancellous bone below 200 HU, which 4-connectivity breaks into pieces).
//!   The seed is the highest rod-like section above the manubrium's top less 10 mm in the
//!   front 45 % of the body's depth at its own level (the vertebrae and the scapula lie
//!   behind; the clavicle's depth is measured on its own line, not on the whole chest's,
//!   because raised arms carry the clavicle back: in POPI it lies level with the trachea);
//!   then each next section is the one nearest the previous (within 10 mm) and rod-like (at
//!   most 30 mm across; an adult clavicle is 1–2 cm thick, Gray's Anatomy, and a sagittal
//!   slab cuts it obliquely). Where it merges with another bone or leaves the scan the track
//!   ends; at least 50 mm of it must be found (its medial third and a slab: a scan may cut the
//!   rest, as POPI's top cuts both clavicles about 70 mm from the midline);
//! - the first rib: in each slab, the bone section below the clavicle nearest it (within
//!   50 mm);
//! - the lung apex: the highest lung voxel at least 20 mm from the midline on the side (the
//!   trachea, air on the midline, is not lung apex).
//!
//! **The vessels.** In each slab where the clavicle and the first rib are found, the
//! candidates for the vein's centre are the points of a 1 mm grid between them (above the
//! rib's centre, below the clavicle's centre, up to 15 mm before and behind either) where the
//! vein of [`VEIN_DIAMETER_MM`] keeps [`CLEARANCE_MM`] from every bone and lung voxel and from
//! outside the body, each with its artery of [`ARTERY_DIAMETER_MM`] posterior and superior
//! (Gray's Anatomy), the anterior scalene between their walls ([`ARTERY_VEIN_GAP_MM`]), in
//! the slab at the clear elevation nearest the generator's 65° above the horizontal (tried
//! from 0°, level behind the vein, to 90°). A candidate costs its distances from the
//! generator's positions: the vein's top [`SUBCLAVIUS_MM`] below the clavicle's lower surface
//! under its centre, the artery at 65° behind that. Along the clavicle the vessels are the
//! sequence of candidates, one per slab, with the least summed cost plus the squared moves
//! between slabs (a dynamic programme; a segment is allowed only where both tubes are clear at
//! its quarter points), so they bend only where the bone makes them; the longest piece is the
//! vessel (at least 30 mm). Where a slab's candidates were chosen one by one and smoothed
//! afterwards, POPI's vessels, pressed between its raised clavicle and its first rib, came
//! apart into pieces shorter than 30 mm.
//!
//! **Landmarks.** `insertion_site`: the skin in front of the point 15 mm (the middle of the
//! generator's 10–20 mm) below the clavicle's lower edge at the junction of its medial and
//! middle thirds (a third of the tracked length along the track from its medial end, or,
//! where the scan cuts the clavicle, a third of the generator's mean 145 mm); `vein_target`:
//! the most medial point of the vein's axis, from 30 mm medial of the insertion site
//! outwards, that a straight needle from the insertion site reaches with 2 mm clear of bone,
//! lung and the artery on every side; `artery_target`: the artery's axis point nearest the
//! insertion site's slab reached clear of bone, lung and the vein; `pleura_target`: 0.75 mm
//! before the lung on the highest lung point near the apex so reached; `clavicle_point`: the
//! skin in front of the clavicle's centre at the insertion site's slab. Where something is
//! not found, [`ct_vessels`] says what, and no point stands in for it.
//!
//! **Known limits.** The vessels are placed by rules, not seen: a non-contrast CT does not
//! tell the vein from the muscle round it. The artery's offset is drawn in the sagittal slab,
//! as the generator draws it; where the vessels run obliquely backwards and the artery is
//! pressed between the clavicle and the vein the walls come nearer than the 8 mm drawn (on
//! POPI, arms raised, 3.0 mm at the least).

use crate::patient::{Side, tube_distance};
use crate::scene_build::ct_body;
use crate::segment::{SurfaceOptions, bone_mask, lung_mask, voxels_in};
use crate::{AnatomyError, SceneOptions};
use clem_geom::{DVec3, TriMesh, Volume};
use clem_scene::landmark;
use clem_scene::{Tissue, TissueRole};
use rayon::prelude::*;

/// The subclavian vein's diameter, mm: the mean of 9 ± 2 mm (Roger et al. 2017).
pub const VEIN_DIAMETER_MM: f64 = 9.0;
/// The subclavian artery's lumen, mm: the generator's mean (7 ± 1 mm, chosen: adult).
pub const ARTERY_DIAMETER_MM: f64 = 7.0;
/// The gap between the artery's and the vein's walls (the anterior scalene), mm: the
/// generator's mean (8 ± 2 mm, chosen).
pub const ARTERY_VEIN_GAP_MM: f64 = 8.0;
/// The vein's top below the clavicle's lower surface (the subclavius), mm: the generator's
/// mean (7 ± 1.5 mm, chosen).
pub const SUBCLAVIUS_MM: f64 = 7.0;
/// What a vessel's wall keeps from the centre of every bone or lung voxel and from outside
/// the body, mm (chosen: the mask's surface lies up to half a 2 mm slice step outside the
/// centres, and the meshes must keep at least 0.5 mm after smoothing).
pub const CLEARANCE_MM: f64 = 2.0;
/// The artery's elevation behind the vein, degrees above the horizontal (the generator's).
const ARTERY_ELEVATION_DEG: f64 = 65.0;
/// The step between sagittal slabs along the clavicle, mm (chosen: about two voxels).
const STEP_MM: f64 = 2.0;
/// Where the clavicle is first looked for, mm from the midline: the middle of its medial
/// third (the sternoclavicular joint about 20 mm from the midline, as in the generator, and a
/// third of a 145 mm clavicle, 48 mm, beyond it), clear of the joint, where the clavicle's
/// head meets the manubrium and the first costal cartilage in one piece of bone.
const SEED_U_MM: f64 = 45.0;
/// The generator's mean clavicle length, mm (145 ± 10 mm, adult; Gray's Anatomy).
const CLAVICLE_MEAN_MM: f64 = 145.0;
/// The shortest clavicle track accepted, mm: its medial third (a third of 145 mm, where the
/// insertion site lies) and a slab (chosen). An adult clavicle is 125–165 mm long, but a scan
/// may cut it: POPI's top (z = 115.5 mm) cuts both clavicles about 70 mm from the midline,
/// the arms raised over the head lifting their lateral ends.
const MIN_CLAVICLE_MM: f64 = 50.0;
/// The shortest vessel accepted, mm (chosen: enough for a needle to find it).
const MIN_VESSEL_MM: f64 = 30.0;
/// The insertion site's height below the clavicle's lower edge, mm (the middle of the
/// generator's 10–20 mm).
const INSERTION_BELOW_MM: f64 = 15.0;
/// What a landmark's needle path keeps from bone, lung and the other vessel on every side,
/// mm (as the generator).
const PATH_CLEARANCE_MM: f64 = 2.0;
/// How far a needle path is walked, mm (the longest scripted insertion, 150 mm).
const PATH_MAX_MM: f64 = 150.0;
/// The grid the vessels' centres are looked for on in each slab, mm (chosen: the CT's pixel).
const CANDIDATE_GRID_MM: f64 = 1.0;
/// What bending the vessels costs against their distance from the generator's positions, per
/// mm (chosen: a 2 mm step sideways between slabs 2 mm apart costs as much as lying 2 mm off).
const BEND_COST_PER_MM: f64 = 1.0;
/// How many of a knot's cheapest predecessors are tried for a clear segment (chosen: enough
/// that a blocked segment is routed round, few enough to stay fast).
const SEGMENT_TRIES: usize = 64;
/// The grid the vessel tubes are meshed on, mm (chosen: smooth at a 3.5 mm radius).
const TUBE_GRID_MM: f64 = 0.5;

/// What was found in the CT, patient LPS mm.
#[derive(Debug, Clone, PartialEq)]
pub struct Found {
    /// The midline's x.
    pub midline_x_mm: f64,
    /// The manubrium's top on the midline.
    pub manubrium_top: DVec3,
    /// The clavicle's sections along the track, medial to lateral (centres).
    pub clavicle: Vec<DVec3>,
    /// Whether the track's lateral end is where the clavicle leaves the scan.
    pub clavicle_cut: bool,
    /// The first rib's sections under the vein, medial to lateral (centres).
    pub first_rib: Vec<DVec3>,
    /// The highest lung voxel on the side.
    pub lung_apex: DVec3,
}

impl Found {
    /// The clavicle track's length along its centres, mm.
    pub fn clavicle_length_mm(&self) -> f64 {
        self.clavicle.windows(2).map(|w| w[0].distance(w[1])).sum()
    }
}

/// How the placed vessels lie, measured on them and the CT's masks, mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clearances {
    /// The vein's wall to the nearest bone voxel centre.
    pub vein_bone_mm: f64,
    /// The vein's wall to the nearest lung voxel centre.
    pub vein_lung_mm: f64,
    /// The artery's wall to the nearest bone voxel centre.
    pub artery_bone_mm: f64,
    /// The artery's wall to the nearest lung voxel centre.
    pub artery_lung_mm: f64,
    /// The shortest distance between the artery's and the vein's walls.
    pub artery_vein_gap_mm: f64,
    /// From the insertion site to the vein's wall on the line to `vein_target`.
    pub needle_to_vein_mm: f64,
}

/// Vessels and landmarks placed in a CT.
#[derive(Debug, Clone)]
pub struct CtVessels {
    /// The procedure side.
    pub side: Side,
    /// The anatomy found.
    pub found: Found,
    /// The subclavian vein: axis knots and radii, mm, medial to lateral.
    pub vein: Vec<(DVec3, f64)>,
    /// The subclavian artery: axis knots and radii, mm, medial to lateral.
    pub artery: Vec<(DVec3, f64)>,
    /// Every landmark of [`landmark::ALL`].
    pub landmarks: Vec<(String, DVec3)>,
    /// The measured clearances.
    pub clearances: Clearances,
}

impl CtVessels {
    /// The vein and the artery as scene tissues (`subclavian_vein`, `subclavian_artery`):
    /// the zero level of each tube's distance on a 0.5 mm grid, decimated as `surface` says.
    pub fn tissues(&self, surface: &SurfaceOptions) -> Result<Vec<Tissue>, AnatomyError> {
        Ok(vec![
            Tissue::new(
                "subclavian_vein",
                TissueRole::Vein,
                tube_mesh(&self.vein, surface)?,
            ),
            Tissue::new(
                "subclavian_artery",
                TissueRole::Artery,
                tube_mesh(&self.artery, surface)?,
            ),
        ])
    }
}

/// A tube's axis knots and radii, mm, medial to lateral.
type Knots = Vec<(DVec3, f64)>;

/// The masks a CT's vessels are placed against, on the CT's grid.
struct Masks {
    body: Volume<bool>,
    bone: Volume<bool>,
    lung: Volume<bool>,
    /// Bone, lung or outside the body.
    blocked: Volume<bool>,
}

/// `mask` at the voxel nearest `p`; `outside` beyond the grid.
fn at(mask: &Volume<bool>, p: DVec3, outside: bool) -> bool {
    let q = mask.world_to_index(p).round();
    let [nx, ny, nz] = mask.dims();
    if q.min_element() < 0.0 || q.x >= nx as f64 || q.y >= ny as f64 || q.z >= nz as f64 {
        return outside;
    }
    mask.data()[q.x as usize + nx * (q.y as usize + ny * q.z as usize)]
}

/// The distance from `p` to the centre of the nearest voxel set in `mask`, up to `cap` mm
/// (`cap` when none is nearer); beyond the grid counts as set when `outside`.
fn distance_to(mask: &Volume<bool>, p: DVec3, cap: f64, outside: bool) -> f64 {
    let c = mask.world_to_index(p);
    let s = mask.spacing_mm();
    let dims = mask.dims();
    let range = |a: usize| {
        let lo = (c[a] - cap / s[a]).floor() as i64;
        let hi = (c[a] + cap / s[a]).ceil() as i64;
        lo..=hi
    };
    let mut best = cap * cap;
    for k in range(2) {
        let dz = (k as f64 - c.z) * s[2];
        for j in range(1) {
            let dy = (j as f64 - c.y) * s[1];
            let dzy = dz * dz + dy * dy;
            if dzy >= best {
                continue;
            }
            for i in range(0) {
                let dx = (i as f64 - c.x) * s[0];
                let d2 = dzy + dx * dx;
                if d2 >= best {
                    continue;
                }
                let inside = i >= 0
                    && j >= 0
                    && k >= 0
                    && (i as usize) < dims[0]
                    && (j as usize) < dims[1]
                    && (k as usize) < dims[2];
                let set = if inside {
                    mask.data()[i as usize + dims[0] * (j as usize + dims[1] * k as usize)]
                } else {
                    outside
                };
                if set {
                    best = d2;
                }
            }
        }
    }
    best.sqrt()
}

/// A 4-connected piece of bone in a sagittal slab, mm.
#[derive(Debug, Clone)]
struct Section {
    centre: DVec3,
    /// Lowest z, lowest y.
    lo: DVec3,
    /// Highest z, highest y.
    hi: DVec3,
    /// Whether it touches the slab's top (the scan's top).
    cut: bool,
}

/// The bone sections in the sagittal plane at `x`, sampled every 1 mm over `y` and `z`.
fn sections(bone: &Volume<bool>, x: f64, y: (f64, f64), z: (f64, f64)) -> Vec<Section> {
    let ny = ((y.1 - y.0).max(0.0)) as usize + 1;
    let nz = ((z.1 - z.0).max(0.0)) as usize + 1;
    let point = |j: usize, k: usize| DVec3::new(x, y.0 + j as f64, z.0 + k as f64);
    let set: Vec<bool> = (0..ny * nz)
        .map(|n| at(bone, point(n % ny, n / ny), false))
        .collect();
    let mut seen = vec![false; set.len()];
    let mut out = Vec::new();
    for start in 0..set.len() {
        if !set[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        let mut stack = vec![start];
        let (mut sum, mut count) = (DVec3::ZERO, 0usize);
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        let mut cut = false;
        while let Some(n) = stack.pop() {
            let (j, k) = (n % ny, n / ny);
            let p = point(j, k);
            sum += p;
            count += 1;
            lo = lo.min(p);
            hi = hi.max(p);
            cut |= k + 1 == nz;
            let (jm, jp, km, kp) = (j > 0, j + 1 < ny, k > 0, k + 1 < nz);
            let neighbours = [
                jm.then(|| n - 1),
                jp.then(|| n + 1),
                km.then(|| n - ny),
                kp.then(|| n + ny),
                (jm && km).then(|| n - ny - 1),
                (jp && km).then(|| n - ny + 1),
                (jm && kp).then(|| n + ny - 1),
                (jp && kp).then(|| n + ny + 1),
            ];
            for m in neighbours.into_iter().flatten() {
                if set[m] && !seen[m] {
                    seen[m] = true;
                    stack.push(m);
                }
            }
        }
        // Specks below 4 mm² are noise, not bone sections.
        if count >= 4 {
            out.push(Section {
                centre: sum / count as f64,
                lo,
                hi,
                cut,
            });
        }
    }
    out
}

/// The body's extent in the top of the scan: the midline's x, the front and back y, the
/// scan's top z.
struct Frame {
    midline_x: f64,
    front_y: f64,
    back_y: f64,
    top_z: f64,
}

/// How far down from the scan's top the body's midline and depth are measured, mm.
const FRAME_DEPTH_MM: f64 = 120.0;

fn frame(body: &Volume<bool>) -> Result<Frame, String> {
    let [nx, ny, nz] = body.dims();
    let corners = (0..8).map(|c| {
        body.index_to_world(
            if c & 1 == 0 { 0.0 } else { (nx - 1) as f64 },
            if c & 2 == 0 { 0.0 } else { (ny - 1) as f64 },
            if c & 4 == 0 { 0.0 } else { (nz - 1) as f64 },
        )
    });
    let top_z = corners.fold(f64::NEG_INFINITY, |hi, p| hi.max(p.z));
    let low = top_z - FRAME_DEPTH_MM;
    let (sum_x, count, front_y, back_y) = body
        .data()
        .par_iter()
        .enumerate()
        .filter(|&(_, &b)| b)
        .map(|(v, _)| {
            body.index_to_world(
                (v % nx) as f64,
                ((v / nx) % ny) as f64,
                (v / (nx * ny)) as f64,
            )
        })
        .filter(|p| p.z >= low)
        .fold(
            || (0.0, 0usize, f64::INFINITY, f64::NEG_INFINITY),
            |(s, n, f, b), p| (s + p.x, n + 1, f.min(p.y), b.max(p.y)),
        )
        .reduce(
            || (0.0, 0usize, f64::INFINITY, f64::NEG_INFINITY),
            |a, b| (a.0 + b.0, a.1 + b.1, a.2.min(b.2), a.3.max(b.3)),
        );
    if count == 0 {
        return Err(format!(
            "no body in the top {FRAME_DEPTH_MM} mm of the scan"
        ));
    }
    Ok(Frame {
        midline_x: sum_x / count as f64,
        front_y,
        back_y,
        top_z,
    })
}

/// What a straight needle path can meet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Label {
    Outside,
    Soft,
    Bone,
    Lung,
    Vein,
    Artery,
}

/// Points along a tube's axis every 0.5 mm, with the radius there.
fn axis_samples(knots: &[(DVec3, f64)]) -> Vec<(DVec3, f64)> {
    let mut out = Vec::new();
    for w in knots.windows(2) {
        let ((a, ra), (b, rb)) = (w[0], w[1]);
        let steps = (a.distance(b) / 0.5).ceil().max(1.0) as usize;
        for s in 0..steps {
            let t = s as f64 / steps as f64;
            out.push((a + (b - a) * t, ra + (rb - ra) * t));
        }
    }
    out.extend(knots.last().copied());
    out
}

impl Masks {
    fn label(&self, p: DVec3, vein: &[(DVec3, f64)], artery: &[(DVec3, f64)]) -> Label {
        if !at(&self.body, p, false) {
            Label::Outside
        } else if at(&self.bone, p, false) {
            Label::Bone
        } else if at(&self.lung, p, false) {
            Label::Lung
        } else if tube_distance(artery, p) <= 0.0 {
            Label::Artery
        } else if tube_distance(vein, p) <= 0.0 {
            Label::Vein
        } else {
            Label::Soft
        }
    }

    /// Whether a ball of `radius` at `p` keeps [`CLEARANCE_MM`] from bone, lung and outside.
    fn clear(&self, p: DVec3, radius: f64) -> bool {
        let need = radius + CLEARANCE_MM;
        distance_to(&self.blocked, p, need, true) >= need
    }

    /// Whether the tube of `radius` from `a` to `b` is [`Masks::clear`] at its quarter points.
    fn segment_clear(&self, a: DVec3, b: DVec3, radius: f64) -> bool {
        [0.25, 0.5, 0.75]
            .into_iter()
            .all(|t| self.clear(a + (b - a) * t, radius))
    }

    /// The first point labelled `target` on the straight line from `from` along `direction`,
    /// when every point before it and every point [`PATH_CLEARANCE_MM`] beside the path is
    /// soft tissue, outside, or the target (the generator's walk).
    fn first_reached(
        &self,
        from: DVec3,
        direction: DVec3,
        target: Label,
        vein: &[(DVec3, f64)],
        artery: &[(DVec3, f64)],
    ) -> Option<(DVec3, DVec3)> {
        let dir = direction.try_normalize()?;
        let (u, v) = dir.any_orthonormal_pair();
        for step in 1..=(PATH_MAX_MM / 0.5) as usize {
            let p = from + dir * (0.5 * step as f64);
            if self.label(p, vein, artery) == target {
                return Some((dir, p));
            }
            let beside = (0..8).map(|k| {
                let a = f64::from(k) * std::f64::consts::FRAC_PI_4;
                p + (u * a.cos() + v * a.sin()) * PATH_CLEARANCE_MM
            });
            for q in std::iter::once(p).chain(beside) {
                let l = self.label(q, vein, artery);
                if l != target && !matches!(l, Label::Soft | Label::Outside) {
                    return None;
                }
            }
        }
        None
    }

    /// The body's front and back y on the line along y at `(x, z)`.
    fn depth_at(&self, frame: &Frame, x: f64, z: f64) -> Option<(f64, f64)> {
        let front = self.skin_in_front(frame, x, z)?;
        let steps = ((frame.back_y + 20.0 - front.y) / 0.25) as usize;
        let back = (0..steps)
            .map(|n| DVec3::new(x, frame.back_y + 20.0 - 0.25 * n as f64, z))
            .find(|&p| at(&self.body, p, false))?;
        Some((front.y, back.y))
    }

    /// Where a line from the front at `(x, z)` along +y first meets the body.
    fn skin_in_front(&self, frame: &Frame, x: f64, z: f64) -> Option<DVec3> {
        let start = frame.front_y - 20.0;
        let steps = ((frame.back_y - start) / 0.25) as usize;
        (0..steps)
            .map(|n| DVec3::new(x, start + 0.25 * n as f64, z))
            .find(|&p| at(&self.body, p, false))
    }

    /// The shortest distance from a tube's wall to the centre of a voxel set in `mask`, mm
    /// (up to 30 mm).
    fn wall_distance(&self, knots: &[(DVec3, f64)], mask: &Volume<bool>) -> f64 {
        axis_samples(knots)
            .par_iter()
            .map(|&(c, r)| distance_to(mask, c, r + 30.0, false) - r)
            .reduce(|| f64::INFINITY, f64::min)
    }
}

/// Places the subclavian vein and artery and the landmarks in `ct` (HU, patient LPS), on
/// `side`, with the masks `options` define (its thresholds; see the module docs). `progress`
/// hears each step. An error names what was not found.
pub fn ct_vessels(
    ct: &Volume<f32>,
    options: &SceneOptions,
    side: Side,
    progress: &mut dyn FnMut(&str),
) -> Result<CtVessels, AnatomyError> {
    progress("vessels: body, bone and lung masks");
    let masks = Masks::of(ct, options);
    let frame = frame(&masks.body).map_err(AnatomyError::BadOption)?;
    progress("vessels: the manubrium");
    let manubrium_top = manubrium_top(&masks, &frame).ok_or_else(|| {
        AnatomyError::BadOption(format!(
            "no manubrium: no bone within 8 mm of the midline (x = {:.0} mm) in the front 35 % \
             of the body",
            frame.midline_x
        ))
    })?;
    let place = Placement {
        masks: &masks,
        frame,
        side,
        sign: match side {
            Side::Right => -1.0,
            Side::Left => 1.0,
        },
        manubrium_top,
    };

    progress("vessels: the clavicle and the first rib");
    let clavicle = place.track_clavicle()?;
    let slabs = place.first_ribs(&clavicle.track);
    let first_rib: Vec<DVec3> = slabs
        .iter()
        .filter_map(|(_, _, r)| r.as_ref().map(|r| r.centre))
        .collect();
    if first_rib.is_empty() {
        return Err(AnatomyError::BadOption(
            "no first rib: no bone below the clavicle within 50 mm of it".to_owned(),
        ));
    }
    progress("vessels: routing the vein and the artery");
    let (vein, artery) = place.vessels(&slabs)?;

    progress("vessels: the lung apex");
    let lung_apex = lung_apex(&masks, place.frame.midline_x, place.sign).ok_or_else(|| {
        AnatomyError::BadOption(format!(
            "no lung apex: no lung 20 mm or more from the midline on the {} side",
            side.name()
        ))
    })?;

    progress("vessels: landmarks");
    let vessels = [vein.as_slice(), artery.as_slice()];
    let (landmarks, needle_to_vein_mm) = place.landmarks(&clavicle, lung_apex, vessels)?;

    progress("vessels: measuring clearances");
    let clearances = masks.clearances(vessels, needle_to_vein_mm);
    Ok(CtVessels {
        side,
        found: Found {
            midline_x_mm: place.frame.midline_x,
            manubrium_top,
            clavicle: clavicle.track.iter().map(|(_, s)| s.centre).collect(),
            clavicle_cut: clavicle.cut,
            first_rib,
            lung_apex,
        },
        vein,
        artery,
        landmarks,
        clearances,
    })
}

impl Masks {
    /// The masks of `ct` as [`crate::scene_from_ct`] makes them with `options`.
    fn of(ct: &Volume<f32>, options: &SceneOptions) -> Masks {
        let body = ct_body(ct, options, &mut |_| ());
        let min_voxels = voxels_in(&body, options.min_component_mm3);
        let (bone, _) = bone_mask(
            ct,
            &body,
            options.bone_hu,
            options.bone_seed_hu,
            min_voxels,
            None,
        );
        let (lung, _) = lung_mask(ct, &body, options.lung_hu, min_voxels);
        let mut blocked = bone.clone();
        blocked
            .data_mut()
            .par_iter_mut()
            .zip(lung.data().par_iter().zip(body.data().par_iter()))
            .for_each(|(b, (&l, &inside))| *b = *b || l || !inside);
        Masks {
            body,
            bone,
            lung,
            blocked,
        }
    }

    /// The clearances of the placed `[vein, artery]`, with the needle's path to the vein.
    fn clearances(
        &self,
        [vein, artery]: [&[(DVec3, f64)]; 2],
        needle_to_vein_mm: f64,
    ) -> Clearances {
        Clearances {
            vein_bone_mm: self.wall_distance(vein, &self.bone),
            vein_lung_mm: self.wall_distance(vein, &self.lung),
            artery_bone_mm: self.wall_distance(artery, &self.bone),
            artery_lung_mm: self.wall_distance(artery, &self.lung),
            artery_vein_gap_mm: axis_samples(artery)
                .iter()
                .map(|&(c, r)| tube_distance(vein, c) - r)
                .fold(f64::INFINITY, f64::min),
            needle_to_vein_mm,
        }
    }
}

/// The clavicle as tracked: its sections by distance `u` from the midline (mm, ascending).
struct Clavicle {
    track: Vec<(f64, Section)>,
    /// Whether the track's lateral end is where the clavicle leaves the scan.
    cut: bool,
    /// The track's length along its centres, mm.
    length: f64,
}

impl Clavicle {
    /// The slab of the junction of the medial and middle thirds, along the track from its
    /// medial end: a third of the tracked length, or of the generator's mean clavicle where
    /// the scan cuts it.
    fn insertion_slab(&self) -> &(f64, Section) {
        let whole = if self.cut {
            self.length.max(CLAVICLE_MEAN_MM)
        } else {
            self.length
        };
        let mut along = 0.0;
        let mut chosen = &self.track[0];
        for (n, entry) in self.track.iter().enumerate() {
            if n > 0 {
                along += self.track[n - 1].1.centre.distance(entry.1.centre);
            }
            if n == 0 || along <= whole / 3.0 + STEP_MM / 2.0 {
                chosen = entry;
            }
        }
        chosen
    }
}

/// What the vessels are placed by: the CT's masks and frame, the side and the manubrium.
struct Placement<'a> {
    masks: &'a Masks,
    frame: Frame,
    side: Side,
    /// Towards the procedure side along x: −1 on the right, +1 on the left.
    sign: f64,
    /// The manubrium's top on the midline.
    manubrium_top: DVec3,
}

impl Placement<'_> {
    /// The x at `u` mm from the midline towards the procedure side.
    fn x_at(&self, u: f64) -> f64 {
        self.frame.midline_x + self.sign * u
    }

    /// How far `p` lies from the midline towards the procedure side, mm.
    fn u_of(&self, p: DVec3) -> f64 {
        self.sign * (p.x - self.frame.midline_x)
    }

    /// The bone sections of the sagittal slab at `u`, from 5 mm before the body's front to
    /// its back and from 60 mm below the manubrium's top to the scan's top.
    fn slab(&self, u: f64) -> Vec<Section> {
        let window_y = (self.frame.front_y - 5.0, self.frame.back_y);
        let window_z = (self.manubrium_top.z - 60.0, self.frame.top_z);
        sections(&self.masks.bone, self.x_at(u), window_y, window_z)
    }

    /// The clavicle's seed at [`SEED_U_MM`]: the highest rod-like section above the
    /// manubrium's top less 10 mm in the front 45 % of the body's depth at its own level.
    fn clavicle_seed(&self) -> Result<Section, AnatomyError> {
        let (masks, frame, top) = (self.masks, &self.frame, self.manubrium_top);
        self.slab(SEED_U_MM)
            .into_iter()
            .filter(|s| {
                masks
                    .depth_at(frame, s.centre.x, s.centre.z)
                    .is_some_and(|(front, back)| s.centre.y < front + 0.45 * (back - front))
                    && s.centre.z >= top.z - 10.0
            })
            .filter(rod)
            .max_by(|a, b| a.centre.z.total_cmp(&b.centre.z))
            .ok_or_else(|| {
                AnatomyError::BadOption(format!(
                    "no clavicle: no rod-like bone above the manubrium's top (z = {:.0} mm) less 10 mm at \
                     {SEED_U_MM} mm from the midline on the {} side",
                    top.z,
                    self.side.name()
                ))
            })
    }

    /// The clavicle tracked from its seed medially and laterally, slab by slab, to the
    /// nearest rod-like section within 10 mm of the last; refused when shorter than
    /// [`MIN_CLAVICLE_MM`].
    fn track_clavicle(&self) -> Result<Clavicle, AnatomyError> {
        let seed = self.clavicle_seed()?;
        let mut track: Vec<(f64, Section)> = vec![(SEED_U_MM, seed.clone())];
        let mut cut = false;
        for dir in [-1.0, 1.0] {
            let mut previous = seed.clone();
            let mut u = SEED_U_MM;
            loop {
                u += dir * STEP_MM;
                if !(5.0..=200.0).contains(&u) {
                    break;
                }
                let next = self
                    .slab(u)
                    .into_iter()
                    .filter(|s| s.centre.distance(previous.centre) <= 10.0)
                    .min_by(|a, b| {
                        a.centre
                            .distance(previous.centre)
                            .total_cmp(&b.centre.distance(previous.centre))
                    });
                let Some(next) = next.filter(rod) else { break };
                if next.cut {
                    cut |= dir > 0.0;
                    break;
                }
                track.push((u, next.clone()));
                previous = next;
            }
        }
        track.sort_by(|a, b| a.0.total_cmp(&b.0));
        let length: f64 = track
            .windows(2)
            .map(|w| w[0].1.centre.distance(w[1].1.centre))
            .sum();
        if length < MIN_CLAVICLE_MM {
            return Err(AnatomyError::BadOption(format!(
                "no clavicle: the bone above the first rib at {SEED_U_MM} mm from the midline runs \
                 only {length:.0} mm laterally (at least {MIN_CLAVICLE_MM} mm wanted)"
            )));
        }
        Ok(Clavicle { track, cut, length })
    }

    /// Each clavicle section with the first rib under it: the section of its slab below it
    /// nearest it (within 50 mm).
    fn first_ribs(&self, track: &[(f64, Section)]) -> Vec<(f64, Section, Option<Section>)> {
        track
            .par_iter()
            .map(|(u, clavicle)| {
                let rib = self
                    .slab(*u)
                    .into_iter()
                    .filter(|s| {
                        s.centre.z < clavicle.centre.z - 3.0
                            && s.centre.distance(clavicle.centre) <= 50.0
                    })
                    .min_by(|a, b| {
                        a.centre
                            .distance(clavicle.centre)
                            .total_cmp(&b.centre.distance(clavicle.centre))
                    });
                (*u, clavicle.clone(), rib)
            })
            .collect()
    }

    /// The vein's and the artery's knots, routed through the candidates between each slab's
    /// clavicle and first rib.
    fn vessels(
        &self,
        slabs: &[(f64, Section, Option<Section>)],
    ) -> Result<(Knots, Knots), AnatomyError> {
        let r_v = VEIN_DIAMETER_MM / 2.0;
        let r_a = ARTERY_DIAMETER_MM / 2.0;
        let candidates: Vec<(f64, Vec<Candidate>)> = slabs
            .iter()
            .map(|(u, clavicle, rib)| {
                let c = rib.as_ref().map_or_else(Vec::new, |rib| {
                    slab_candidates(self.masks, clavicle, rib, r_v, r_a)
                });
                (*u, c)
            })
            .collect();
        route(self.masks, &candidates, r_v, r_a).ok_or_else(|| {
            AnatomyError::BadOption(format!(
                "no room for the vein: no {MIN_VESSEL_MM} mm run between the clavicle and the first \
                 rib where a {VEIN_DIAMETER_MM} mm vein and a {ARTERY_DIAMETER_MM} mm artery keep \
                 {CLEARANCE_MM} mm from bone and lung"
            ))
        })
    }

    /// Every landmark of [`landmark::ALL`] (see the module docs), and the distance from the
    /// insertion site to the vein's wall on the line to `vein_target` (NaN if not reached).
    fn landmarks(
        &self,
        clavicle: &Clavicle,
        lung_apex: DVec3,
        [vein, artery]: [&[(DVec3, f64)]; 2],
    ) -> Result<(Vec<(String, DVec3)>, f64), AnatomyError> {
        let (masks, frame) = (self.masks, &self.frame);
        let (u_ins, at_ins) = clavicle.insertion_slab();
        let x_ins = self.x_at(*u_ins);
        let insertion = masks
            .skin_in_front(frame, x_ins, at_ins.lo.z - INSERTION_BELOW_MM)
            .ok_or_else(|| {
                AnatomyError::BadOption(format!(
                    "no skin in front of x = {x_ins:.0} mm below the clavicle"
                ))
            })?;
        let reach = |aim: DVec3, target: Label| {
            masks.first_reached(insertion, aim - insertion, target, vein, artery)
        };
        let vein_target = vein
            .iter()
            .map(|k| k.0)
            .filter(|&p| self.u_of(p) >= u_ins - 30.0)
            .find(|&p| reach(p, Label::Vein).is_some())
            .ok_or_else(|| {
                AnatomyError::BadOption(format!(
                    "no vein_target: no point of the vein reached by a straight needle from the \
                     insertion site ({:.1}, {:.1}, {:.1}) mm clear of bone, lung and the artery",
                    insertion.x, insertion.y, insertion.z
                ))
            })?;
        let mut by_slab: Vec<DVec3> = artery.iter().map(|k| k.0).collect();
        by_slab.sort_by(|a, b| {
            (self.u_of(*a) - u_ins)
                .abs()
                .total_cmp(&(self.u_of(*b) - u_ins).abs())
        });
        let artery_target = by_slab
            .into_iter()
            .find(|&p| reach(p, Label::Artery).is_some())
            .ok_or_else(|| {
                AnatomyError::BadOption(
                    "no artery_target: no point of the artery reached by a straight needle from \
                     the insertion site clear of bone, lung and the vein"
                        .to_owned(),
                )
            })?;
        let pleura_target = pleura_target(masks, frame.midline_x, self.sign, lung_apex, &|aim| {
            reach(aim, Label::Lung).map(|(dir, p)| p - dir * 0.75)
        })
        .ok_or_else(|| {
            AnatomyError::BadOption(
                "no pleura_target: no lung near the apex reached by a straight needle from the \
                 insertion site clear of bone and vessels"
                    .to_owned(),
            )
        })?;
        let skin_in_front = |p: DVec3, what: &str| {
            masks
                .skin_in_front(frame, p.x, p.z)
                .ok_or_else(|| AnatomyError::BadOption(format!("no skin in front of {what}")))
        };
        let notch_level = DVec3::new(frame.midline_x, 0.0, self.manubrium_top.z);
        let sternal_notch = skin_in_front(notch_level, "the manubrium's top")?;
        let clavicle_point = skin_in_front(at_ins.centre, "the clavicle")?;
        let needle_to_vein_mm =
            reach(vein_target, Label::Vein).map_or(f64::NAN, |(_, p)| p.distance(insertion));
        let landmarks = [
            (landmark::INSERTION_SITE, insertion),
            (landmark::VEIN_TARGET, vein_target),
            (landmark::ARTERY_TARGET, artery_target),
            (landmark::PLEURA_TARGET, pleura_target),
            (landmark::STERNAL_NOTCH, sternal_notch),
            (landmark::CLAVICLE_POINT, clavicle_point),
        ]
        .into_iter()
        .map(|(n, p)| (n.to_owned(), p))
        .collect();
        Ok((landmarks, needle_to_vein_mm))
    }
}

/// Whether a bone section is rod-like: at most 30 mm across (an adult clavicle is 1–2 cm
/// thick, Gray's Anatomy, and a sagittal slab cuts it obliquely).
fn rod(s: &Section) -> bool {
    (s.hi - s.lo).max_element() <= 30.0
}

/// The manubrium's top: among bone voxels within 8 mm of the midline in the front 35 % of the
/// body's depth, the 20th highest (mm).
fn manubrium_top(masks: &Masks, frame: &Frame) -> Option<DVec3> {
    let bone = &masks.bone;
    let [nx, ny, _] = bone.dims();
    let limit_y = frame.front_y + 0.35 * (frame.back_y - frame.front_y);
    let mut points: Vec<DVec3> = bone
        .data()
        .par_iter()
        .enumerate()
        .filter(|&(_, &b)| b)
        .map(|(v, _)| {
            bone.index_to_world(
                (v % nx) as f64,
                ((v / nx) % ny) as f64,
                (v / (nx * ny)) as f64,
            )
        })
        .filter(|p| (p.x - frame.midline_x).abs() <= 8.0 && p.y <= limit_y)
        .collect();
    points.sort_by(|a, b| b.z.total_cmp(&a.z));
    points.get(19).copied()
}

/// The highest lung voxel at least 20 mm from the midline on the side `sign` (mm).
fn lung_apex(masks: &Masks, midline_x: f64, sign: f64) -> Option<DVec3> {
    let lung = &masks.lung;
    let [nx, ny, _] = lung.dims();
    lung.data()
        .par_iter()
        .enumerate()
        .filter(|&(_, &b)| b)
        .map(|(v, _)| {
            lung.index_to_world(
                (v % nx) as f64,
                ((v / nx) % ny) as f64,
                (v / (nx * ny)) as f64,
            )
        })
        .filter(|p| sign * (p.x - midline_x) >= 20.0)
        .max_by(|a, b| a.z.total_cmp(&b.z))
}

/// The highest point over the lung near `apex` (its boundary voxels on the side, within
/// 40 mm below the apex) for which `reach` gives a point.
fn pleura_target(
    masks: &Masks,
    midline_x: f64,
    sign: f64,
    apex: DVec3,
    reach: &(dyn Fn(DVec3) -> Option<DVec3> + Sync),
) -> Option<DVec3> {
    let lung = &masks.lung;
    let [nx, ny, nz] = lung.dims();
    let d = lung.data();
    let mut boundary: Vec<DVec3> = (0..d.len())
        .into_par_iter()
        .filter(|&v| {
            let (i, j, k) = (v % nx, (v / nx) % ny, v / (nx * ny));
            d[v] && (i == 0
                || j == 0
                || k == 0
                || i + 1 == nx
                || j + 1 == ny
                || k + 1 == nz
                || !d[v - 1]
                || !d[v + 1]
                || !d[v - nx]
                || !d[v + nx]
                || !d[v - nx * ny]
                || !d[v + nx * ny])
        })
        .map(|v| {
            lung.index_to_world(
                (v % nx) as f64,
                ((v / nx) % ny) as f64,
                (v / (nx * ny)) as f64,
            )
        })
        .filter(|p| sign * (p.x - midline_x) >= 20.0 && p.z >= apex.z - 40.0)
        .collect();
    boundary.sort_by(|a, b| b.z.total_cmp(&a.z));
    let stride = (boundary.len() / 400).max(1);
    let candidates: Vec<DVec3> = boundary.into_iter().step_by(stride).collect();
    candidates
        .par_iter()
        .filter_map(|&aim| reach(aim))
        .max_by(|a, b| a.z.total_cmp(&b.z))
}

/// One slab's candidate centres for the vein and the artery, and how far they lie from the
/// generator's positions (mm, summed over the two).
#[derive(Debug, Clone, Copy)]
struct Candidate {
    vein: DVec3,
    artery: DVec3,
    cost: f64,
}

/// The candidate centres in the slab of `clavicle` and `rib`: every vein centre on a
/// [`CANDIDATE_GRID_MM`] grid between them (above the rib's centre, below the clavicle's
/// centre, within 15 mm before and behind either) where the vein keeps [`CLEARANCE_MM`], each
/// with its artery at the clear elevation nearest [`ARTERY_ELEVATION_DEG`] (from 0°, level
/// behind the vein, to 90°, above it: posterior and superior) in the slab, as the generator
/// places it. The cost is the vein's distance
/// from the generator's position (its top [`SUBCLAVIUS_MM`] below the clavicle's lower
/// surface, under its centre) plus the artery's from its position at 65° behind that vein.
fn slab_candidates(
    masks: &Masks,
    clavicle: &Section,
    rib: &Section,
    r_v: f64,
    r_a: f64,
) -> Vec<Candidate> {
    let x = clavicle.centre.x;
    let wanted = DVec3::new(x, clavicle.centre.y, clavicle.lo.z - SUBCLAVIUS_MM - r_v);
    let reach = r_v + ARTERY_VEIN_GAP_MM + r_a;
    // Behind and above in the slab, as the generator draws it.
    let (back, up) = (DVec3::Y, DVec3::Z);
    let offset = |deg: f64| {
        let e = f64::to_radians(deg);
        (back * e.cos() + up * e.sin()) * reach
    };
    let wanted_artery = wanted + offset(ARTERY_ELEVATION_DEG);
    let y0 = clavicle.lo.y.min(rib.lo.y) - 15.0;
    let y1 = clavicle.hi.y.max(rib.hi.y) + 15.0;
    let (z0, z1) = (rib.centre.z, clavicle.centre.z);
    let ny = ((y1 - y0) / CANDIDATE_GRID_MM) as usize + 1;
    let nz = ((z1 - z0).max(0.0) / CANDIDATE_GRID_MM) as usize + 1;
    let mut elevations: Vec<f64> = (0..=18).map(|n| 5.0 * f64::from(n)).collect();
    elevations.sort_by(|a, b| {
        (a - ARTERY_ELEVATION_DEG)
            .abs()
            .total_cmp(&(b - ARTERY_ELEVATION_DEG).abs())
    });
    (0..ny * nz)
        .into_par_iter()
        .filter_map(|n| {
            let vein = DVec3::new(
                x,
                y0 + (n % ny) as f64 * CANDIDATE_GRID_MM,
                z0 + (n / ny) as f64 * CANDIDATE_GRID_MM,
            );
            if !masks.clear(vein, r_v) {
                return None;
            }
            let artery = elevations
                .iter()
                .map(|&deg| vein + offset(deg))
                .find(|&a| masks.clear(a, r_a))?;
            Some(Candidate {
                vein,
                artery,
                cost: vein.distance(wanted) + artery.distance(wanted_artery),
            })
        })
        .collect()
}

/// The vessels along the clavicle: in each run of adjacent slabs with candidates, the
/// sequence of one candidate per slab that minimises the summed cost plus
/// [`BEND_COST_PER_MM`] times the squared moves of the two centres between slabs divided by
/// the slab step (a dynamic programme), cut where the straight segments between knots are not
/// clear (checked at their quarter points); the longest piece of at least [`MIN_VESSEL_MM`]: the
/// vein's and the artery's knots.
fn route(
    masks: &Masks,
    slabs: &[(f64, Vec<Candidate>)],
    r_v: f64,
    r_a: f64,
) -> Option<(Knots, Knots)> {
    let adjacent = |a: f64, b: f64| (a - b).abs() <= STEP_MM * 1.5;
    let mut pieces: Vec<Vec<Candidate>> = Vec::new();
    let mut start = 0;
    while start < slabs.len() {
        let mut end = start;
        while end < slabs.len() && !slabs[end].1.is_empty() {
            if end > start && !adjacent(slabs[end - 1].0, slabs[end].0) {
                break;
            }
            end += 1;
        }
        if end > start {
            pieces.extend(split_where_blocked(
                masks,
                best_sequence(masks, &slabs[start..end], r_v, r_a),
                r_v,
                r_a,
            ));
            start = end;
        } else {
            start += 1;
        }
    }
    let length =
        |p: &[Candidate]| -> f64 { p.windows(2).map(|w| w[0].vein.distance(w[1].vein)).sum() };
    let best = pieces
        .into_iter()
        .max_by(|a, b| length(a).total_cmp(&length(b)))?;
    (length(&best) >= MIN_VESSEL_MM).then(|| {
        (
            best.iter().map(|c| (c.vein, r_v)).collect(),
            best.iter().map(|c| (c.artery, r_a)).collect(),
        )
    })
}

/// The cheapest sequence of one candidate per slab (Viterbi over adjacent slabs).
fn best_sequence(
    masks: &Masks,
    slabs: &[(f64, Vec<Candidate>)],
    r_v: f64,
    r_a: f64,
) -> Vec<Candidate> {
    let bend = |a: &Candidate, b: &Candidate| {
        let yz = |d: DVec3| d.y * d.y + d.z * d.z;
        BEND_COST_PER_MM * (yz(a.vein - b.vein) + yz(a.artery - b.artery)) / STEP_MM
    };
    let mut total: Vec<f64> = slabs[0].1.iter().map(|c| c.cost).collect();
    let mut from: Vec<Vec<usize>> = vec![Vec::new()];
    for w in slabs.windows(2) {
        let (previous, next) = (&w[0].1, &w[1].1);
        let step: Vec<(f64, usize)> = next
            .par_iter()
            .map(|c| {
                let mut options: Vec<(f64, usize)> = previous
                    .iter()
                    .enumerate()
                    .filter(|&(i, _)| total[i].is_finite())
                    .map(|(i, p)| (total[i] + bend(p, c) + c.cost, i))
                    .collect();
                options.sort_by(|a, b| a.0.total_cmp(&b.0));
                // The cheapest predecessor whose segment to `c` is clear at its quarter points.
                options
                    .into_iter()
                    .take(SEGMENT_TRIES)
                    .find(|&(_, i)| {
                        let p = &previous[i];
                        masks.segment_clear(p.vein, c.vein, r_v)
                            && masks.segment_clear(p.artery, c.artery, r_a)
                    })
                    .unwrap_or((f64::INFINITY, 0))
            })
            .collect();
        total = step.iter().map(|s| s.0).collect();
        from.push(step.iter().map(|s| s.1).collect());
    }
    let mut i = total
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(i, _)| i);
    let mut out = Vec::with_capacity(slabs.len());
    for s in (0..slabs.len()).rev() {
        out.push(slabs[s].1[i]);
        if s > 0 {
            i = from[s][i];
        }
    }
    out.reverse();
    out
}

/// `sequence` cut where the segment between two knots is not clear at its quarter points.
fn split_where_blocked(
    masks: &Masks,
    sequence: Vec<Candidate>,
    r_v: f64,
    r_a: f64,
) -> Vec<Vec<Candidate>> {
    let mut pieces: Vec<Vec<Candidate>> = vec![Vec::new()];
    for c in sequence {
        if let Some(last) = pieces.last().and_then(|p| p.last()) {
            let joined = masks.segment_clear(last.vein, c.vein, r_v)
                && masks.segment_clear(last.artery, c.artery, r_a);
            if !joined {
                pieces.push(Vec::new());
            }
        }
        if let Some(p) = pieces.last_mut() {
            p.push(c);
        }
    }
    pieces
}

/// A tube's surface: the zero level of its distance sampled on a [`TUBE_GRID_MM`] grid,
/// decimated as `surface` says (no smoothing: the level is already smooth).
fn tube_mesh(knots: &[(DVec3, f64)], surface: &SurfaceOptions) -> Result<TriMesh, AnatomyError> {
    let r = knots.iter().map(|k| k.1).fold(0.0, f64::max);
    let (lo, hi) = knots.iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), k| (lo.min(k.0), hi.max(k.0)),
    );
    let lo = lo - DVec3::splat(r + 2.0);
    let hi = hi + DVec3::splat(r + 2.0);
    let n = ((hi - lo) / TUBE_GRID_MM).ceil();
    let dims = [n.x as usize + 1, n.y as usize + 1, n.z as usize + 1];
    let [nx, ny, _] = dims;
    let data: Vec<f32> = (0..dims[0] * dims[1] * dims[2])
        .into_par_iter()
        .map(|v| {
            let p = lo
                + DVec3::new(
                    (v % nx) as f64,
                    ((v / nx) % ny) as f64,
                    (v / (nx * ny)) as f64,
                ) * TUBE_GRID_MM;
            -tube_distance(knots, p) as f32
        })
        .collect();
    let volume = Volume::new(dims, [TUBE_GRID_MM; 3], lo, data)?;
    let mesh = crate::marching_cubes(&volume, 0.0)?;
    match surface.target_triangles {
        Some(t) => crate::decimate(&mesh, t),
        None => Ok(mesh),
    }
}
