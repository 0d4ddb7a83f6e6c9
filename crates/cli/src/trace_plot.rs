//! The picture of a force trace (`clem sim --trace FILE.csv --plot FILE.png`): force against
//! depth as in the published needle-insertion figures (Okamura, Simone & O'Leary 2004, fig. 3:
//! the stiffness rise, the pop at the puncture, then cutting and friction), each attempt in
//! its own colour, the force the device rendered solid and the tissue's thin and dashed, the
//! layer boundaries along the path (where the tissue at the tip changes) as vertical lines
//! named by the tissue entered, and the pops (`puncture:` events) marked at their peak.
//!
//! An attempt starts when the needle touches the skin with no attempt open and ends when it is
//! withdrawn (or the tool becomes the finger); the finger's presses are drawn in grey.

use crate::plot::{
    AXIS_DESC_PX, FONT, LABEL_PX, TITLE_PX, curve_colour, min_max, one_line, pad, png_folder,
    register_font, tick_label, write_via_temp,
};
use anyhow::{Result, anyhow, bail};
use clem_scene::TissueRole;
use clem_sim::{ToolMode, TraceEvent, TraceRow, read_trace};
use plotters::prelude::*;
use std::path::Path;

/// Width and height of the picture, pixels.
const SIZE: (u32, u32) = (1400, 900);
/// Room above the largest force for the legend and the tissue names, as a fraction of the
/// forces' span.
const HEADROOM: f64 = 0.5;
/// The colour of the tissue's force (a thin line over each attempt's rendered force).
const TISSUE_COLOUR: RGBColor = RGBColor(40, 40, 40);
/// The colour of the finger's presses and of the pop markers' edge.
const FINGER_COLOUR: RGBColor = RGBColor(110, 110, 110);

/// One needle attempt: its rows' `(depth, rendered, tissue)` points, where the tissue at the
/// tip changed, and its pops.
#[derive(Debug, Clone, Default, PartialEq)]
struct Attempt {
    /// `(depth_mm, rendered_force_n, force_n)` per row.
    points: Vec<(f64, f64, f64)>,
    /// `(depth_mm, tissue entered)` where the tissue at the tip changed.
    boundaries: Vec<(f64, TissueRole)>,
    /// `(depth_mm, rendered_force_n, tissue)` of each `puncture:` event, the force the larger
    /// of its tick's and the tick's before (the peak before the drop).
    pops: Vec<(f64, f64, TissueRole)>,
}

/// The trace split for drawing.
#[derive(Debug, Clone, Default, PartialEq)]
struct Split {
    attempts: Vec<Attempt>,
    /// `(depth_mm, rendered_force_n, force_n)` of the finger while it presses the skin.
    finger: Vec<(f64, f64, f64)>,
}

/// Splits the rows into attempts and the finger's presses (see the [module docs](self)).
fn split(rows: &[TraceRow]) -> Split {
    let mut out = Split::default();
    let mut open: Option<Attempt> = None;
    let mut tissue = None;
    for row in rows {
        match row.tool {
            Some(ToolMode::Needle) => {}
            Some(ToolMode::Palpate) => {
                out.attempts.extend(open.take());
                if row.depth_mm > 0.0 {
                    out.finger
                        .push((row.depth_mm, row.rendered_force_n, row.force_n));
                }
                continue;
            }
            None => continue,
        }
        if open.is_none() && row.events().any(|e| e == TraceEvent::SkinContact) {
            open = Some(Attempt::default());
            tissue = None;
        }
        let Some(attempt) = &mut open else {
            continue;
        };
        attempt
            .points
            .push((row.depth_mm, row.rendered_force_n, row.force_n));
        if let Some(t) = row.tissue
            && tissue != Some(t)
        {
            attempt.boundaries.push((row.depth_mm, t));
        }
        tissue = row.tissue;
        // The pop's peak: a membrane gives way on the tick its force drops.
        let peak = attempt
            .points
            .iter()
            .rev()
            .take(2)
            .map(|p| p.1)
            .fold(f64::NEG_INFINITY, f64::max);
        for e in row.events() {
            if let TraceEvent::Puncture(role) = e {
                attempt.pops.push((row.depth_mm, peak, role));
            }
        }
        if row.events().any(|e| e == TraceEvent::Withdrawn) {
            out.attempts.extend(open.take());
        }
    }
    out.attempts.extend(open);
    out
}

