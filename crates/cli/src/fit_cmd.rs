//! `clem fit`: deformation parameters from a measured profile or from two scans.

use crate::plot::{FitCurve, plot_fit};
use crate::{parse, sanity};
use anyhow::{Context, Result, bail};
use clap::{ArgGroup, Args, ValueEnum};
use clem_geom::DVec3;
use clem_io::{
    IoError, ParamModel, ParamSet, SetMaterial, read_mesh, read_points, read_profile_csv,
    save_param_set,
};
use clem_model::fit::{
    FitModel, FitResult, ProfileSample, contact_displacement, fit, fit_all, normalise,
};
use clem_model::scan::{
    MeasureAlong, Sampling, ScanOptions, ScanProfile, ScanSurface, profile_from_scans,
};
use clem_model::{DEFAULT_RADIUS_MM, Profile};
use serde_json::{Map, Value, json};
use std::path::{Path, PathBuf};

/// Which model(s) to fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FitChoice {
    /// The paper's C-LEM exponential (α, C1, C2).
    Clem,
    /// The continuum Bessel-K0 profile (λ, contact radius).
    Continuum,
    /// Both, ranked by RMSE.
    All,
}

/// The measuring direction for scans.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Along {
    /// The rest normal at the contact.
    ContactNormal,
    /// The rest normal at each sample.
    SampleNormal,
}

/// Arguments of `clem fit`.
#[derive(Debug, Args)]
#[command(group(ArgGroup::new("input").args(["profile", "rest"]).required(true)))]
pub struct FitArgs {
    /// A measured profile: CSV with columns r_mm and displacement_mm.
    #[arg(long, conflicts_with_all = ["rest", "pressed"], value_name = "FILE.csv")]
    profile: Option<PathBuf>,
    /// The scan at rest (mesh: OBJ, PLY, STL; or point cloud: PLY without faces, XYZ).
    #[arg(long, requires_all = ["pressed", "contact"], value_name = "FILE")]
    rest: Option<PathBuf>,
    /// The scan while pressed, in the same frame as --rest.
    #[arg(long, requires = "rest", value_name = "FILE")]
    pressed: Option<PathBuf>,
    /// Where the indenter touched the rest surface, X,Y,Z in mm.
    #[arg(long, value_parser = parse::vec3, allow_hyphen_values = true)]
    contact: Option<DVec3>,
    /// Sample along the line through the contact in this direction (both sides).
    #[arg(long, value_parser = parse::vec3, allow_hyphen_values = true, conflicts_with = "radial")]
    direction: Option<DVec3>,
    /// Sample in every direction and bin the samples by radius.
    #[arg(long)]
    radial: bool,
    /// Measure each sample's displacement along the rest normal at the contact (the direction
    /// eq. 17 moves points in), or along the sample's own rest normal (biased by a few % on
    /// curved skin).
    #[arg(long, value_enum, default_value_t = Along::ContactNormal)]
    along: Along,
    /// Sample spacing along the line or bin width, mm.
    #[arg(long, default_value_t = 0.5, value_parser = parse::positive)]
    step: f64,
    /// Profile radius R, mm: samples beyond it are not fitted.
    #[arg(long, default_value_t = DEFAULT_RADIUS_MM, value_parser = parse::positive)]
    radius: f64,
    /// Model to fit.
    #[arg(long, value_enum, default_value_t = FitChoice::All)]
    model: FitChoice,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// Draw the measured points, the fitted curves and their residuals to this PNG.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Save the best fit as a named parameter set in this TOML file (other sets are kept).
    #[arg(long)]
    save: Option<PathBuf>,
    /// Name of the saved set [default: the indenter's name].
    #[arg(long, requires = "save")]
    set: Option<String>,
    /// What the profile was measured with (stored with the saved set).
    #[arg(long, default_value = "needle")]
    indenter: String,
    /// Where the data came from, stored with the saved set and used as the plot's title
    /// [default: the input files].
    #[arg(long)]
    source: Option<String>,
    /// The force measured on the indenter at this profile, N: the set's indentation stiffness
    /// is this over the displacement at the contact (the profile's value at its smallest
    /// radius; for scans, the contact's displacement).
    #[arg(long, value_parser = parse::positive)]
    force_n: Option<f64>,
    /// The LEM material the data came from, stored with the saved set: Young's modulus, MPa.
    #[arg(long, value_parser = parse::positive, requires_all = ["length", "tension"])]
    young: Option<f64>,
    /// The LEM material: element rest length L0, mm.
    #[arg(long, value_parser = parse::positive, requires_all = ["young", "tension"])]
    length: Option<f64>,
    /// The LEM material: surface tension k, N/mm.
    #[arg(long, value_parser = parse::positive, requires_all = ["young", "length"])]
    tension: Option<f64>,
}

