//! The picture of a fit: a measured profile, the fitted model curves and their residuals, as
//! a PNG drawn with plotters.
//!
//! Text is drawn with DejaVu Sans, compiled into the binary (`assets/DejaVuSans.ttf`, see
//! `assets/README.md` for its licence), so plots look the same on every machine and need no
//! system fonts.

use anyhow::{Result, anyhow, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

/// One fitted model to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct FitCurve {
    /// The legend entry, e.g. `"C-LEM (rmse 0.004)"`.
    pub label: String,
    /// `(r_mm, weight)` of the fitted model on a fine grid of radii.
    pub points: Vec<(f64, f64)>,
    /// `(r_mm, model − measured)` at the measured radii.
    pub residuals: Vec<(f64, f64)>,
}

/// Width and height of the picture, pixels.
const SIZE: (u32, u32) = (1200, 900);
/// Height of the upper (profile) panel, pixels; the residual panel takes the rest.
const PROFILE_PANEL_PX: u32 = 590;
/// The font family the plots use; registered from the bundled font.
pub(crate) const FONT: &str = "sans-serif";
/// Font sizes, pixels: title, axis descriptions, tick labels and legend.
pub(crate) const TITLE_PX: u32 = 30;
pub(crate) const AXIS_DESC_PX: u32 = 24;
pub(crate) const LABEL_PX: u32 = 20;
/// Width of the y-label area of both panels, so their x axes line up.
const Y_LABEL_AREA_PX: u32 = 100;
/// The colours of the curves, in order (the "tab10" palette, which stays distinct in print
/// and for most colour-blind readers); repeated beyond ten curves.
const CURVE_COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
/// The colour of the measured points.
const MEASURED_COLOUR: RGBColor = RGBColor(0, 0, 0);

/// The colour of curve `index`.
pub(crate) fn curve_colour(index: usize) -> RGBColor {
    CURVE_COLOURS[index % CURVE_COLOURS.len()]
}

/// Draws the fit picture to the PNG file `path`: above, the measured points (black markers)
/// and every fitted curve (a coloured line) against r, with a legend; below, each curve's
/// residuals (model − measured) at the measured radii in the curve's colour, around a zero
/// line, on the same r axis.
///
/// Points that are not finite are left out. `path` must end in `.png`; the picture is written
/// to a temporary file beside it and renamed into place, so a failure leaves `path` as it was.
/// Every error is one line naming the file.
pub fn plot_fit(
    path: &Path,
    title: &str,
    measured: &[(f64, f64)],
    curves: &[FitCurve],
) -> Result<()> {
    let shown = path.display();
    let folder = png_folder(path)?;
    let ranges = Ranges::of(measured, curves)
        .ok_or_else(|| anyhow!("cannot plot {shown}: no finite points to draw"))?;
    if !ranges.is_drawable() {
        bail!("cannot plot {shown}: the values are too large to draw (beyond ±1e300)");
    }
    register_font()?;
    write_via_temp(path, &folder, |temp| {
        draw(temp, &shown, title, measured, curves, &ranges)
    })
}

/// Runs `draw` on a temporary `.png` name in `folder` and renames the result to `path`, so a
/// failure leaves `path` as it was (and removes the temporary file).
pub(crate) fn write_via_temp(
    path: &Path,
    folder: &Path,
    draw: impl FnOnce(&Path) -> Result<()>,
) -> Result<()> {
    let temp = temp_path(path, folder);
    let drawn = draw(&temp);
    let renamed = drawn.and_then(|()| {
        std::fs::rename(&temp, path).map_err(|e| anyhow!("cannot write {}: {e}", path.display()))
    });
    if renamed.is_err() {
        // Best effort: the temporary file is ours and incomplete.
        let _ = std::fs::remove_file(&temp);
    }
    renamed
}

/// The folder a plot `path` is written in, or why it cannot be: `path` must end in `.png`,
/// not be a folder, and lie in a folder that exists.
pub(crate) fn png_folder(path: &Path) -> Result<PathBuf> {
    let shown = path.display();
    let is_png = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if !is_png {
        bail!("cannot write {shown}: plots are PNG images; give a file name ending in .png");
    }
    if path.is_dir() {
        bail!("cannot write {shown}: it is a folder");
    }
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !folder.is_dir() {
        bail!(
            "cannot write {shown}: the folder {} does not exist",
            folder.display()
        );
    }
    Ok(folder)
}