/// Reads the trace `trace` and draws it to the PNG `out` (written through a temporary file,
/// so a failure leaves `out` as it was). Every error is one line naming the file.
pub fn plot_trace(trace: &Path, out: &Path) -> Result<()> {
    let folder = png_folder(out)?;
    let rows = read_trace(trace)?;
    let split = split(&rows);
    let shown = out.display();
    let all = split
        .attempts
        .iter()
        .flat_map(|a| &a.points)
        .chain(&split.finger);
    let (d_lo, d_hi) = min_max(all.clone().map(|p| p.0)).ok_or_else(|| {
        anyhow!(
            "cannot plot {shown}: the trace {} has no needle attempt and no press of the finger",
            trace.display()
        )
    })?;
    // The forces drawn: the needle's both, the finger's rendered one.
    let drawn = split
        .attempts
        .iter()
        .flat_map(|a| &a.points)
        .flat_map(|p| [p.1, p.2])
        .chain(split.finger.iter().map(|p| p.1));
    let (f_lo, f_hi) = min_max(drawn).ok_or_else(|| anyhow!("cannot plot {shown}"))?;
    let depth = pad(d_lo.min(0.0), d_hi, 0.03, 1.0);
    let (f_lo, f_hi) = pad(f_lo.min(0.0), f_hi, 0.05, 0.5);
    // Headroom above the curves for the legend and the layers' names.
    let force = (f_lo, f_hi + HEADROOM * (f_hi - f_lo));
    if !(depth.1 - depth.0 > 1e-6 && force.1 - force.0 > 1e-6) {
        bail!("cannot plot {shown}: the trace's depths and forces do not span a range");
    }
    register_font()?;
    let title = format!(
        "Force against depth: {}",
        trace.file_name().map_or_else(
            || trace.display().to_string(),
            |n| n.to_string_lossy().into_owned()
        )
    );
    write_via_temp(out, &folder, |temp| {
        draw(temp, &title, &split, depth, force)
            .map_err(|e| anyhow!(one_line(&format!("cannot draw {shown}: {e}"))))
    })
}

