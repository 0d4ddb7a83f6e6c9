//! The force-against-depth plot of the current attempt, from the servo's record: every tick's
//! [`TraceRow`] (the force trace, `clem_sim::trace`) goes in; the plot keeps the whole attempt
//! at a bounded number of points (decimated for display) and draws the force the device
//! rendered, or the tissue's force on a toggle, with the pops marked.
//!
//! An attempt opens when the needle touches the skin (or is found pressing it) with no attempt
//! open, and closes when the needle is withdrawn or the tool changes; the finger's presses are
//! an attempt each time the tool becomes the finger. A closed attempt stays on show until the
//! next one opens.

use clem_sim::{ToolMode, TraceEvent, TraceRow};
use eframe::egui;
use egui_plot::{Corner, Legend, Line, MarkerShape, Plot, Points};

/// The most points the plot keeps of an attempt; past it, pairs of points are merged (each
/// point then stands for twice as many ticks). 2000 points is about one per pixel of the
/// widest plot the panel draws, twice over.
pub const MAX_POINTS: usize = 2000;

/// One point of the curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForcePoint {
    /// Depth past the rest skin surface, mm.
    pub depth_mm: f64,
    /// The force the device rendered along the axis, N (positive against the motion).
    pub rendered_n: f64,
    /// The tissue's force along the axis, N (positive against the motion).
    pub tissue_n: f64,
}

impl ForcePoint {
    fn of(row: &TraceRow) -> Self {
        Self {
            depth_mm: row.depth_mm,
            rendered_n: row.rendered_force_n,
            tissue_n: row.force_n,
        }
    }

    /// The point of `self` and `other` with the larger rendered force (a peak survives the
    /// merge that decimates the curve).
    fn stronger(self, other: Self) -> Self {
        if other.rendered_n.abs() > self.rendered_n.abs() {
            other
        } else {
            self
        }
    }
}

/// The current attempt's curve (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ForcePlot {
    /// Draw the tissue's force instead of the rendered one.
    pub show_tissue: bool,
    /// The attempt's points, each standing for `stride` ticks.
    points: Vec<ForcePoint>,
    /// Ticks per kept point (a power of two).
    stride: u64,
    /// The point being gathered from the ticks since the last kept one, and how many.
    gathering: Option<(ForcePoint, u64)>,
    /// The pops of the attempt: the peak before each `puncture:` event, and the tissue.
    pops: Vec<(ForcePoint, String)>,
    /// The tool of the attempt on show, and whether it is still open.
    tool: Option<ToolMode>,
    open: bool,
    /// The newest row taken (inside an attempt or not).
    latest: Option<TraceRow>,
    /// The point of the row before the newest (the peak of a pop).
    previous: Option<ForcePoint>,
}

impl ForcePlot {
    /// An empty plot showing the rendered force.
    pub fn new() -> Self {
        Self {
            stride: 1,
            ..Self::default()
        }
    }

    /// Takes the next tick's row (rows in tick order).
    pub fn push(&mut self, row: &TraceRow) {
        let finite =
            row.depth_mm.is_finite() && row.force_n.is_finite() && row.rendered_force_n.is_finite();
        if !finite {
            return;
        }
        let point = ForcePoint::of(row);
        let previous = self.previous.replace(point);
        self.latest = Some(*row);
        let Some(tool) = row.tool else {
            return;
        };
        if self.tool != Some(tool) {
            // A new tool: the old attempt closes; the finger's presses open at once.
            self.open = false;
            if tool == ToolMode::Palpate {
                self.start(tool);
            }
        }
        let touches = row.events().any(|e| e == TraceEvent::SkinContact) || row.depth_mm > 0.0;
        if !self.open && tool == ToolMode::Needle && touches {
            self.start(tool);
        }
        if !self.open {
            return;
        }
        self.add(point);
        for e in row.events() {
            if let TraceEvent::Puncture(role) = e {
                let peak = previous.map_or(point, |p| p.stronger(point));
                self.pops.push((
                    ForcePoint {
                        depth_mm: point.depth_mm,
                        ..peak
                    },
                    role.name().to_owned(),
                ));
            }
        }
        if row.events().any(|e| e == TraceEvent::Withdrawn) {
            self.open = false;
        }
    }