/// Registers the bundled font with plotters, once per process.
pub(crate) fn register_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        let bytes: &'static [u8] = include_bytes!("../assets/DejaVuSans.ttf");
        plotters::style::register_font(FONT, FontStyle::Normal, bytes).is_ok()
    });
    if ok {
        Ok(())
    } else {
        bail!("the plot font compiled into clem (assets/DejaVuSans.ttf) is not a valid font")
    }
}

/// A temporary name beside `path`, ending in `.png` so that the encoder picks PNG.
fn temp_path(path: &Path, folder: &Path) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    folder.join(format!(".{stem}.{}.{n}.tmp.png", std::process::id()))
}

/// The axis ranges of both panels.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Ranges {
    /// r, mm, shared by both panels.
    r: (f64, f64),
    /// The weight in the upper panel.
    weight: (f64, f64),
    /// The residual in the lower panel, symmetric about zero.
    residual: (f64, f64),
}

impl Ranges {
    /// Ranges that show every finite point with a margin; `None` when there is none.
    fn of(measured: &[(f64, f64)], curves: &[FitCurve]) -> Option<Self> {
        let profile: Vec<(f64, f64)> = finite(measured)
            .chain(curves.iter().flat_map(|c| finite(&c.points)))
            .collect();
        let residuals: Vec<(f64, f64)> = curves.iter().flat_map(|c| finite(&c.residuals)).collect();
        let all_r = profile.iter().chain(&residuals).map(|p| p.0);
        let (r_min, r_max) = min_max(all_r)?;
        let (r_lo, r_hi) = if r_min >= 0.0 && r_max > 0.0 {
            // Profiles start at the contact: keep r = 0 on the axis edge, pad only a little so
            // that a marker there is not cut in half.
            (-0.015 * r_max, r_max * 1.015)
        } else {
            pad(r_min, r_max, 0.02, 1.0)
        };
        // A span too small for plotters' tick arithmetic: centre a 2 mm window on the data.
        let (r_lo, r_hi) = if r_hi - r_lo > 1e-6 {
            (r_lo, r_hi)
        } else {
            (r_lo - 1.0, r_hi + 1.0)
        };

        let (w_min, w_max) = min_max(profile.iter().map(|p| p.1)).unwrap_or((0.0, 1.0));
        let w_lo = w_min.min(0.0);
        let w_hi = w_max.max(1.0);
        // Headroom above the data for the legend.
        let span = w_hi - w_lo;
        let weight = (w_lo - 0.04 * span, w_hi + 0.12 * span);

        let largest = residuals.iter().map(|p| p.1.abs()).fold(0.0, f64::max);
        // Never narrower than ±1e-9, below which plotters' tick arithmetic underflows.
        let half = (largest * 1.15).max(1e-9);
        Some(Self {
            r: (r_lo, r_hi),
            weight,
            residual: (-half, half),
        })
    }
}

impl Ranges {
    /// Whether every range has a finite, positive span that plotters can put ticks on.
    fn is_drawable(&self) -> bool {
        [self.r, self.weight, self.residual]
            .iter()
            .all(|&(lo, hi)| lo.abs() < 1e300 && hi.abs() < 1e300 && hi - lo > 0.0)
    }
}

/// The finite points of `points`.
fn finite(points: &[(f64, f64)]) -> impl Iterator<Item = (f64, f64)> + '_ {
    points
        .iter()
        .copied()
        .filter(|(x, y)| x.is_finite() && y.is_finite())
}

