//! The scan lines' geometry: each line's crossings with the tissue meshes, the media along it
//! in order of depth, its compression under the press, and the vein's wall tented by a
//! needle; and the cache of the crossings that do not change with the press, so that a held
//! probe (pressing, a needle moving) casts only against the vessels.
//!
//! A line is cast in the *undeformed* tissue, from [`START_BACK_MM`] behind the rest face
//! (outside the body) along the beam; its depths are rest depths from the rest face. The
//! highest-priority tissue containing a point is its medium (`clem_sim::tissue::priority`,
//! as for the needle); the skin deeper than its thickness is generic soft tissue.

use crate::acoustics::Medium;
use crate::bmode::{FrameRequest, MAX_PRESS_MM, NO_TISSUE, NeedleState, UltrasoundScene};
use crate::press::{Collapse, FLOOR_MAX_MM, LineCompression, ProbeMaterial};
use crate::probe::ProbePose;
use clem_geom::{DVec3, RayCaster, RayHit};
use clem_scene::TissueRole;
use rayon::prelude::*;
use std::sync::{Arc, Mutex};

/// The scan starts this far behind the rest face (outside the body), mm, so that every tissue
/// is entered from outside along the line.
const START_BACK_MM: f64 = 30.0;

/// One boundary crossed along a line, at rest depth `t` (from the rest face).
#[derive(Debug, Clone, Copy)]
struct Crossing {
    /// Rest depth, mm.
    t: f64,
    /// The tissue's index in the scene.
    tissue: usize,
    /// |cos| of the incidence angle.
    cos: f64,
}

/// A stretch of one medium along a line, from rest depth `t0`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Segment {
    /// Rest depth of its upper boundary, mm.
    pub(crate) t0: f64,
    /// What the beam meets in it.
    pub(crate) medium: Medium,
    /// The scene tissue shown, or [`NO_TISSUE`].
    pub(crate) label: u16,
    /// |cos| of the incidence angle at its upper boundary.
    pub(crate) cos: f64,
}

/// One scan line's geometry.
#[derive(Debug, Clone, Default)]
pub(crate) struct Line {
    /// The media in order of depth, the first from minus infinity.
    pub(crate) segments: Vec<Segment>,
    /// Rest depth ↔ pressed depth along the line.
    pub(crate) compression: LineCompression,
    /// Rest depth of the first vein entry, for the needle's tent, mm.
    vein_entry: Option<f64>,
    /// Rest depth of the first vein exit after it, mm.
    vein_exit: Option<f64>,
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

/// The static crossings of every line of a frame, one list per image column (empty outside
/// the aperture).
type StaticCrossings = Arc<Vec<Vec<Crossing>>>;

/// The static crossings of the last frame's lines and what they were cast for.
#[derive(Debug, Default)]
pub(crate) struct LineCache(Mutex<Option<(StaticKey, StaticCrossings)>>);

impl LineCache {
    /// The crossings cached for `key`, or else those `cast` makes, cached in their place.
    fn get_or_cast(
        &self,
        key: StaticKey,
        cast: impl FnOnce() -> Vec<Vec<Crossing>>,
    ) -> StaticCrossings {
        let cached = self.0.lock().ok().and_then(|c| {
            c.as_ref()
                .filter(|(k, _)| *k == key)
                .map(|(_, lines)| lines.clone())
        });
        if let Some(lines) = cached {
            return lines;
        }
        let lines = Arc::new(cast());
        if let Ok(mut c) = self.0.lock() {
            *c = Some((key, lines.clone()));
        }
        lines
    }
}

/// Whether a tissue is a vessel: its crossings change with the press (its collapse), so they
/// are cast per frame.
fn is_vessel(role: TissueRole) -> bool {
    matches!(role, TissueRole::Vein | TissueRole::Artery)
}

/// A scan line's ray: from [`START_BACK_MM`] behind the rest face along the beam.
#[derive(Debug, Clone, Copy)]
struct Ray {
    /// Its origin, mm.
    start: DVec3,
    /// The beam's unit direction.
    dir: DVec3,
    /// How far it is cast, mm.
    reach_mm: f64,
}

impl Ray {
    /// The ray of the line at lateral `x_mm` under `pose`, cast `reach_mm` far.
    fn new(pose: &ProbePose, x_mm: f64, reach_mm: f64) -> Self {
        Self {
            start: pose.point(x_mm, -START_BACK_MM, 0.0),
            dir: pose.axial,
            reach_mm,
        }
    }