/// Runs `clem fit`.
pub fn run(args: &FitArgs) -> Result<()> {
    let Measured {
        raw,
        source: input,
        scan,
        rest,
    } = measured(args)?;
    // Every refusal of the data names the input files, whatever --source says.
    let samples = normalise(&raw).with_context(|| input.clone())?;
    let fits = match args.model {
        FitChoice::Clem => fit(&samples, FitModel::Clem, args.radius).map(|f| vec![f]),
        FitChoice::Continuum => fit(&samples, FitModel::Continuum, args.radius).map(|f| vec![f]),
        FitChoice::All => fit_all(&samples, args.radius),
    }
    .with_context(|| input.clone())?;
    let source = args.source.clone().unwrap_or(input);
    let contact = scan.as_ref().map(|s| s.contact_on_surface_mm);
    for warning in dent_warnings(&raw, &fits[0], rest.as_ref(), contact) {
        eprintln!("{warning}");
    }
    let stiffness = args.force_n.map(|force_n| {
        let (_, depth_mm) = contact_displacement(&raw);
        Stiffness {
            force_n,
            depth_mm: depth_mm.abs(),
        }
    });
    let rows = Rows::of(&raw, args.radius);
    if let Some(path) = &args.plot {
        draw(path, &source, &samples, &fits, args.radius)?;
    }
    if let Some(path) = &args.save {
        let best = &fits[0];
        let name = args.set.clone().unwrap_or_else(|| args.indenter.clone());
        let k = stiffness.as_ref().map(Stiffness::n_per_mm);
        save_param_set(path, &name, &param_set(best, args, &source, k))?;
    }
    let report = Report {
        fits: &fits,
        scan: scan.as_ref(),
        rows,
        stiffness,
    };
    if args.json {
        outln!("{}", report.json())?;
    } else {
        report.print(args, &source)?;
    }
    Ok(())
}

/// The indentation stiffness from `--force-n`: the force over the depth at the contact.
#[derive(Debug, Clone, Copy)]
struct Stiffness {
    /// The force given, N.
    force_n: f64,
    /// The displacement at the contact (the profile's at its smallest radius; for scans, the
    /// contact's), mm.
    depth_mm: f64,
}

impl Stiffness {
    /// N/mm.
    fn n_per_mm(&self) -> f64 {
        self.force_n / self.depth_mm
    }
}

/// What happened to the rows read: how many, and how many were left out for lying beyond R.
#[derive(Debug, Clone, Copy)]
struct Rows {
    /// Rows (profile lines, or scan samples and bins) read.
    read: usize,
    /// Rows beyond `radius_mm`, not fitted (every model is zero there).
    beyond_radius: usize,
    /// The profile radius R, mm.
    radius_mm: f64,
}

impl Rows {
    fn of(raw: &[(f64, f64)], radius_mm: f64) -> Self {
        Self {
            read: raw.len(),
            beyond_radius: raw.iter().filter(|s| s.0 > radius_mm).count(),
            radius_mm,
        }
    }

    /// The rows left out and why, for the text report.
    fn dropped_text(&self) -> String {
        if self.beyond_radius == 0 {
            "none dropped".to_owned()
        } else {
            format!(
                "{} beyond --radius {} mm dropped (the models are zero there)",
                self.beyond_radius, self.radius_mm
            )
        }
    }
}