/// The smallest and largest value, or `None` for none.
pub(crate) fn min_max(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values.fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// `[lo, hi]` widened by `fraction` of its span on each side (by `fallback` when it is empty).
pub(crate) fn pad(lo: f64, hi: f64, fraction: f64, fallback: f64) -> (f64, f64) {
    let span = hi - lo;
    let margin = if span > 0.0 {
        span * fraction
    } else {
        fallback
    };
    (lo - margin, hi + margin)
}

/// A tick label: `value` rounded finely enough for any tick spacing plotters picks on an axis
/// of length `span` (at most 20 ticks), without trailing zeros, and never "-0".
pub(crate) fn tick_label(value: f64, span: f64) -> String {
    let finest_step = span / 20.0;
    let decimals = if finest_step > 0.0 && finest_step.is_finite() {
        (-finest_step.log10().floor()).clamp(0.0, 10.0) as usize
    } else {
        3
    };
    let text = format!("{value:.decimals$}");
    let text = if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.')
    } else {
        text.as_str()
    };
    if text == "-0" {
        "0".to_string()
    } else {
        text.to_string()
    }
}

/// The corner of the upper panel whose box holds the fewest points, for the legend.
fn legend_corner(
    ranges: &Ranges,
    measured: &[(f64, f64)],
    curves: &[FitCurve],
) -> SeriesLabelPosition {
    let (x0, x1) = ranges.r;
    let (y0, y1) = ranges.weight;
    // The legend covers about 40 % of the width and a line per entry of the height.
    let entries = curves.len() + 1;
    let height = (0.085 * entries as f64 + 0.04).min(0.9);
    let width = 0.42;
    let corners = [
        (
            SeriesLabelPosition::UpperRight,
            1.0 - width,
            1.0,
            1.0 - height,
            1.0,
        ),
        (
            SeriesLabelPosition::UpperLeft,
            0.0,
            width,
            1.0 - height,
            1.0,
        ),
        (SeriesLabelPosition::LowerLeft, 0.0, width, 0.0, height),
        (
            SeriesLabelPosition::LowerRight,
            1.0 - width,
            1.0,
            0.0,
            height,
        ),
    ];
    let points: Vec<(f64, f64)> = finite(measured)
        .chain(curves.iter().flat_map(|c| finite(&c.points)))
        .map(|(x, y)| ((x - x0) / (x1 - x0), (y - y0) / (y1 - y0)))
        .collect();
    let mut best = (usize::MAX, SeriesLabelPosition::UpperRight);
    for (corner, ax, bx, ay, by) in corners {
        let inside = points
            .iter()
            .filter(|(u, v)| (ax..=bx).contains(u) && (ay..=by).contains(v))
            .count();
        if inside < best.0 {
            best = (inside, corner);
        }
    }
    best.1
}

/// Draws the whole picture to `file` (a `.png` name); errors name `shown`, the file asked for.
fn draw(
    file: &Path,
    shown: &std::path::Display<'_>,
    title: &str,
    measured: &[(f64, f64)],
    curves: &[FitCurve],
    ranges: &Ranges,
) -> Result<()> {
    let fail = |e: &dyn std::fmt::Display| anyhow!(one_line(&format!("cannot draw {shown}: {e}")));
    let mut pixels = vec![0u8; SIZE.0 as usize * SIZE.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let (upper, lower) = root.split_vertically(PROFILE_PANEL_PX);
        draw_profiles(&upper, title, measured, curves, ranges).map_err(|e| fail(&e))?;
        draw_residuals(&lower, curves, ranges).map_err(|e| fail(&e))?;
        root.present().map_err(|e| fail(&e))?;
    }
    save_rgb_png(file, SIZE, pixels)
        .map_err(|e| anyhow!(one_line(&format!("cannot write {shown}: {e}"))))
}

/// Writes the RGB `pixels` plotters drew (`size` px, row by row) to `file` as a PNG. The
/// encoder is the `image` crate the renderer already uses: plotters' own bitmap encoder would
/// build a second, older `image` and `png` (about a minute of a clean 2-core build).
pub(crate) fn save_rgb_png(file: &Path, size: (u32, u32), pixels: Vec<u8>) -> Result<()> {
    let image = image::RgbImage::from_raw(size.0, size.1, pixels).ok_or_else(|| {
        anyhow!(
            "the plot's buffer does not hold {}×{} pixels",
            size.0,
            size.1
        )
    })?;
    image.save_with_format(file, image::ImageFormat::Png)?;
    Ok(())
}

/// The drawing errors of the bitmap backend.
type DrawResult = std::result::Result<
    (),
    DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>,
>;