/// Draws the picture to `file`.
fn draw(
    file: &Path,
    title: &str,
    split: &Split,
    depth: (f64, f64),
    force: (f64, f64),
) -> std::result::Result<(), Box<dyn std::error::Error>> {
    let mut pixels = vec![0u8; SIZE.0 as usize * SIZE.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, SIZE).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, (FONT, TITLE_PX))
            .margin(20)
            .x_label_area_size(70)
            .y_label_area_size(100)
            .build_cartesian_2d(depth.0..depth.1, force.0..force.1)?;
        let (x_span, y_span) = (depth.1 - depth.0, force.1 - force.0);
        chart
            .configure_mesh()
            .x_desc("depth past the rest skin surface along the tool (mm)")
            .y_desc("force against the motion (N)")
            .axis_desc_style((FONT, AXIS_DESC_PX))
            .label_style((FONT, LABEL_PX))
            .x_label_formatter(&|v| tick_label(*v, x_span))
            .y_label_formatter(&|v| tick_label(*v, y_span))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        chart.draw_series(LineSeries::new(
            [(depth.0, 0.0), (depth.1, 0.0)],
            BLACK.mix(0.4).stroke_width(1),
        ))?;
        // The tissue names go under the legend, in the headroom above the curves.
        let label_y = force.1 - 0.28 * y_span;
        for (i, attempt) in split.attempts.iter().enumerate() {
            let colour = curve_colour(i);
            for &(d, tissue) in &attempt.boundaries {
                chart.draw_series(DashedLineSeries::new(
                    [(d, force.0), (d, force.1)],
                    4,
                    6,
                    colour.mix(0.55).stroke_width(1),
                ))?;
                chart.draw_series(std::iter::once(Text::new(
                    tissue.name(),
                    (d + 0.004 * x_span, label_y - 0.04 * y_span * i as f64),
                    (FONT, LABEL_PX).into_font().color(&colour),
                )))?;
            }
        }
        for (i, attempt) in split.attempts.iter().enumerate() {
            let colour = curve_colour(i);
            let n = i + 1;
            // A thick line as one segment per tick: plotters joins a wide polyline with mitres
            // that spike where the curve turns back within a pixel (at a pop).
            chart
                .draw_series(attempt.points.windows(2).map(|w| {
                    PathElement::new([(w[0].0, w[0].1), (w[1].0, w[1].1)], colour.stroke_width(4))
                }))?
                .label(format!("attempt {n}: rendered force"))
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 24, y)], colour.stroke_width(4))
                });
            // Thin and dark over the rendered force: where they differ (the device's clamp, the
            // mapping), the tissue's curve shows beside it.
            chart
                .draw_series(LineSeries::new(
                    attempt.points.iter().map(|p| (p.0, p.2)),
                    TISSUE_COLOUR.stroke_width(1),
                ))?
                .label(format!("attempt {n}: tissue force"))
                .legend(|(x, y)| {
                    PathElement::new([(x, y), (x + 24, y)], TISSUE_COLOUR.stroke_width(1))
                });
        }
        if !split.finger.is_empty() {
            chart
                .draw_series(
                    split
                        .finger
                        .iter()
                        .map(|p| Circle::new((p.0, p.1), 1, FINGER_COLOUR.filled())),
                )?
                .label("finger: rendered force")
                .legend(|(x, y)| Circle::new((x + 12, y), 3, FINGER_COLOUR.filled()));
        }
        let mut first_pop = true;
        for (i, attempt) in split.attempts.iter().enumerate() {
            let colour = curve_colour(i);
            let markers = chart.draw_series(
                attempt
                    .pops
                    .iter()
                    .map(|&(d, f, _)| TriangleMarker::new((d, f), 9, colour.filled())),
            )?;
            if first_pop && !attempt.pops.is_empty() {
                first_pop = false;
                markers
                    .label("pop (puncture:)")
                    .legend(|(x, y)| TriangleMarker::new((x + 12, y), 7, BLACK.filled()));
            }
            chart.draw_series(attempt.pops.iter().map(|&(d, f, role)| {
                Text::new(
                    format!("puncture:{}", role.name()),
                    (d + 0.006 * x_span, f + 0.025 * y_span),
                    (FONT, LABEL_PX).into_font().color(&BLACK),
                )
            }))?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font((FONT, LABEL_PX))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.5))
            .draw()?;
        root.present()?;
    }
    crate::plot::save_rgb_png(file, SIZE, pixels)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn row(
        tool: Option<ToolMode>,
        depth_mm: f64,
        tissue: Option<TissueRole>,
        event: &str,
    ) -> TraceRow {
        let mut events = [None, None];
        for (slot, name) in events
            .iter_mut()
            .zip(event.split(';').filter(|e| !e.is_empty()))
        {
            *slot = TraceEvent::parse(name);
        }
        TraceRow {
            time_s: 0.0,
            tool,
            depth_mm,
            force_n: 0.1 * depth_mm,
            rendered_force_n: 0.05 * depth_mm,
            tissue,
            events,
        }
    }

    #[test]
    fn attempts_run_from_a_skin_contact_to_the_withdrawal_and_mark_layers_and_pops() {
        use TissueRole as T;
        let needle = Some(ToolMode::Needle);
        let finger = Some(ToolMode::Palpate);
        let rows = [
            row(None, 0.0, None, ""),
            row(finger, 0.0, None, ""),
            row(finger, 2.0, None, ""),
            row(needle, 0.0, None, ""),
            row(needle, 0.0, None, "skin_contact"),
            row(needle, 1.0, None, ""),
            row(needle, 2.0, Some(T::Skin), "puncture:skin"),
            row(needle, 3.0, Some(T::Fat), ""),
            // A needle that lifts off while tenting and touches again is the same attempt.
            row(needle, 4.0, Some(T::Fat), "skin_contact"),
            row(needle, 5.0, Some(T::Vein), "puncture:vein;flashback"),
            row(needle, 0.0, None, "withdrawn"),
            row(needle, 0.0, None, ""),
            row(needle, 0.0, None, "skin_contact"),
            row(needle, 2.5, Some(T::Skin), "puncture:skin"),
        ];
        let s = split(&rows);
        assert_eq!(s.finger, [(2.0, 0.1, 0.2)]);
        assert_eq!(s.attempts.len(), 2);
        let first = &s.attempts[0];
        assert_eq!(first.points.len(), 7);
        assert_eq!(
            first.boundaries,
            [(2.0, T::Skin), (3.0, T::Fat), (5.0, T::Vein)]
        );
        assert_eq!(first.pops, [(2.0, 0.1, T::Skin), (5.0, 0.25, T::Vein)]);
        assert_eq!(s.attempts[1].pops, [(2.5, 0.125, T::Skin)]);
        // The peak before the drop marks the pop.
        let mut drop = rows[..10].to_vec();
        drop[9].rendered_force_n = 0.01;
        assert_eq!(split(&drop).attempts[0].pops[1], (5.0, 0.2, T::Vein));
    }
}