/// What `clem fit` reports.
struct Report<'a> {
    /// The fits, best first.
    fits: &'a [FitResult],
    /// The scan measurement, when the rows came from two scans.
    scan: Option<&'a ScanProfile>,
    /// The rows read and dropped.
    rows: Rows,
    /// The stiffness, with `--force-n`.
    stiffness: Option<Stiffness>,
}

/// A measured profile before normalisation.
struct Measured {
    /// `(r_mm, displacement_mm)` samples.
    raw: Vec<(f64, f64)>,
    /// Where they came from, for reports and saved sets.
    source: String,
    /// The scan measurement, when the samples came from two scans.
    scan: Option<ScanProfile>,
    /// The rest scan, when the samples came from two scans.
    rest: Option<RestScan>,
}

/// What the dent checks need of the rest scan.
struct RestScan {
    /// Its points (a mesh's vertices), mm.
    points: Vec<DVec3>,
    /// Its typical spacing around the contact (median edge length, or median distance to the
    /// nearest point for a cloud), mm; `None` when too few points lie near the contact.
    spacing_mm: Option<f64>,
}

/// The largest number of rest-scan points near the contact the spacing is measured on (the
/// nearest-neighbour search over them is quadratic).
const SPACING_POINTS: usize = 2000;

impl RestScan {
    fn new(surface: &ScanSurface, contact: DVec3, radius_mm: f64) -> Self {
        let near = |p: &DVec3| p.distance(contact) <= radius_mm;
        let (points, spacing_mm) = match surface {
            ScanSurface::Mesh(mesh) if mesh.triangle_count() > 0 => {
                let p = mesh.positions();
                let lengths = mesh
                    .adjacency()
                    .edges()
                    .map(|(a, b)| (p[a as usize], p[b as usize]))
                    .filter(|(a, b)| near(a) && near(b))
                    .map(|(a, b)| a.distance(b))
                    .collect();
                (p.to_vec(), clem_geom::timing::median(lengths))
            }
            ScanSurface::Mesh(mesh) => (mesh.positions().to_vec(), None),
            ScanSurface::Points(points) => (points.clone(), None),
        };
        let spacing_mm = spacing_mm.or_else(|| {
            let close: Vec<DVec3> = points
                .iter()
                .copied()
                .filter(near)
                .take(SPACING_POINTS)
                .collect();
            let nearest = close
                .iter()
                .enumerate()
                .map(|(i, a)| {
                    close
                        .iter()
                        .enumerate()
                        .filter(|&(j, _)| j != i)
                        .map(|(_, b)| a.distance(*b))
                        .fold(f64::INFINITY, f64::min)
                })
                .filter(|d| d.is_finite())
                .collect();
            clem_geom::timing::median(nearest)
        });
        Self { points, spacing_mm }
    }
}

/// Parameters per model a fitted dent needs at least this many samples for, each: with
/// fewer, the least-squares fit is barely over-determined and noise or the scan's facets
/// set the parameters (three samples per parameter is the usual rule of thumb for
/// non-linear least squares).
const SAMPLES_PER_PARAMETER: usize = 3;

/// The dent is where the measured displacement is at least this fraction of the contact's.
const DENT_FRACTION: f64 = 0.1;