/// The upper panel: measured markers, fitted lines, legend.
fn draw_profiles(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    title: &str,
    measured: &[(f64, f64)],
    curves: &[FitCurve],
    ranges: &Ranges,
) -> DrawResult {
    let (r_lo, r_hi) = ranges.r;
    let (w_lo, w_hi) = ranges.weight;
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, TITLE_PX))
        .margin_top(12)
        .margin_left(16)
        .margin_right(36)
        .margin_bottom(4)
        .x_label_area_size(58)
        .y_label_area_size(Y_LABEL_AREA_PX)
        .build_cartesian_2d(r_lo..r_hi, w_lo..w_hi)?;
    chart
        .configure_mesh()
        .light_line_style(RGBColor(246, 246, 246))
        .bold_line_style(RGBColor(220, 220, 220))
        .x_desc("r (mm)")
        .y_desc("normalised displacement w(r)")
        .axis_desc_style((FONT, AXIS_DESC_PX))
        .label_style((FONT, LABEL_PX))
        .x_label_formatter(&|v| tick_label(*v, r_hi - r_lo))
        .y_label_formatter(&|v| tick_label(*v, w_hi - w_lo))
        .x_labels(12)
        .y_labels(8)
        .draw()?;

    for (i, curve) in curves.iter().enumerate() {
        let colour = curve_colour(i);
        chart
            .draw_series(LineSeries::new(
                finite(&curve.points),
                colour.stroke_width(3),
            ))?
            .label(curve.label.as_str())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 30, y)], colour.stroke_width(3)));
    }
    // Markers over the lines, so that the data stay visible where a curve passes through them.
    // Each a black ring 2 px wide with a white centre.
    chart
        .draw_series(finite(measured).map(|p| {
            EmptyElement::at(p)
                + Circle::new((0, 0), 6, MEASURED_COLOUR.filled())
                + Circle::new((0, 0), 4, WHITE.filled())
        }))?
        .label("measured")
        .legend(|(x, y)| {
            EmptyElement::at((x + 15, y))
                + Circle::new((0, 0), 6, MEASURED_COLOUR.filled())
                + Circle::new((0, 0), 4, WHITE.filled())
        });

    chart
        .configure_series_labels()
        .position(legend_corner(ranges, measured, curves))
        .label_font((FONT, LABEL_PX))
        .margin(14)
        .legend_area_size(40)
        .background_style(WHITE.mix(0.9))
        .border_style(RGBColor(160, 160, 160))
        .draw()
}

/// The lower panel: each curve's residuals around a zero line.
fn draw_residuals(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    curves: &[FitCurve],
    ranges: &Ranges,
) -> DrawResult {
    let (r_lo, r_hi) = ranges.r;
    let (e_lo, e_hi) = ranges.residual;
    let mut chart = ChartBuilder::on(area)
        .margin_top(10)
        .margin_left(16)
        .margin_right(36)
        .margin_bottom(10)
        .x_label_area_size(58)
        .y_label_area_size(Y_LABEL_AREA_PX)
        .build_cartesian_2d(r_lo..r_hi, e_lo..e_hi)?;
    chart
        .configure_mesh()
        .light_line_style(RGBColor(246, 246, 246))
        .bold_line_style(RGBColor(220, 220, 220))
        .x_desc("r (mm)")
        .y_desc("residual")
        .axis_desc_style((FONT, AXIS_DESC_PX))
        .label_style((FONT, LABEL_PX))
        .x_label_formatter(&|v| tick_label(*v, r_hi - r_lo))
        .y_label_formatter(&|v| tick_label(*v, e_hi - e_lo))
        .x_labels(12)
        .y_labels(5)
        .draw()?;
    chart.draw_series(LineSeries::new(
        [(r_lo, 0.0), (r_hi, 0.0)],
        BLACK.stroke_width(1),
    ))?;
    for (i, curve) in curves.iter().enumerate() {
        let colour = curve_colour(i);
        let mut points: Vec<(f64, f64)> = finite(&curve.residuals).collect();
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart.draw_series(LineSeries::new(
            points.iter().copied(),
            colour.mix(0.6).stroke_width(1),
        ))?;
        chart.draw_series(points.iter().map(|&p| Circle::new(p, 4, colour.filled())))?;
    }
    Ok(())
}

