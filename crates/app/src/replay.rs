//! Watching a recorded procedure again in the window (issue 14 item 5): its session log played
//! back through [`clem_sim::PlaybackDevice`] in the window's [`clem_sim::LiveSession`], so the
//! skin, the needle, the force trace and the outcome are what the recorded run made; the skin
//! see-through ([`REPLAY_SKIN_OPACITY`]) and the needle tip's path inside the body drawn as a
//! trail of beads ([`PathMarkers`]); the ultrasound probe, where the log kept its placements,
//! where it was at each moment (so the docked image is the one the trainee saw).

use anyhow::{Context, Result, bail};
use clem_render::{Material, MeshHandle, Renderer};
use clem_sim::{Log, ProbePlacement, SessionConfig, Snapshot, config_hash, placement_at, read_log};
use glam::{DMat4, DVec3};
use std::path::{Path, PathBuf};

/// The skin's opacity while a procedure is replayed (the vessels and the needle show through).
pub const REPLAY_SKIN_OPACITY: f32 = 0.3;

/// The beads of the needle's path: at most this many, spread evenly over the path so far.
pub const PATH_BEADS: usize = 96;

/// A bead's radius, mm (chosen: wider than the 18 G needle's 0.64 mm, so that the path shows
/// along the needle in the body as well as where the needle was withdrawn from).
pub const BEAD_RADIUS_MM: f64 = 0.9;

/// A tip position joins the path when it is this far from the last one, mm.
const PATH_STEP_MM: f64 = 0.5;

/// The bead colour (sRGB, a yellow that stands out against skin, vein and artery).
const BEAD_COLOUR: [f32; 3] = [1.0, 0.85, 0.2];

/// What the window starts by replaying.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReplaySource {
    /// The session log.
    pub log: PathBuf,
    /// What it is, for the panel ("procedure 12 of Ann").
    pub label: String,
}

/// A replay in progress.
#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    /// What is replayed, for the panel ("procedure 12", or the log's file name).
    pub label: String,
    /// The skin opacity to go back to afterwards.
    pub saved_opacity: f32,
    /// The needle tip's positions inside the body so far, mm.
    path: Vec<DVec3>,
    /// The ultrasound probe's placements the log keeps, in time order.
    pub probes: Vec<ProbePlacement>,
}

impl Replay {
    /// A replay of `label` with the probe's logged `probes`, returning the skin to
    /// `saved_opacity` when it ends.
    pub fn new(label: impl Into<String>, saved_opacity: f32, probes: Vec<ProbePlacement>) -> Self {
        Self {
            label: label.into(),
            saved_opacity,
            path: Vec::new(),
            probes,
        }
    }

    /// Where the probe was at session time `t_s` (`None` before its first placement).
    pub fn probe_at(&self, t_s: f64) -> Option<&ProbePlacement> {
        placement_at(&self.probes, t_s)
    }

    /// Adds the snapshot's tip to the path when the needle is in the body and has moved;
    /// returns whether the path grew (the beads then need placing again).
    pub fn track(&mut self, s: &Snapshot) -> bool {
        let grows = s.inserted
            && s.tip_mm.is_finite()
            && self
                .path
                .last()
                .is_none_or(|p| p.distance(s.tip_mm) >= PATH_STEP_MM);
        if grows {
            self.path.push(s.tip_mm);
        }
        grows
    }

    /// The path so far, mm.
    pub fn path(&self) -> &[DVec3] {
        &self.path
    }
}

/// Reads a session log for replay and checks that it was recorded with `config` (the same
/// parameter sets and device model: its header's hash), else says which options differ.
pub fn read_replay_log(path: &Path, config: &SessionConfig) -> Result<Log> {
    let log = read_log(path).with_context(|| format!("cannot read {}", path.display()))?;
    let hash = config_hash(config)?;
    if log.header.config_hash != hash {
        bail!(
            "{}: recorded with another session configuration (another parameter file, set or \
             device model) than this window's: open it with the options it was recorded with \
             (clem records replay ID does), or recompute it with --json",
            path.display()
        );
    }
    Ok(log)
}

/// The beads of the replayed needle's path, made once and placed each frame.
#[derive(Debug, Clone)]
pub struct PathMarkers {
    beads: Vec<MeshHandle>,
}

impl PathMarkers {
    /// [`PATH_BEADS`] hidden beads on `renderer`.
    pub fn new(renderer: &mut Renderer) -> Result<Self> {
        let beads = (0..PATH_BEADS)
            .map(|_| {
                let h = renderer.add_stylus_tip(BEAD_RADIUS_MM, Material::opaque(BEAD_COLOUR))?;
                renderer.set_visible(h, false)?;
                Ok(h)
            })
            .collect::<Result<_>>()?;
        Ok(Self { beads })
    }

    /// Shows `path` with the beads spread evenly along it (all of them hidden for none).
    pub fn show(&self, renderer: &mut Renderer, path: &[DVec3]) -> Result<()> {
        let n = path.len().min(self.beads.len());
        for (k, &bead) in self.beads.iter().enumerate() {
            if k < n {
                // Evenly over the path, its newest point always shown.
                let i = if n == 1 {
                    path.len() - 1
                } else {
                    k * (path.len() - 1) / (n - 1)
                };
                renderer.set_transform(bead, DMat4::from_translation(path[i]))?;
                renderer.set_visible(bead, true)?;
            } else {
                renderer.set_visible(bead, false)?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_path_keeps_the_inserted_tip_every_half_millimetre() {
        let mut replay = Replay::new("procedure 1", 1.0, Vec::new());
        let mut s = Snapshot {
            tip_mm: DVec3::ZERO,
            ..Snapshot::default()
        };
        assert!(!replay.track(&s));
        assert!(
            replay.path().is_empty(),
            "a needle out of the body leaves no path"
        );
        s.inserted = true;
        for k in 0..=20 {
            s.tip_mm = DVec3::new(0.0, 0.1 * f64::from(k), 0.0);
            replay.track(&s);
        }
        let ys: Vec<f64> = replay.path().iter().map(|p| p.y).collect();
        assert_eq!(ys.len(), 5, "{ys:?}");
        assert!((ys[4] - 2.0).abs() < 1e-9, "{ys:?}");
    }
}