/// Warnings when the data cannot resolve the dent: fewer samples (rest-scan points for
/// scans) in it than [`SAMPLES_PER_PARAMETER`] × the best model's parameters, or a dent whose
/// half-width is under the rest scan's spacing.
fn dent_warnings(
    raw: &[(f64, f64)],
    best: &FitResult,
    rest: Option<&RestScan>,
    contact: Option<DVec3>,
) -> Vec<String> {
    let (_, d0) = contact_displacement(raw);
    let reach = |fraction: f64| {
        raw.iter()
            .filter(|s| s.1.abs() >= fraction * d0.abs())
            .map(|s| s.0)
            .fold(0.0, f64::max)
    };
    let (dent_mm, half_mm) = (reach(DENT_FRACTION), reach(0.5));
    let mut warnings = Vec::new();
    let (count, what) = match (rest, contact) {
        (Some(rest), Some(c)) => (
            rest.points
                .iter()
                .filter(|p| p.distance(c) <= dent_mm)
                .count(),
            "rest-scan points",
        ),
        _ => (raw.iter().filter(|s| s.0 <= dent_mm).count(), "rows"),
    };
    let need = SAMPLES_PER_PARAMETER * best.parameters.len();
    if count < need {
        warnings.push(format!(
            "warning: the dent (displacement over {:.0} % of the contact's, out to r = {dent_mm:.1} mm) spans {count} {what}, fewer than {need} ({SAMPLES_PER_PARAMETER} per parameter of {}): the fit is not determined by the data; measure finer",
            100.0 * DENT_FRACTION,
            best.model.name()
        ));
    }
    if let Some(spacing) = rest.and_then(|r| r.spacing_mm)
        && half_mm < spacing
    {
        warnings.push(format!(
            "warning: the dent's half-width ({half_mm:.1} mm) is under the rest scan's spacing ({spacing:.1} mm): the scan cannot resolve it, so the fit is the facets' shape; scan finer"
        ));
    }
    warnings
}

fn measured(args: &FitArgs) -> Result<Measured> {
    if let Some(path) = &args.profile {
        return Ok(Measured {
            raw: read_profile_csv(&crate::paths::input_file(
                path,
                "--profile",
                "CSV file",
                None,
            )?)?,
            source: format!("profile {}", path.display()),
            scan: None,
            rest: None,
        });
    }
    let (Some(rest), Some(pressed), Some(contact)) = (&args.rest, &args.pressed, args.contact)
    else {
        bail!("clem fit needs --profile FILE.csv, or --rest, --pressed and --contact X,Y,Z");
    };
    let sampling = match (args.direction, args.radial) {
        (Some(direction), _) => Sampling::Line { direction },
        (None, true) => Sampling::Radial,
        (None, false) => bail!("scans need --direction DX,DY,DZ or --radial"),
    };
    let options = ScanOptions {
        sampling,
        step_mm: args.step,
        radius_mm: args.radius,
        measure_along: match args.along {
            Along::SampleNormal => MeasureAlong::SampleNormal,
            Along::ContactNormal => MeasureAlong::ContactNormal,
        },
        ..ScanOptions::default()
    };
    let rest_surface = load_surface(&crate::paths::input_file(
        rest,
        "--rest",
        "scan file",
        None,
    )?)?;
    let pressed_surface = load_surface(&crate::paths::input_file(
        pressed,
        "--pressed",
        "scan file",
        None,
    )?)?;
    let scan = profile_from_scans(&rest_surface, &pressed_surface, contact, &options)
        .with_context(|| format!("scans {} and {}", rest.display(), pressed.display()))?;
    if let ScanSurface::Mesh(mesh) = &rest_surface
        && let Some(warning) = sanity::mesh_units(mesh, &format!("--rest {}", rest.display()))
    {
        eprintln!("{warning}");
    }
    let rest_scan = RestScan::new(&rest_surface, scan.contact_on_surface_mm, args.radius);
    let raw = scan
        .samples
        .iter()
        .map(|s| (s.r_mm, s.displacement_mm))
        .collect();
    let source = format!(
        "scans {} (rest) and {} (pressed) at contact {},{},{}",
        rest.display(),
        pressed.display(),
        contact.x,
        contact.y,
        contact.z
    );
    Ok(Measured {
        raw,
        source,
        scan: Some(scan),
        rest: Some(rest_scan),
    })
}

/// A scan as a mesh when it has faces, else as a point cloud.
fn load_surface(path: &Path) -> Result<ScanSurface> {
    let is_xyz = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("xyz"));
    if !is_xyz {
        match read_mesh(path) {
            Ok(mesh) => return Ok(ScanSurface::Mesh(mesh)),
            Err(IoError::InvalidMesh { .. }) => {}
            Err(e) => return Err(e.into()),
        }
    }
    Ok(ScanSurface::Points(read_points(path)?))
}

