//! `clem profile`: tabulate w(r).

use crate::model_args::{ModelArgs, jump_note};
use crate::parse;
use anyhow::{Result, bail};
use clap::{ArgGroup, Args};
use clem_model::{AnyProfile, Profile};
use std::io::Write;

/// Arguments of `clem profile`.
#[derive(Debug, Args)]
#[command(group(ArgGroup::new("model_source").args(["model", "params"]).required(true)))]
pub struct ProfileArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// Step between rows, mm.
    #[arg(long, default_value_t = 0.5, value_parser = parse::positive)]
    step: f64,
    /// Print one JSON object instead of CSV.
    #[arg(long)]
    json: bool,
}

/// The radii of the table: 0, S, 2S, ... up to R, and R itself when it is not a multiple of S.
fn radii(radius_mm: f64, step_mm: f64) -> Result<Vec<f64>> {
    let steps = (radius_mm / step_mm + 1e-9).floor();
    if steps > 10_000_000.0 {
        bail!("--step {step_mm} gives more than ten million rows up to R = {radius_mm} mm");
    }
    let mut r: Vec<f64> = (0..=steps as usize).map(|k| k as f64 * step_mm).collect();
    if let Some(last) = r.last_mut() {
        if (radius_mm - *last).abs() <= 1e-9 * radius_mm {
            *last = radius_mm;
        } else {
            r.push(radius_mm);
        }
    }
    Ok(r)
}

/// Runs `clem profile`.
pub fn run(args: &ProfileArgs) -> Result<()> {
    let profile = args.model.profile()?;
    let r = radii(profile.radius_mm(), args.step)?;
    let w: Vec<f64> = r.iter().map(|&r| profile.weight(r)).collect();
    let mut out = std::io::stdout().lock();
    if args.json {
        let mut obj = serde_json::json!({
            "model": match profile { AnyProfile::Clem(_) => "clem", AnyProfile::Continuum(_) => "continuum" },
            "radius_mm": profile.radius_mm(),
            "r_mm": r,
            "weight": w,
        });
        if let AnyProfile::Clem(p) = profile {
            obj["jump_at_radius"] = p.jump_at_radius().into();
        }
        writeln!(out, "{obj}")?;
    } else {
        writeln!(out, "r_mm,weight")?;
        for (r, w) in r.iter().zip(&w) {
            writeln!(out, "{r},{w}")?;
        }
        if let Some(note) = jump_note(&profile) {
            eprintln!("{note}");
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::radii;

    #[test]
    fn radii_are_inclusive() {
        assert_eq!(radii(1.5, 0.5).unwrap(), vec![0.0, 0.5, 1.0, 1.5]);
        assert_eq!(radii(1.2, 0.5).unwrap(), vec![0.0, 0.5, 1.0, 1.2]);
        assert_eq!(radii(15.0, 0.1).unwrap().len(), 151);
        assert!(radii(15.0, 1e-9).is_err());
    }
}