    /// Appends its crossings with `caster`'s mesh (tissue `tissue`) to `out`.
    fn push_crossings(
        &self,
        out: &mut Vec<Crossing>,
        caster: &RayCaster,
        tissue: usize,
        scratch: &mut Vec<RayHit>,
    ) {
        caster.crossings(self.start, self.dir, self.reach_mm, scratch);
        out.extend(scratch.iter().map(|h| Crossing {
            t: h.t_mm - START_BACK_MM,
            tissue,
            cos: h.normal.dot(self.dir).abs(),
        }));
    }

    /// Appends its crossings with the collapsed vessel `c` to `out`: the vessel's rest mesh
    /// (`caster`) cast along the ray mapped back by the collapse.
    fn push_collapsed_crossings(
        &self,
        out: &mut Vec<Crossing>,
        caster: &RayCaster,
        c: &Collapse,
        scratch: &mut Vec<RayHit>,
    ) {
        let dir = self.dir;
        let o = c.rest_point(self.start);
        let d = c.linear(dir);
        let scale = d.length();
        caster.crossings(o, d, self.reach_mm * scale, scratch);
        out.extend(scratch.iter().map(|h| {
            let n = h.normal;
            // Normals map with the transpose of the deformed-to-rest map.
            let nd = c.linear(n).normalize_or(n);
            Crossing {
                t: h.t_mm / scale - START_BACK_MM,
                tissue: c.tissue,
                cos: nd.dot(dir).abs(),
            }
        }));
    }
}

/// The media along a line from its sorted crossings, and the depths the press and the
/// needle need.
struct Media {
    /// The media in order of depth, the first (gel) from minus infinity.
    segments: Vec<Segment>,
    /// Rest depth of the first skin entry, mm.
    skin_entry: Option<f64>,
    /// Rest depth of the first bone or lung entry, mm.
    floor: Option<f64>,
    /// Rest depth of the first vein entry, mm.
    vein_entry: Option<f64>,
    /// Rest depth of the first vein exit after it, mm.
    vein_exit: Option<f64>,
}

/// `segments` with the skin deeper than rest depth `deep` turned into generic soft tissue.
fn below_the_skin(segments: &[Segment], deep: f64) -> Vec<Segment> {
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
    out
}

impl UltrasoundScene {
    /// Every scan line of a frame, one per image column (`None` outside the aperture): the
    /// static crossings (cached for a held probe) and the vessels', collapsed by `collapses`,
    /// with the press of a probe of `material`.
    pub(crate) fn lines(
        &self,
        req: &FrameRequest,
        material: &ProbeMaterial,
        collapses: &[Collapse],
    ) -> Vec<Option<Line>> {
        let im = &req.imaging;
        let key = StaticKey {
            pose: req.pose,
            width_px: im.width_px,
            mm_per_px: im.mm_per_px(),
            width_mm: im.width_mm,
            depth_mm: im.depth_mm,
        };
        let statics = self.statics.get_or_cast(key, || {
            (0..im.width_px as usize)
                .into_par_iter()
                .map_init(Vec::new, |scratch, i| {
                    if im.in_aperture(i) {
                        self.static_crossings(&req.pose, im.depth_mm, im.line_x_mm(i), scratch)
                    } else {
                        Vec::new()
                    }
                })
                .collect()
        });
        (0..im.width_px as usize)
            .into_par_iter()
            .map_init(Vec::new, |scratch, i| {
                im.in_aperture(i).then(|| {
                    let crossings =
                        self.crossings(req, collapses, &statics[i], im.line_x_mm(i), scratch);
                    self.line(req, material, &crossings)
                })
            })
            .collect()
    }

    /// The crossings of one line with the tissues that do not change with the press (all
    /// but the vessels), as rest depths from the face. They depend on the pose and the line
    /// only, so a held probe reuses them ([`LineCache`]).
    fn static_crossings(
        &self,
        pose: &ProbePose,
        depth_mm: f64,
        x_mm: f64,
        scratch: &mut Vec<RayHit>,
    ) -> Vec<Crossing> {
        let ray = Ray::new(pose, x_mm, START_BACK_MM + MAX_PRESS_MM + depth_mm + 1.0);
        let mut crossings: Vec<Crossing> = Vec::with_capacity(32);
        for (i, t) in self.tissues.iter().enumerate() {
            if !is_vessel(t.role) {
                ray.push_crossings(&mut crossings, &t.caster, i, scratch);
            }
        }
        crossings
    }