/// `text` with runs of whitespace (newlines included) squeezed to single spaces.
pub(crate) fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The synthetic measured profile of the brief: exp(−0.25 r²/2 + 0.25 r) with a little
    /// deterministic noise, r = 0, 0.5, …, 15 mm.
    fn measured() -> Vec<(f64, f64)> {
        (0..=30)
            .map(|i| {
                let r = 0.5 * i as f64;
                let noise = 0.02 * ((i * 7919 % 13) as f64 / 6.0 - 1.0);
                (r, (-0.25 * r * r / 2.0 + 0.25 * r).exp() + noise)
            })
            .collect()
    }

    /// Two model curves: the truth and a broader Gaussian, with residuals at the measured r.
    fn curves(measured: &[(f64, f64)]) -> Vec<FitCurve> {
        type Model = fn(f64) -> f64;
        let models: [(&str, Model); 2] = [
            ("C-LEM  (rmse 0.012)", |r| {
                (-0.25 * r * r / 2.0 + 0.25 * r).exp()
            }),
            ("continuum  (rmse 0.041)", |r| (-0.1 * r * r / 2.0).exp()),
        ];
        models
            .iter()
            .map(|(label, f)| FitCurve {
                label: (*label).to_string(),
                points: (0..=600)
                    .map(|i| 0.025 * i as f64)
                    .map(|r| (r, f(r)))
                    .collect(),
                residuals: measured.iter().map(|&(r, w)| (r, f(r) - w)).collect(),
            })
            .collect()
    }

    /// Decodes a PNG and counts the pixels of `colour` in rows `rows`.
    fn count(image: &image::RgbImage, colour: RGBColor, rows: std::ops::Range<u32>) -> usize {
        image
            .enumerate_pixels()
            .filter(|(_, y, p)| rows.contains(y) && p.0 == [colour.0, colour.1, colour.2])
            .count()
    }

    #[test]
    fn plot_renders_a_png_with_every_curve() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fit.png");
        let measured = measured();
        let curves = curves(&measured);
        plot_fit(&path, "fit of a synthetic profile", &measured, &curves).unwrap();
        if let Ok(out) = std::env::var("CLEM_PLOT_EXAMPLE") {
            std::fs::copy(&path, out).unwrap();
        }

        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        let image = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
            .unwrap()
            .to_rgb8();
        assert_eq!(image.dimensions(), SIZE);
        let (upper, lower) = (0..PROFILE_PANEL_PX, PROFILE_PANEL_PX..SIZE.1);
        for i in 0..curves.len() {
            let c = curve_colour(i);
            // A 3 px line across most of the panel, and a legend sample.
            assert!(count(&image, c, upper.clone()) > 1500, "curve {i} line");
            // Filled residual markers (31 of them, 4 px radius).
            assert!(count(&image, c, lower.clone()) > 300, "curve {i} residuals");
        }
        assert!(count(&image, MEASURED_COLOUR, upper) > 1000, "markers");
        // Nothing but the picture is left in the folder.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn bad_targets_are_one_line_errors_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let measured = measured();
        let curves = curves(&measured);
        let cases = [
            (dir.path().join("no/such/folder/fit.png"), "does not exist"),
            (dir.path().join("fit.jpg"), "ending in .png"),
            (dir.path().to_path_buf().join("."), "ending in .png"),
        ];
        for (path, why) in cases {
            let msg = plot_fit(&path, "t", &measured, &curves)
                .unwrap_err()
                .to_string();
            assert!(msg.starts_with("cannot write "), "{msg}");
            assert!(msg.contains(why) && !msg.contains('\n'), "{msg}");
        }
        let folder = dir.path().join("a.png");
        std::fs::create_dir(&folder).unwrap();
        let msg = format!(
            "{:#}",
            plot_fit(&folder, "t", &measured, &curves).unwrap_err()
        );
        assert!(msg.contains("a.png: it is a folder"), "{msg}");

        let msg = plot_fit(&dir.path().join("e.png"), "t", &[(f64::NAN, 1.0)], &[])
            .unwrap_err()
            .to_string();
        assert!(msg.contains("e.png: no finite points"), "{msg}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    #[cfg(unix)]
    fn an_unwritable_folder_leaves_nothing() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let locked = dir.path().join("locked");
        std::fs::create_dir(&locked).unwrap();
        std::fs::set_permissions(&locked, std::fs::Permissions::from_mode(0o500)).unwrap();
        if std::fs::write(locked.join("probe"), b"x").is_ok() {
            println!("skipped: running as a user who can write a read-only folder (root)");
            return;
        }
        let measured = measured();
        let msg = format!(
            "{:#}",
            plot_fit(&locked.join("fit.png"), "t", &measured, &curves(&measured)).unwrap_err()
        );
        assert!(msg.contains("fit.png") && !msg.contains('\n'), "{msg}");
        assert_eq!(std::fs::read_dir(&locked).unwrap().count(), 0);
    }

    #[test]
    fn ranges_and_ticks() {
        let measured = measured();
        let r = Ranges::of(&measured, &curves(&measured)).unwrap();
        assert!(
            r.r.0 < 0.0 && r.r.0 > -0.5 && r.r.1 > 15.0 && r.r.1 < 15.5,
            "{r:?}"
        );
        assert!(r.weight.0 < 0.0 && r.weight.1 > 1.13, "{r:?}");
        assert!((r.residual.0 + r.residual.1).abs() < 1e-12);
        assert_eq!(Ranges::of(&[], &[]), None);
        assert_eq!(tick_label(2.0, 16.0), "2");
        assert_eq!(tick_label(12.5, 16.0), "12.5");
        assert_eq!(tick_label(0.25, 1.2), "0.25");
        assert_eq!(tick_label(0.30000000000000004, 1.2), "0.3");
        assert_eq!(tick_label(-0.00001, 0.08), "0");
        assert_eq!(tick_label(-0.02, 0.08), "-0.02");
        assert_eq!(tick_label(0.0, 0.08), "0");
    }

    #[test]
    fn the_legend_moves_off_the_data() {
        // A rising fit fills the upper right; the upper left stays free.
        let measured: Vec<(f64, f64)> = (0..=30).map(|i| (0.5 * i as f64, 0.0)).collect();
        let rising = FitCurve {
            label: "rising".into(),
            points: (0..=150)
                .map(|i| (0.1 * i as f64, (0.1 * i as f64 / 15.0).powi(2) * 3.0))
                .collect(),
            residuals: measured
                .iter()
                .map(|&(r, _)| (r, (r / 15.0).powi(2) * 3.0))
                .collect(),
        };
        let curves = [rising];
        let ranges = Ranges::of(&measured, &curves).unwrap();
        let corner = legend_corner(&ranges, &measured, &curves);
        assert!(
            matches!(corner, SeriesLabelPosition::UpperLeft),
            "{corner:?}"
        );
    }

    #[test]
    fn degenerate_inputs_are_drawn_or_refused_without_panics() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.png");
        let flat = |points: Vec<(f64, f64)>, residuals: Vec<(f64, f64)>| FitCurve {
            label: "c".into(),
            points,
            residuals,
        };
        // One point; all at one radius; zero residuals; tiny residuals; no curves; a curve
        // without measured points; negative radii.
        type Case = (Vec<(f64, f64)>, Vec<FitCurve>);
        let cases: Vec<Case> = vec![
            (vec![(0.0, 1.0)], vec![]),
            (
                vec![(5.0, 1.0), (5.0, 0.5)],
                vec![flat(vec![(5.0, 0.7)], vec![(5.0, 0.0)])],
            ),
            (
                vec![(1e-310, 1.0)],
                vec![flat(vec![], vec![(1e-310, 1e-320)])],
            ),
            (vec![], vec![flat(vec![(0.0, 1.0), (15.0, 0.0)], vec![])]),
            (
                vec![(-3.0, 0.2), (3.0, 0.4)],
                vec![flat(vec![(-3.0, 0.1)], vec![(0.0, f64::NAN)])],
            ),
        ];
        for (measured, curves) in cases {
            plot_fit(&path, "", &measured, &curves).unwrap();
        }
        let msg = plot_fit(&path, "t", &[(0.0, 1e305), (1.0, -1e305)], &[])
            .unwrap_err()
            .to_string();
        assert!(msg.contains("d.png: the values are too large"), "{msg}");
    }
}