fn param_set(
    best: &FitResult,
    args: &FitArgs,
    source: &str,
    stiffness_n_per_mm: Option<f64>,
) -> ParamSet {
    let v = |name| best.value(name).unwrap_or(f64::NAN);
    let model = match best.model {
        FitModel::Clem => ParamModel::Clem {
            alpha: v("alpha"),
            c1: v("c1"),
            c2: v("c2"),
        },
        FitModel::Continuum => ParamModel::Continuum {
            lambda_mm: v("lambda_mm"),
            contact_radius_mm: v("contact_radius_mm"),
        },
    };
    ParamSet {
        model,
        radius_mm: args.radius,
        indenter: args.indenter.clone(),
        source: source.to_string(),
        rmse: Some(best.rmse),
        samples: Some(best.samples),
        stiffness_n_per_mm,
        material: match (args.young, args.length, args.tension) {
            (Some(young_mpa), Some(length_mm), Some(tension_n_per_mm)) => Some(SetMaterial {
                young_mpa,
                length_mm,
                tension_n_per_mm,
            }),
            _ => None,
        },
    }
}

/// What a parameter is measured in (r in mm throughout).
fn parameter_unit(name: &str) -> &'static str {
    match name {
        "alpha" => "1/mm^3",
        "c1" => "1/mm^2",
        "lambda_mm" | "contact_radius_mm" => "mm",
        _ => "",
    }
}

/// `v` in fixed-point notation with `significant` significant digits (at least one decimal
/// for numbers below 10^significant, at most 12).
fn fixed(v: f64, significant: i32) -> String {
    if !v.is_finite() {
        return "undetermined".to_owned();
    }
    if v == 0.0 {
        return "0".to_owned();
    }
    let magnitude = v.abs().log10().floor() as i32;
    let decimals = (significant - 1 - magnitude).clamp(0, 12) as usize;
    format!("{v:.decimals$}")
}

fn fit_json(f: &FitResult) -> Value {
    let mut m = Map::new();
    m.insert("model".into(), f.model.name().into());
    for p in &f.parameters {
        m.insert(p.name.into(), p.value.into());
        m.insert(format!("{}_std_error", p.name), json_number(p.std_error));
    }
    m.insert("rmse".into(), f.rmse.into());
    m.insert("max_abs_error".into(), f.max_abs_error.into());
    m.insert("samples".into(), f.samples.into());
    if let Some(j) = f.jump_at_radius {
        m.insert("jump_at_radius".into(), j.into());
    }
    Value::Object(m)
}

/// JSON has no NaN: an undetermined standard error is `null`.
fn json_number(v: f64) -> Value {
    if v.is_finite() { v.into() } else { Value::Null }
}

