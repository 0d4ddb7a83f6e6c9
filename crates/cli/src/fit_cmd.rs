//! `clem fit`: deformation parameters from a measured profile or from two scans.

use crate::parse;
use crate::plot::{FitCurve, plot_fit};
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
    let stiffness = args.force_n.map(|force| {
        let (_, depth_mm) = contact_displacement(&raw);
        force / depth_mm.abs()
    });
    if let Some(path) = &args.plot {
        draw(path, &source, &samples, &fits, args.radius)?;
    }
    if let Some(path) = &args.save {
        let best = &fits[0];
        let name = args.set.clone().unwrap_or_else(|| args.indenter.clone());
        save_param_set(path, &name, &param_set(best, args, &source, stiffness))?;
    }
    if args.json {
        let mut report = report_json(args, &fits, scan.as_ref());
        if let Some(k) = stiffness {
            report["stiffness_n_per_mm"] = k.into();
        }
        println!("{report}");
    } else {
        print_report(args, &fits, scan.as_ref(), &source);
        if let Some(k) = stiffness {
            println!("stiffness: {k:.4} N/mm (--force-n over the displacement at the contact)");
        }
    }
    Ok(())
}

/// A measured profile before normalisation.
struct Measured {
    /// `(r_mm, displacement_mm)` samples.
    raw: Vec<(f64, f64)>,
    /// Where they came from, for reports and saved sets.
    source: String,
    /// The scan measurement, when the samples came from two scans.
    scan: Option<ScanProfile>,
}

fn measured(args: &FitArgs) -> Result<Measured> {
    if let Some(path) = &args.profile {
        return Ok(Measured {
            raw: read_profile_csv(path)?,
            source: format!("profile {}", path.display()),
            scan: None,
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
    let rest_surface = load_surface(rest)?;
    let pressed_surface = load_surface(pressed)?;
    let scan = profile_from_scans(&rest_surface, &pressed_surface, contact, &options)
        .with_context(|| format!("scans {} and {}", rest.display(), pressed.display()))?;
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

fn report_json(args: &FitArgs, fits: &[FitResult], scan: Option<&ScanProfile>) -> Value {
    let mut out = if args.model == FitChoice::All {
        let models: Map<String, Value> = fits
            .iter()
            .map(|f| (f.model.name().to_string(), fit_json(f)))
            .collect();
        json!({
            "models": models,
            "ranking": fits.iter().map(|f| f.model.name()).collect::<Vec<_>>(),
        })
    } else {
        fit_json(&fits[0])
    };
    if let Some(scan) = scan {
        out["scan"] = json!({
            "used": scan.used,
            "summary": scan.summary(),
        });
    }
    out
}

fn print_report(args: &FitArgs, fits: &[FitResult], scan: Option<&ScanProfile>, source: &str) {
    println!("data: {source}");
    if let Some(scan) = scan {
        println!("scan: {}", scan.summary());
    }
    for (rank, f) in fits.iter().enumerate() {
        if fits.len() > 1 {
            println!("#{} {}", rank + 1, f.model.name());
        } else {
            println!("{}", f.model.name());
        }
        for p in &f.parameters {
            println!("  {:<18} {:>14.6e} ± {:.2e}", p.name, p.value, p.std_error);
        }
        println!("  rmse               {:>14.6}", f.rmse);
        println!("  max |error|        {:>14.6}", f.max_abs_error);
        println!("  samples            {:>14}", f.samples);
        if let Some(j) = f.jump_at_radius {
            println!("  w(R)               {j:>14.6}");
        }
    }
    if let Some(path) = &args.plot {
        println!("plot: {}", path.display());
    }
    if let Some(path) = &args.save {
        println!(
            "saved set '{}' ({}) to {}",
            args.set.as_deref().unwrap_or(&args.indenter),
            fits[0].model.name(),
            path.display()
        );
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
