//! The skin's parameter sets for the trainer (window and headless): the shipped ones, or a
//! `--params` file's, as the session's [`ToolMaterial`]s.
//!
//! A set the file does not hold falls back to the shipped one (and [`MaterialChoice`] says
//! so). A set without `stiffness_n_per_mm` is refused: the trainer renders the force of the
//! same material whose shape it draws, so it needs both.

use anyhow::{Context, Result, bail};
use clem_io::{ParamFile, ParamModel, ParamSet, read_params};
use clem_model::{AnyProfile, ClemProfile, ContinuumProfile};
use clem_sim::{SkinMechanics, ToolMaterial};
use std::path::Path;

/// The default set names for the two tools.
pub const NEEDLE_SET: &str = "needle";
/// See [`NEEDLE_SET`].
pub const FINGER_SET: &str = "finger";

/// The sets a trainer uses, and every set it could switch to.
#[derive(Debug, Clone, PartialEq)]
pub struct MaterialChoice {
    /// The needle's and the finger's sets.
    pub mechanics: SkinMechanics,
    /// Whether each came from the file (`false`: the shipped one, the file lacking it).
    pub from_file: (bool, bool),
    /// Every set usable by the trainer: the shipped two, then the file's (in name order).
    pub available: Vec<ToolMaterial>,
}

/// The validated profile of a saved parameter set (`radius_mm` overrides the set's radius).
pub fn profile_of_set(set: &ParamSet, radius_mm: Option<f64>) -> Result<AnyProfile> {
    let radius = radius_mm.unwrap_or(set.radius_mm);
    Ok(match set.model {
        ParamModel::Clem { alpha, c1, c2 } => ClemProfile::new(alpha, c1, c2, radius)?.into(),
        ParamModel::Continuum {
            lambda_mm,
            contact_radius_mm,
        } => ContinuumProfile::new(lambda_mm, contact_radius_mm, radius)?.into(),
    })
}

/// The set `name` of `file` as a tool's material.
pub fn tool_material(file: &ParamFile, name: &str, set: &ParamSet) -> Result<ToolMaterial> {
    let place = || format!("{}: set '{name}'", file.path.display());
    let profile = profile_of_set(set, None).with_context(place)?;
    let Some(stiffness) = set.stiffness_n_per_mm else {
        bail!(
            "{}: it has no stiffness_n_per_mm; the trainer needs the force with the shape \
             (fit it with `clem fit ... --force-n F`)",
            place()
        );
    };
    let source = format!("{} ({})", file.path.display(), set.source);
    Ok(ToolMaterial::new(name, source, profile, stiffness)?)
}

/// The shipped sets, or those of `params` named `needle_set` and `finger_set` (each falling
/// back to the shipped set when the file lacks it). A file that cannot be read, or a named set
/// that cannot drive the trainer, is an error naming the file and the set.
pub fn choose_materials(
    params: Option<&Path>,
    needle_set: &str,
    finger_set: &str,
) -> Result<MaterialChoice> {
    let shipped = SkinMechanics::shipped()?;
    let mut available = vec![shipped.needle.clone(), shipped.finger.clone()];
    let Some(path) = params else {
        return Ok(MaterialChoice {
            mechanics: shipped,
            from_file: (false, false),
            available,
        });
    };
    let file = read_params(path)?;
    let pick = |name: &str, fallback: &ToolMaterial| -> Result<(ToolMaterial, bool)> {
        match file.sets.get(name) {
            Some(set) => Ok((tool_material(&file, name, set)?, true)),
            None => Ok((fallback.clone(), false)),
        }
    };
    let (needle, needle_from_file) = pick(needle_set, &shipped.needle)?;
    let (finger, finger_from_file) = pick(finger_set, &shipped.finger)?;
    if !needle_from_file && !finger_from_file {
        bail!(
            "{}: holds neither set '{needle_set}' nor '{finger_set}' (it has {}); name them with \
             --needle-set and --finger-set",
            path.display(),
            file.sets.keys().cloned().collect::<Vec<_>>().join(", ")
        );
    }
    // Every other set of the file that can drive the trainer can be switched to.
    available.extend(
        file.sets
            .iter()
            .filter_map(|(name, set)| tool_material(&file, name, set).ok()),
    );
    Ok(MaterialChoice {
        mechanics: SkinMechanics { needle, finger },
        from_file: (needle_from_file, finger_from_file),
        available,
    })
}

/// Which parameter sets a run used, as its result and its record say: `file` (or null), and
/// per tool the set's name, whether it came from the file (else the shipped one), its model,
/// stiffness and source.
pub fn params_json(file: Option<&Path>, materials: &MaterialChoice) -> serde_json::Value {
    let set = |m: &ToolMaterial, from_file: bool| {
        serde_json::json!({
            "set": m.set,
            "from": if from_file { "file" } else { "shipped" },
            "model": m.model_name(),
            "stiffness_n_per_mm": m.stiffness_n_per_mm,
            "source": m.source,
        })
    };
    serde_json::json!({
        "file": file.map(|p| p.display().to_string()),
        "needle": set(&materials.mechanics.needle, materials.from_file.0),
        "finger": set(&materials.mechanics.finger, materials.from_file.1),
    })
}