    /// Forgets everything (a new session).
    pub fn clear(&mut self) {
        *self = Self {
            show_tissue: self.show_tissue,
            ..Self::new()
        };
    }

    /// The newest row taken, in an attempt or not (what the device renders now).
    pub fn latest(&self) -> Option<&TraceRow> {
        self.latest.as_ref()
    }

    /// The attempt's points, oldest first (the one being gathered last).
    pub fn points(&self) -> impl Iterator<Item = &ForcePoint> {
        self.points
            .iter()
            .chain(self.gathering.as_ref().map(|(p, _)| p))
    }

    /// Number of points held.
    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.points.len() + usize::from(self.gathering.is_some())
    }

    /// Whether no attempt is on show.
    #[cfg(test)]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Ticks each kept point stands for.
    pub fn ticks_per_point(&self) -> u64 {
        self.stride.max(1)
    }

    /// The pops of the attempt on show: where, the peak before, and the tissue entered.
    #[cfg(test)]
    pub fn pops(&self) -> impl Iterator<Item = &(ForcePoint, String)> {
        self.pops.iter()
    }

    fn start(&mut self, tool: ToolMode) {
        *self = Self {
            show_tissue: self.show_tissue,
            latest: self.latest,
            previous: self.previous,
            tool: Some(tool),
            open: true,
            ..Self::new()
        };
    }

    fn add(&mut self, point: ForcePoint) {
        let stride = self.ticks_per_point();
        let (kept, n) = match self.gathering.take() {
            Some((kept, n)) => (kept.stronger(point), n + 1),
            None => (point, 1),
        };
        if n < stride {
            self.gathering = Some((kept, n));
            return;
        }
        self.points.push(kept);
        if self.points.len() >= MAX_POINTS {
            self.points = self
                .points
                .chunks(2)
                .map(|pair| pair.iter().copied().fold(pair[0], ForcePoint::stronger))
                .collect();
            self.stride = stride * 2;
        }
    }

    /// The force drawn for `p`.
    fn shown(&self, p: &ForcePoint) -> f64 {
        if self.show_tissue {
            p.tissue_n
        } else {
            p.rendered_n
        }
    }

    /// Draws the toggle and the plot, `height` points high.
    pub fn show(&mut self, ui: &mut egui::Ui, height: f32) {
        ui.checkbox(
            &mut self.show_tissue,
            "tissue force (before the device's limits)",
        );
        let (name, colour) = match (self.show_tissue, self.tool) {
            (true, _) => ("tissue", egui::Color32::from_rgb(200, 200, 200)),
            (false, Some(ToolMode::Palpate)) => ("finger", egui::Color32::from_rgb(255, 170, 60)),
            (false, _) => ("rendered", egui::Color32::from_rgb(90, 170, 255)),
        };
        let line: Vec<[f64; 2]> = self.points().map(|p| [p.depth_mm, self.shown(p)]).collect();
        let pops: Vec<[f64; 2]> = self
            .pops
            .iter()
            .map(|(p, _)| [p.depth_mm, self.shown(p)])
            .collect();
        let now = self
            .open
            .then(|| self.points().last().map(|p| [p.depth_mm, self.shown(p)]))
            .flatten();
        let (max_depth, max_force) = self.points().fold((1.0f64, 1.0f64), |(d, f), p| {
            (d.max(p.depth_mm), f.max(self.shown(p)))
        });
        Plot::new("force_depth")
            .height(height)
            .x_axis_label("depth (mm)")
            .y_axis_label("force (N)")
            .include_x(0.0)
            .include_x(1.1 * max_depth)
            .include_y(0.0)
            .include_y(1.15 * max_force)
            .allow_drag(false)
            .allow_zoom(false)
            .allow_scroll(false)
            .legend(Legend::default().position(Corner::LeftTop))
            .show(ui, |plot| {
                plot.line(Line::new(name, line).color(colour));
                if !pops.is_empty() {
                    plot.points(
                        Points::new("pop", pops)
                            .shape(MarkerShape::Down)
                            .filled(true)
                            .radius(5.0)
                            .color(egui::Color32::from_rgb(240, 80, 60)),
                    );
                }
                if let Some(p) = now {
                    plot.points(
                        Points::new("now", vec![p])
                            .radius(4.0)
                            .color(egui::Color32::WHITE),
                    );
                }
            });
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use clem_scene::TissueRole;

    fn row(
        tool: ToolMode,
        depth_mm: f64,
        rendered: f64,
        events: [Option<TraceEvent>; 2],
    ) -> TraceRow {
        TraceRow {
            time_s: 0.0,
            tool: Some(tool),
            depth_mm,
            force_n: 2.0 * rendered,
            rendered_force_n: rendered,
            tissue: None,
            events,
        }
    }

    #[test]
    fn the_whole_attempt_is_kept_within_the_point_budget_with_its_peaks() {
        let mut p = ForcePlot::new();
        // Free needle rows before the contact are no attempt.
        p.push(&row(ToolMode::Needle, 0.0, 0.0, [None, None]));
        assert!(p.is_empty());
        p.push(&row(
            ToolMode::Needle,
            0.0,
            0.0,
            [Some(TraceEvent::SkinContact), None],
        ));
        // 60 s at 1 kHz: the skin tents to a 2 N pop at 6 mm, then friction to 40 mm.
        let ticks = 60_000;
        let pop = 6_000;
        for k in 1..ticks {
            let depth = 40.0 * k as f64 / ticks as f64;
            let (rendered, events) = match k {
                k if k < pop => (2.0 * k as f64 / pop as f64, [None, None]),
                k if k == pop => (0.3, [Some(TraceEvent::Puncture(TissueRole::Skin)), None]),
                _ => (0.3, [None, None]),
            };
            p.push(&row(ToolMode::Needle, depth, rendered, events));
        }
        assert!(
            p.len() <= MAX_POINTS && p.len() > MAX_POINTS / 2,
            "{}",
            p.len()
        );
        assert!(p.ticks_per_point() >= 32, "{}", p.ticks_per_point());
        let first = p.points().next().unwrap();
        assert!(
            first.depth_mm < 0.1,
            "the attempt from its start: {first:?}"
        );
        let last = p.points().last().unwrap();
        assert!(last.depth_mm > 39.9, "to the newest tick: {last:?}");
        // The peak before the pop survives the decimation, and the pop is marked at it.
        let peak = p.points().map(|q| q.rendered_n).fold(0.0, f64::max);
        assert!(peak > 1.99, "{peak}");
        let (at, tissue) = p.pops().next().unwrap();
        assert!(
            (at.rendered_n - 2.0).abs() < 1e-3 && tissue == "skin",
            "{at:?}"
        );
        assert!((at.tissue_n - 2.0 * at.rendered_n).abs() < 1e-9);
        // Withdrawn: the attempt stays on show until the next contact clears it.
        p.push(&row(
            ToolMode::Needle,
            0.0,
            0.0,
            [Some(TraceEvent::Withdrawn), None],
        ));
        let shown = p.len();
        p.push(&row(ToolMode::Needle, 0.0, 0.0, [None, None]));
        assert_eq!(p.len(), shown);
        p.push(&row(
            ToolMode::Needle,
            0.0,
            0.0,
            [Some(TraceEvent::SkinContact), None],
        ));
        assert_eq!(p.len(), 1);
        assert_eq!(p.pops().count(), 0);
        // The finger opens its own attempt.
        p.push(&row(ToolMode::Palpate, 1.0, 0.5, [None, None]));
        assert_eq!(p.len(), 1);
        assert_eq!(p.latest().unwrap().rendered_force_n, 0.5);
        p.show_tissue = true;
        p.clear();
        assert!(p.is_empty() && p.show_tissue && p.latest().is_none());
    }
}