    /// All crossings of the line at lateral `x_mm`, sorted by depth: its static crossings and
    /// the vessels' (cast along the line mapped by each vessel's collapse).
    fn crossings(
        &self,
        req: &FrameRequest,
        collapses: &[Collapse],
        statics: &[Crossing],
        x_mm: f64,
        scratch: &mut Vec<RayHit>,
    ) -> Vec<Crossing> {
        let reach_mm = START_BACK_MM + req.press_mm + req.imaging.depth_mm + 1.0;
        let ray = Ray::new(&req.pose, x_mm, reach_mm);
        let mut crossings: Vec<Crossing> = Vec::with_capacity(statics.len() + 8);
        crossings.extend_from_slice(statics);
        for (i, t) in self.tissues.iter().enumerate() {
            if !is_vessel(t.role) {
                continue;
            }
            match collapses.iter().find(|c| c.tissue == i) {
                Some(c) => ray.push_collapsed_crossings(&mut crossings, &t.caster, c, scratch),
                None => ray.push_crossings(&mut crossings, &t.caster, i, scratch),
            }
        }
        crossings.sort_by(|a, b| a.t.total_cmp(&b.t));
        crossings
    }

    /// The media along a line from its sorted crossings: at each crossing, the
    /// highest-priority tissue the line is inside.
    fn media(&self, crossings: &[Crossing]) -> Media {
        let mut inside = vec![false; self.tissues.len()];
        let mut media = Media {
            segments: vec![Segment {
                t0: f64::NEG_INFINITY,
                medium: Medium::Gel,
                label: NO_TISSUE,
                cos: 1.0,
            }],
            skin_entry: None,
            floor: None,
            vein_entry: None,
            vein_exit: None,
        };
        for c in crossings {
            inside[c.tissue] = !inside[c.tissue];
            let role = self.tissues[c.tissue].role;
            if c.tissue == self.skin && inside[c.tissue] && media.skin_entry.is_none() {
                media.skin_entry = Some(c.t);
            }
            if inside[c.tissue]
                && matches!(role, TissueRole::Bone | TissueRole::Lung)
                && media.floor.is_none()
            {
                media.floor = Some(c.t);
            }
            if role == TissueRole::Vein {
                if inside[c.tissue] && media.vein_entry.is_none() {
                    media.vein_entry = Some(c.t);
                } else if !inside[c.tissue]
                    && media.vein_entry.is_some()
                    && media.vein_exit.is_none()
                {
                    media.vein_exit = Some(c.t);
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
            let last = media.segments.last().map(|s| (s.medium, s.label));
            if last != Some((medium, label)) {
                media.segments.push(Segment {
                    t0: c.t,
                    medium,
                    label,
                    cos: c.cos,
                });
            }
        }
        media
    }

    /// One scan line from its sorted crossings: its media, the skin below its thickness as
    /// soft tissue, and its compression by the press of a probe of `material` over the soft
    /// tissue between the skin and the floor (bone or lung, or [`FLOOR_MAX_MM`] deep).
    fn line(&self, req: &FrameRequest, material: &ProbeMaterial, crossings: &[Crossing]) -> Line {
        let media = self.media(crossings);
        let (segments, compression) = match media.skin_entry {
            Some(skin_t) => {
                let floor_mm = media.floor.map_or(FLOOR_MAX_MM, |f| f - skin_t);
                (
                    below_the_skin(
                        &media.segments,
                        skin_t + self.needle_model.skin_thickness_mm,
                    ),
                    LineCompression::new(material, req.press_mm, skin_t, floor_mm),
                )
            }
            None => (media.segments, LineCompression::default()),
        };
        Line {
            segments,
            compression,
            vein_entry: media.vein_entry,
            vein_exit: media.vein_exit,
        }
    }
}

/// The vein's upper wall pushed ahead of a tenting needle: on the lines near the tip's lateral
/// position, the wall's rest depth moves down by a Gaussian bump (σ = 2 mm, chosen: about the
/// dent a needle makes in a vein's wall on video) whose peak puts the wall at the tip, faded
/// with the tip's distance from the plane. An approximation of the membrane's 3D tent: only
/// the wall's position along each line moves, not the tissue beside it.
pub(crate) fn tent(lines: &mut [Option<Line>], req: &FrameRequest, n: &NeedleState) {
    const SIGMA_MM: f64 = 2.0;
    let x_of = |i: usize| req.imaging.line_x_mm(i);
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