impl Report<'_> {
    /// One shape for one model and for all: `models` by name, `ranking` best first.
    fn json(&self) -> Value {
        let models: Map<String, Value> = self
            .fits
            .iter()
            .map(|f| (f.model.name().to_string(), fit_json(f)))
            .collect();
        let mut out = json!({
            "models": models,
            "ranking": self.fits.iter().map(|f| f.model.name()).collect::<Vec<_>>(),
            "error_units": "normalised (displacement / displacement at the contact)",
            "rows": {
                "read": self.rows.read,
                "beyond_radius": self.rows.beyond_radius,
                "radius_mm": self.rows.radius_mm,
            },
        });
        if let Some(scan) = self.scan {
            out["scan"] = json!({
                "used": scan.used,
                "summary": scan.summary(),
            });
        }
        if let Some(k) = &self.stiffness {
            out["stiffness_n_per_mm"] = k.n_per_mm().into();
            out["force_n"] = k.force_n.into();
            out["contact_depth_mm"] = k.depth_mm.into();
        }
        out
    }

    /// The text report: units on every number, fixed-point, the JSON's names.
    fn print(&self, args: &FitArgs, source: &str) -> Result<()> {
        outln!("data: {source}")?;
        if let Some(scan) = self.scan {
            outln!("scan: {}", scan.summary())?;
        }
        outln!(
            "rows: {} read, {}",
            self.rows.read,
            self.rows.dropped_text()
        )?;
        outln!("errors are normalised: displacement / displacement at the contact")?;
        for (rank, f) in self.fits.iter().enumerate() {
            if self.fits.len() > 1 {
                outln!("#{} {}", rank + 1, f.model.name())?;
            } else {
                outln!("{}", f.model.name())?;
            }
            for p in &f.parameters {
                let line = format!(
                    "  {:<18} {:>14} ± {} {}",
                    p.name,
                    fixed(p.value, 6),
                    fixed(p.std_error, 2),
                    parameter_unit(p.name)
                );
                outln!("{}", line.trim_end())?;
            }
            outln!("  {:<18} {:>14}", "rmse", fixed(f.rmse, 4))?;
            outln!(
                "  {:<18} {:>14}",
                "max_abs_error",
                fixed(f.max_abs_error, 4)
            )?;
            outln!(
                "  {:<18} {:>14} of {} rows",
                "samples",
                f.samples,
                self.rows.read
            )?;
            if let Some(j) = f.jump_at_radius {
                outln!(
                    "  {:<18} {:>14} (w(R), the surface's step at r = R)",
                    "jump_at_radius",
                    fixed(j, 4)
                )?;
            }
        }
        if let Some(k) = &self.stiffness {
            outln!(
                "stiffness_n_per_mm {} ({} N over {} mm at the contact)",
                fixed(k.n_per_mm(), 4),
                fixed(k.force_n, 4),
                fixed(k.depth_mm, 4)
            )?;
        }
        if let Some(path) = &args.plot {
            outln!("plot: {}", path.display())?;
        }
        if let Some(path) = &args.save {
            outln!(
                "saved set '{}' ({}) to {}",
                args.set.as_deref().unwrap_or(&args.indenter),
                self.fits[0].model.name(),
                path.display()
            )?;
        }
        Ok(())
    }
}

fn draw(
    path: &Path,
    source: &str,
    samples: &[ProfileSample],
    fits: &[FitResult],
    radius_mm: f64,
) -> Result<()> {
    let measured: Vec<(f64, f64)> = samples
        .iter()
        .filter(|s| s.r_mm <= radius_mm)
        .map(|s| (s.r_mm, s.weight))
        .collect();
    let curves: Vec<FitCurve> = fits
        .iter()
        .map(|f| {
            let points = (0..=600)
                .map(|k| {
                    let r = radius_mm * k as f64 / 600.0;
                    (r, f.profile.weight(r))
                })
                .collect();
            let residuals = measured
                .iter()
                .zip(&f.residuals)
                .map(|(&(r, _), &e)| (r, e))
                .collect();
            FitCurve {
                label: format!("{} (rmse {:.4})", f.model.name(), f.rmse),
                points,
                residuals,
            }
        })
        .collect();
    // A long description would run off the picture: keep the title to one short line.
    let title: String = if source.chars().count() > 64 {
        source
            .chars()
            .take(63)
            .chain(std::iter::once('…'))
            .collect()
    } else {
        source.to_string()
    };
    plot_fit(path, &title, &measured, &curves)
}

#[cfg(test)]
mod tests {
    use super::fixed;

    #[test]
    fn fixed_point_keeps_the_significant_digits() {
        assert_eq!(fixed(9.844864, 6), "9.84486");
        assert_eq!(fixed(0.000_598_1, 4), "0.0005981");
        assert_eq!(fixed(-0.545, 2), "-0.55");
        assert_eq!(fixed(123_456.7, 4), "123457");
        assert_eq!(fixed(f64::NAN, 2), "undetermined");
        assert_eq!(fixed(0.0, 3), "0");
    }
}
