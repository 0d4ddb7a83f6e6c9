//! The deformation-model options shared by `profile` and `deform`.

use crate::parse;
use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use clem_app::profile_of_set;
use clem_io::read_params;
use clem_model::{AnyProfile, ClemProfile, ContinuumProfile, DEFAULT_RADIUS_MM, Profile};
use std::path::PathBuf;

/// Which profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModelKind {
    /// The paper's C-LEM exponential (needs --alpha, --c1, --c2).
    Clem,
    /// The continuum Bessel-K0 solution (needs --lambda, --contact-radius).
    Continuum,
}

/// Model selection and parameters: `--model` with its parameters, or a saved set.
#[derive(Debug, Clone, Args)]
pub struct ModelArgs {
    /// Deformation model.
    #[arg(long, value_enum, required_unless_present = "params")]
    pub model: Option<ModelKind>,
    /// A parameter file written by `clem fit --save` (instead of --model and its parameters).
    #[arg(long, conflicts_with = "model")]
    pub params: Option<PathBuf>,
    /// The set to use from --params (needed when the file holds several).
    #[arg(long, requires = "params")]
    pub set: Option<String>,
    /// C-LEM α (with r in mm).
    #[arg(long, value_parser = parse::finite, allow_hyphen_values = true)]
    pub alpha: Option<f64>,
    /// C-LEM C1 (with r in mm).
    #[arg(long, value_parser = parse::finite, allow_hyphen_values = true)]
    pub c1: Option<f64>,
    /// C-LEM C2.
    #[arg(long, value_parser = parse::finite, allow_hyphen_values = true)]
    pub c2: Option<f64>,
    /// Continuum decay length λ = sqrt(k L0 / E), mm.
    #[arg(long, value_parser = parse::finite, allow_hyphen_values = true)]
    pub lambda: Option<f64>,
    /// Continuum contact radius a, mm.
    #[arg(long, value_parser = parse::finite, allow_hyphen_values = true)]
    pub contact_radius: Option<f64>,
    /// Cut-off radius R, mm: points farther from the contact do not move [default: 15, or the
    /// parameter set's].
    #[arg(long, value_parser = parse::finite, allow_hyphen_values = true)]
    pub radius: Option<f64>,
}

impl ModelArgs {
    /// Builds the validated profile, naming the missing or refused parameter.
    pub fn profile(&self) -> Result<AnyProfile> {
        if let Some(path) = &self.params {
            let file = read_params(path)?;
            let (name, set) = file.set(self.set.as_deref())?;
            return profile_of_set(set, self.radius)
                .with_context(|| format!("{}: set '{name}'", path.display()));
        }
        let radius = self.radius.unwrap_or(DEFAULT_RADIUS_MM);
        let need = |v: Option<f64>, flag: &str| -> Result<f64> {
            v.with_context(|| format!("--model {} needs {flag}", self.model_name()))
        };
        let forbid = |v: Option<f64>, flag: &str| -> Result<()> {
            if v.is_some() {
                bail!("{flag} does not apply to --model {}", self.model_name());
            }
            Ok(())
        };
        Ok(match self.model {
            Some(ModelKind::Clem) | None => {
                forbid(self.lambda, "--lambda")?;
                forbid(self.contact_radius, "--contact-radius")?;
                let p = ClemProfile::new(
                    need(self.alpha, "--alpha")?,
                    need(self.c1, "--c1")?,
                    need(self.c2, "--c2")?,
                    radius,
                )
                .context("C-LEM parameters")?;
                AnyProfile::Clem(p)
            }
            Some(ModelKind::Continuum) => {
                forbid(self.alpha, "--alpha")?;
                forbid(self.c1, "--c1")?;
                forbid(self.c2, "--c2")?;
                let p = ContinuumProfile::new(
                    need(self.lambda, "--lambda")?,
                    need(self.contact_radius, "--contact-radius")?,
                    radius,
                )
                .context("continuum parameters")?;
                AnyProfile::Continuum(p)
            }
        })
    }

    fn model_name(&self) -> &'static str {
        match self.model {
            Some(ModelKind::Clem) | None => "clem",
            Some(ModelKind::Continuum) => "continuum",
        }
    }
}

/// A note for stderr when the C-LEM surface jumps noticeably at r = R.
pub fn jump_note(profile: &AnyProfile) -> Option<String> {
    match profile {
        AnyProfile::Clem(p) if p.jump_at_radius() > 1e-3 => Some(format!(
            "note: w(R) = {:.4}: at r = {} mm the surface jumps by {:.2} % of the tool displacement",
            p.jump_at_radius(),
            p.radius_mm(),
            100.0 * p.jump_at_radius()
        )),
        _ => None,
    }
}
