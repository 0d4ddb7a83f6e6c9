//! Parameter files: named sets of fitted deformation parameters, stored as TOML.
//!
//! One file holds several sets, one table each, so that every indenter (needle tip, fingertip)
//! keeps its own parameters:
//!
//! ```toml
//! # clem parameter sets
//! [sets.needle]
//! model = "clem"            # or "continuum"
//! alpha = 0.0008            # C-LEM only: alpha, c1, c2
//! c1 = 0.25
//! c2 = 0.0
//! radius_mm = 15.0          # cut-off radius R
//! indenter = "needle"       # what it was measured with
//! source = "where the data came from"
//! rmse = 0.004              # optional: fit quality
//! samples = 61              # optional: number of measured points
//! stiffness_n_per_mm = 0.2  # optional: the indentation stiffness F/depth (the trainer needs it)
//! young_mpa = 0.02          # optional, all three or none: the LEM material it was fitted to
//! length_mm = 10.0
//! tension_n_per_mm = 0.086
//!
//! [sets.finger]
//! model = "continuum"
//! lambda_mm = 4.0           # continuum only: lambda_mm, contact_radius_mm
//! contact_radius_mm = 3.0
//! radius_mm = 20.0
//! indenter = "finger"
//! source = "..."
//! ```
//!
//! [`read_params`] checks every set: each key known to its model and present, every number
//! finite, `radius_mm`, `lambda_mm`, `contact_radius_mm`, `stiffness_n_per_mm` and the
//! material's three values positive (the material all three or none), `rmse` not negative and
//! `samples` a whole number. Each failure is one line naming the file, the set and the key.
//! Whether a C-LEM set stays bounded on `[0, R]` is the model's question (`clem-model`), not
//! the file's. [`save_param_set`] merges one set into a file, keeping the others, and replaces
//! the file atomically; comments in a file it rewrites are not kept.

use crate::IoError;
use crate::file::{read_toml_text, write_atomically};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// The largest parameter file read, bytes; a real one is a few hundred bytes per set.
const MAX_FILE_BYTES: u64 = 1 << 20;

/// The first line of every file [`save_param_set`] writes.
const HEADER: &str = "# clem parameter sets\n";

/// The keys every set takes beside `model`, whatever its model.
const COMMON_KEYS: [&str; 9] = [
    "radius_mm",
    "indenter",
    "source",
    "rmse",
    "samples",
    "stiffness_n_per_mm",
    "young_mpa",
    "length_mm",
    "tension_n_per_mm",
];

/// The parameters of one deformation model, tagged by `model` in the file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "lowercase")]
pub enum ParamModel {
    /// The paper's C-LEM profile `w(r) = exp(α r³/6 − C1 r²/2 + C1 r + C2)`, r in mm
    /// (`model = "clem"`). The constants may take any sign.
    Clem {
        /// α = E/(k L0), mm⁻³ in the exponent.
        alpha: f64,
        /// C1, mm⁻² in the exponent.
        c1: f64,
        /// C2, dimensionless.
        c2: f64,
    },
    /// The continuum (Bessel K0) profile `w(r) = K0(max(r, a)/λ) / K0(a/λ)`
    /// (`model = "continuum"`).
    Continuum {
        /// λ = sqrt(k L0 / E), mm; positive.
        lambda_mm: f64,
        /// The contact radius a, mm; positive.
        contact_radius_mm: f64,
    },
}

impl ParamModel {
    /// The value of `model` in the file: `"clem"` or `"continuum"`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Clem { .. } => "clem",
            Self::Continuum { .. } => "continuum",
        }
    }
}

/// One named parameter set: a model's parameters with the cut-off radius and where they came
/// from.
///
/// Deserializing it with serde checks only the shape; [`read_params`] also checks the values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamSet {
    /// The model and its parameters.
    #[serde(flatten)]
    pub model: ParamModel,
    /// The cut-off radius R, mm: points farther than this from the contact do not move.
    pub radius_mm: f64,
    /// What the profile was measured with, e.g. `"needle"` or `"finger"`.
    pub indenter: String,
    /// Free text: where the data came from.
    pub source: String,
    /// Root-mean-square residual of the fit, in units of the normalised weight, if known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rmse: Option<f64>,
    /// The number of measured points the set was fitted to, if known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub samples: Option<usize>,
    /// The indentation stiffness under this indenter, N/mm: the force on the indenter per mm of
    /// depth at the contact (measured with `clem fit --force-n`, or for a LEM reference its
    /// reaction force per depth). The trainer renders the skin with it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stiffness_n_per_mm: Option<f64>,
    /// The long-element material the set was fitted to, when it came from a LEM reference.
    #[serde(flatten, default, skip_serializing_if = "Option::is_none")]
    pub material: Option<SetMaterial>,
}

/// The long-element material of a LEM reference (keys `young_mpa`, `length_mm`,
/// `tension_n_per_mm` of the set).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SetMaterial {
    /// Young's modulus E, N/mm² (MPa).
    pub young_mpa: f64,
    /// Rest length L0 of the long elements, mm.
    pub length_mm: f64,
    /// Surface tension k, N/mm.
    pub tension_n_per_mm: f64,
}

/// The contents of a parameter file: its sets by name.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ParamFile {
    /// The sets, by name (the `NAME` of `[sets.NAME]`).
    pub sets: BTreeMap<String, ParamSet>,
    /// The file the sets were read from, for error messages; empty for one built in memory.
    #[serde(skip)]
    pub path: PathBuf,
}

impl ParamFile {
    /// The set called `name`, or with `None` the only set of the file. Returns the set's name
    /// with it.
    ///
    /// Fails with [`IoError::NoSuchSet`], listing the names the file holds, when `name` is
    /// not there, or when it is `None` and the file holds several sets (or none).
    pub fn set(&self, name: Option<&str>) -> Result<(&str, &ParamSet), IoError> {
        let found = match name {
            Some(name) => self.sets.get_key_value(name),
            None if self.sets.len() == 1 => self.sets.iter().next(),
            None => None,
        };
        found
            .map(|(name, set)| (name.as_str(), set))
            .ok_or_else(|| IoError::NoSuchSet {
                path: self.path.clone(),
                requested: name.map(str::to_string),
                available: self.sets.keys().cloned().collect(),
            })
    }
}

/// Reads and checks a parameter file. A file that holds no sets is an error.
pub fn read_params(path: &Path) -> Result<ParamFile, IoError> {
    let text = read_text(path)?;
    let file = parse_params(path, &text)?;
    if file.sets.is_empty() {
        return Err(IoError::params(
            path,
            "the file holds no parameter sets; expected [sets.NAME] tables",
        ));
    }
    Ok(file)
}

/// Writes `set` as `[sets.NAME]` into the parameter file at `path`: a file that exists keeps
/// its other sets and has a set of the same name replaced; a missing file is created.
///
/// The set is checked as [`read_params`] would check it, and an existing file that is not a
/// valid parameter file is refused rather than overwritten. The new file goes to a temporary
/// file renamed into place, so a failure leaves `path` as it was. Comments in an existing file
/// are not kept.
pub fn save_param_set(path: &Path, name: &str, set: &ParamSet) -> Result<(), IoError> {
    if let Err(reason) = check_set(name, set) {
        return Err(IoError::Unrepresentable {
            path: path.to_path_buf(),
            format: "a parameter file",
            reason,
        });
    }
    let mut file = match read_text(path) {
        Ok(text) => parse_params(path, &text)?,
        Err(IoError::Read { source, .. }) if source.kind() == io::ErrorKind::NotFound => {
            ParamFile::default()
        }
        Err(e) => return Err(e),
    };
    file.sets.insert(name.to_string(), set.clone());
    let body = toml::to_string(&file).map_err(|e| IoError::Unrepresentable {
        path: path.to_path_buf(),
        format: "TOML",
        reason: e
            .to_string()
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" "),
    })?;
    write_atomically(path, |w| {
        w.write_all(HEADER.as_bytes())?;
        w.write_all(body.as_bytes())
    })
}

/// The file's text, refusing folders, huge files and text that is not UTF-8.
fn read_text(path: &Path) -> Result<String, IoError> {
    read_toml_text(path, MAX_FILE_BYTES, |len| {
        IoError::params(
            path,
            format!("{len} bytes is too large for a parameter file (at most {MAX_FILE_BYTES})"),
        )
    })
}

/// Parses and checks the text of a parameter file; zero sets are allowed here.
fn parse_params(path: &Path, text: &str) -> Result<ParamFile, IoError> {
    let table: toml::Table = toml::from_str(text).map_err(|e| {
        let place = e
            .span()
            .map(|span| {
                let (line, column) = line_column(text, span.start);
                format!("line {line}, column {column}: ")
            })
            .unwrap_or_default();
        IoError::parse(path, "TOML", format!("{place}{}", e.message()))
    })?;
    let sets = sets_from_table(table).map_err(|reason| IoError::params(path, reason))?;
    Ok(ParamFile {
        sets,
        path: path.to_path_buf(),
    })
}

/// 1-based line and column (in characters) of byte `offset` of `text`.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = text.get(..offset).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    (line, column)
}

/// The sets of a parsed file, or why they are not valid.
fn sets_from_table(table: toml::Table) -> Result<BTreeMap<String, ParamSet>, String> {
    let mut sets = BTreeMap::new();
    for (key, value) in table {
        if key != "sets" {
            return Err(format!(
                "unknown top-level key `{}`; parameter sets go in [sets.NAME] tables",
                key.escape_debug()
            ));
        }
        let toml::Value::Table(named) = value else {
            return Err(format!(
                "`sets` must hold tables [sets.NAME], not a {}",
                value.type_str()
            ));
        };
        for (name, value) in named {
            let shown = name.escape_debug().to_string();
            let toml::Value::Table(fields) = value else {
                return Err(format!(
                    "`sets.{shown}` must be a table [sets.{shown}], not a {}",
                    value.type_str()
                ));
            };
            let set =
                set_from_table(fields).map_err(|reason| format!("set `{shown}`: {reason}"))?;
            check_set(&name, &set)?;
            sets.insert(name, set);
        }
    }
    Ok(sets)
}

/// One set from its table: the keys its model takes, each present and of the right type.
fn set_from_table(mut fields: toml::Table) -> Result<ParamSet, String> {
    let model = match fields.remove("model") {
        None => return Err("missing key `model` (\"clem\" or \"continuum\")".to_string()),
        Some(toml::Value::String(model)) => model,
        Some(other) => {
            return Err(format!(
                "key `model`: expected the string \"clem\" or \"continuum\", found a {}",
                other.type_str()
            ));
        }
    };
    let (model_keys, other_model, other_keys): (&[&str], &str, &[&str]) = match model.as_str() {
        "clem" => (
            &["alpha", "c1", "c2"],
            "continuum",
            &["lambda_mm", "contact_radius_mm"],
        ),
        "continuum" => (
            &["lambda_mm", "contact_radius_mm"],
            "clem",
            &["alpha", "c1", "c2"],
        ),
        _ => {
            return Err(format!(
                "key `model`: unknown model \"{}\"; expected \"clem\" or \"continuum\"",
                model.escape_debug()
            ));
        }
    };

    let known: Vec<&str> = model_keys
        .iter()
        .chain(COMMON_KEYS.iter())
        .copied()
        .collect();
    for key in fields.keys() {
        if known.contains(&key.as_str()) {
            continue;
        }
        let shown = key.escape_debug();
        if other_keys.contains(&key.as_str()) {
            return Err(format!(
                "key `{shown}` is a parameter of model = \"{other_model}\", not of model = \"{model}\""
            ));
        }
        let hint = known
            .iter()
            .filter(|k| !fields.contains_key(**k))
            .map(|k| (edit_distance(key, k), *k))
            .filter(|(d, k)| *d <= 2 || (key.len() >= 3 && k.starts_with(key.as_str())))
            .min()
            .map(|(_, k)| format!(" (did you mean `{k}`?)"))
            .unwrap_or_default();
        return Err(format!(
            "unknown key `{shown}`{hint}; a {model} set takes model, {}",
            known.join(", ")
        ));
    }

    let model = if model == "clem" {
        ParamModel::Clem {
            alpha: number(&mut fields, "alpha")?,
            c1: number(&mut fields, "c1")?,
            c2: number(&mut fields, "c2")?,
        }
    } else {
        ParamModel::Continuum {
            lambda_mm: number(&mut fields, "lambda_mm")?,
            contact_radius_mm: number(&mut fields, "contact_radius_mm")?,
        }
    };
    Ok(ParamSet {
        model,
        radius_mm: number(&mut fields, "radius_mm")?,
        indenter: text(&mut fields, "indenter")?,
        source: text(&mut fields, "source")?,
        rmse: optional_number(&mut fields, "rmse")?,
        samples: optional_count(&mut fields, "samples")?,
        stiffness_n_per_mm: optional_number(&mut fields, "stiffness_n_per_mm")?,
        material: material(&mut fields)?,
    })
}

/// The material keys: all three, or none.
fn material(fields: &mut toml::Table) -> Result<Option<SetMaterial>, String> {
    let young = optional_number(fields, "young_mpa")?;
    let length = optional_number(fields, "length_mm")?;
    let tension = optional_number(fields, "tension_n_per_mm")?;
    match (young, length, tension) {
        (Some(young_mpa), Some(length_mm), Some(tension_n_per_mm)) => Ok(Some(SetMaterial {
            young_mpa,
            length_mm,
            tension_n_per_mm,
        })),
        (None, None, None) => Ok(None),
        _ => Err(
            "the material needs all three of `young_mpa`, `length_mm` and `tension_n_per_mm`, or none"
                .to_string(),
        ),
    }
}

/// The number under `key` (a TOML float or integer), which must be present.
fn number(fields: &mut toml::Table, key: &str) -> Result<f64, String> {
    optional_number(fields, key)?.ok_or_else(|| format!("missing key `{key}` (a number)"))
}

/// The number under `key` if there is one.
fn optional_number(fields: &mut toml::Table, key: &str) -> Result<Option<f64>, String> {
    match fields.remove(key) {
        None => Ok(None),
        Some(toml::Value::Float(x)) => Ok(Some(x)),
        // Every count a parameter file could sensibly hold is exact in f64.
        Some(toml::Value::Integer(i)) => Ok(Some(i as f64)),
        Some(other) => Err(format!(
            "key `{key}`: expected a number, found {}",
            describe(&other)
        )),
    }
}

/// The non-negative whole number under `key` if there is one.
fn optional_count(fields: &mut toml::Table, key: &str) -> Result<Option<usize>, String> {
    match fields.remove(key) {
        None => Ok(None),
        Some(toml::Value::Integer(i)) => usize::try_from(i)
            .map(Some)
            .map_err(|_| format!("key `{key}`: expected a count of 0 or more, found {i}")),
        Some(other) => Err(format!(
            "key `{key}`: expected a whole number, found {}",
            describe(&other)
        )),
    }
}

/// The string under `key`, which must be present.
fn text(fields: &mut toml::Table, key: &str) -> Result<String, String> {
    match fields.remove(key) {
        None => Err(format!("missing key `{key}` (a string)")),
        Some(toml::Value::String(s)) => Ok(s),
        Some(other) => Err(format!(
            "key `{key}`: expected a string, found {}",
            describe(&other)
        )),
    }
}

/// A value for an error message: its type, and the value itself when it is short.
fn describe(value: &toml::Value) -> String {
    match value {
        toml::Value::String(s) if s.chars().count() <= 40 => {
            format!("the string \"{}\"", s.escape_debug())
        }
        toml::Value::Boolean(b) => format!("the boolean {b}"),
        toml::Value::Float(x) => format!("the float {x}"),
        toml::Value::Integer(i) => format!("the integer {i}"),
        other => format!("a {}", other.type_str()),
    }
}

/// Checks the values of a set named `name`; the reason names the set and the key.
fn check_set(name: &str, set: &ParamSet) -> Result<(), String> {
    let shown = name.escape_debug();
    if name.is_empty() {
        return Err("a parameter set needs a non-empty name".to_string());
    }
    let mut numbers: Vec<(&str, f64, Range)> = Vec::with_capacity(10);
    match set.model {
        ParamModel::Clem { alpha, c1, c2 } => {
            numbers.push(("alpha", alpha, Range::Any));
            numbers.push(("c1", c1, Range::Any));
            numbers.push(("c2", c2, Range::Any));
        }
        ParamModel::Continuum {
            lambda_mm,
            contact_radius_mm,
        } => {
            numbers.push(("lambda_mm", lambda_mm, Range::Positive));
            numbers.push(("contact_radius_mm", contact_radius_mm, Range::Positive));
        }
    }
    numbers.push(("radius_mm", set.radius_mm, Range::Positive));
    if let Some(rmse) = set.rmse {
        numbers.push(("rmse", rmse, Range::NotNegative));
    }
    if let Some(k) = set.stiffness_n_per_mm {
        numbers.push(("stiffness_n_per_mm", k, Range::Positive));
    }
    if let Some(m) = set.material {
        numbers.push(("young_mpa", m.young_mpa, Range::Positive));
        numbers.push(("length_mm", m.length_mm, Range::Positive));
        numbers.push(("tension_n_per_mm", m.tension_n_per_mm, Range::Positive));
    }
    for (key, value, range) in numbers {
        if !value.is_finite() {
            return Err(format!(
                "set `{shown}`: key `{key}` must be a finite number, not {value}"
            ));
        }
        match range {
            Range::Positive if value <= 0.0 => {
                return Err(format!(
                    "set `{shown}`: key `{key}` must be positive, not {value}"
                ));
            }
            Range::NotNegative if value < 0.0 => {
                return Err(format!(
                    "set `{shown}`: key `{key}` must not be negative, not {value}"
                ));
            }
            _ => {}
        }
    }
    Ok(())
}

/// The values a number may take.
#[derive(Debug, Clone, Copy)]
enum Range {
    Any,
    Positive,
    NotNegative,
}

/// Levenshtein distance between two short keys, for "did you mean" hints.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let above = row[j + 1];
            row[j + 1] = if ca == *cb {
                diagonal
            } else {
                1 + diagonal.min(above).min(row[j])
            };
            diagonal = above;
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs;

    const GOOD: &str = r#"
# clem parameter sets
[sets.needle]
model = "clem"            # or "continuum"
alpha = 0.0008            # C-LEM only
c1 = 0.25
c2 = 0.0
radius_mm = 15.0
indenter = "needle"       # what it was measured with
source = "free text: where the data came from"
rmse = 0.004              # optional fit quality
samples = 61              # optional
stiffness_n_per_mm = 0.2  # optional
young_mpa = 0.02          # optional: all three or none
length_mm = 10
tension_n_per_mm = 0.086
[sets.finger]
model = "continuum"
lambda_mm = 4.0           # continuum only
contact_radius_mm = 3.0
radius_mm = 20
indenter = "finger"
source = "..."
"#;

    fn needle() -> ParamSet {
        ParamSet {
            model: ParamModel::Clem {
                alpha: 0.0008,
                c1: 0.25,
                c2: 0.0,
            },
            radius_mm: 15.0,
            indenter: "needle".into(),
            source: "free text: where the data came from".into(),
            rmse: Some(0.004),
            samples: Some(61),
            stiffness_n_per_mm: Some(0.2),
            material: Some(SetMaterial {
                young_mpa: 0.02,
                length_mm: 10.0,
                tension_n_per_mm: 0.086,
            }),
        }
    }

    fn finger() -> ParamSet {
        ParamSet {
            model: ParamModel::Continuum {
                lambda_mm: 4.0,
                contact_radius_mm: 3.0,
            },
            radius_mm: 20.0,
            indenter: "finger".into(),
            source: "...".into(),
            rmse: None,
            samples: None,
            stiffness_n_per_mm: None,
            material: None,
        }
    }

    /// Writes `text` to a file in a fresh folder and reads it back as a parameter file.
    fn read_text_file(text: &str) -> (tempfile::TempDir, PathBuf, Result<ParamFile, IoError>) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("params.toml");
        fs::write(&path, text).unwrap();
        let result = read_params(&path);
        (dir, path, result)
    }

    /// The one-line message of reading `text`, which must fail.
    fn error_of(text: &str) -> String {
        let (_dir, path, result) = read_text_file(text);
        let e = result.unwrap_err();
        let msg = e.to_string();
        assert!(!msg.contains('\n'), "not one line: {msg}");
        assert!(msg.contains("params.toml"), "no file name: {msg}");
        assert_eq!(e.path(), path);
        msg
    }

    #[test]
    fn reads_the_documented_format() {
        let (_dir, path, result) = read_text_file(GOOD);
        let file = result.unwrap();
        assert_eq!(file.sets.len(), 2);
        assert_eq!(file.sets["needle"], needle());
        assert_eq!(file.sets["finger"], finger());
        assert_eq!(file.path, path);
        assert_eq!(file.set(Some("finger")).unwrap(), ("finger", &finger()));
        assert_eq!(file.sets["needle"].model.name(), "clem");
    }

    #[test]
    fn serde_deserialize_agrees_with_read() {
        let file: ParamFile = toml::from_str(GOOD).unwrap();
        assert_eq!(file.sets["needle"], needle());
        assert_eq!(file.sets["finger"], finger());
    }

    #[test]
    fn round_trip_of_two_sets() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fit.toml");
        let mut odd = needle();
        odd.model = ParamModel::Clem {
            alpha: -1.234_567_890_123e-7,
            c1: 0.1 + 0.2,
            c2: -3.0,
        };
        odd.source = "scan \"A\"\nline two; ünïcödé".into();
        save_param_set(&path, "needle", &odd).unwrap();
        save_param_set(&path, "finger", &finger()).unwrap();
        let text = fs::read_to_string(&path).unwrap();
        assert!(text.starts_with(HEADER), "{text}");
        assert!(text.contains("[sets.needle]"), "{text}");
        assert!(text.contains("model = \"continuum\""), "{text}");
        let file = read_params(&path).unwrap();
        assert_eq!(file.sets.len(), 2);
        assert_eq!(file.sets["needle"], odd, "bit-exact numbers and text");
        assert_eq!(file.sets["finger"], finger());
        // Nothing but the file itself is left in the folder.
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn merge_keeps_the_other_set_and_replaces_the_same_name() {
        let (dir, path, result) = read_text_file(GOOD);
        result.unwrap();
        let mut refit = needle();
        refit.model = ParamModel::Continuum {
            lambda_mm: 2.5,
            contact_radius_mm: 0.4,
        };
        refit.rmse = None;
        save_param_set(&path, "needle", &refit).unwrap();
        save_param_set(&path, "needle 2", &needle()).unwrap();
        let file = read_params(&path).unwrap();
        let names: Vec<&str> = file.sets.keys().map(String::as_str).collect();
        assert_eq!(names, ["finger", "needle", "needle 2"]);
        assert_eq!(file.sets["finger"], finger());
        assert_eq!(file.sets["needle"], refit);
        assert_eq!(file.sets["needle 2"], needle());
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn save_refuses_to_overwrite_a_broken_file_or_write_a_bad_set() {
        let (_dir, path, _) = read_text_file("[sets.x]\nmodel = \"clem\"\nalpha = \n");
        let msg = save_param_set(&path, "needle", &needle())
            .unwrap_err()
            .to_string();
        assert!(msg.contains("not a valid TOML file"), "{msg}");
        assert_eq!(
            fs::read_to_string(&path).unwrap(),
            "[sets.x]\nmodel = \"clem\"\nalpha = \n"
        );

        let mut bad = needle();
        bad.radius_mm = f64::NAN;
        let other = path.with_file_name("new.toml");
        let msg = save_param_set(&other, "needle", &bad)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("new.toml") && msg.contains("`radius_mm`") && msg.contains("finite"),
            "{msg}"
        );
        assert!(!other.exists());
        let msg = save_param_set(&other, "", &needle())
            .unwrap_err()
            .to_string();
        assert!(msg.contains("non-empty name"), "{msg}");
    }

    #[test]
    fn save_into_a_file_with_no_sets_or_a_missing_folder() {
        let (_dir, path, _) = read_text_file("# nothing yet\n");
        save_param_set(&path, "needle", &needle()).unwrap();
        assert_eq!(read_params(&path).unwrap().sets["needle"], needle());
        let missing = path.with_file_name("no/such/dir/p.toml");
        let msg = save_param_set(&missing, "needle", &needle())
            .unwrap_err()
            .to_string();
        assert!(
            msg.starts_with("cannot write ") && msg.contains("p.toml"),
            "{msg}"
        );
    }

    #[test]
    fn choosing_a_set() {
        let (_dir, _path, result) = read_text_file(GOOD);
        let file = result.unwrap();
        let msg = file.set(None).unwrap_err().to_string();
        assert!(
            msg.contains("params.toml holds 2 parameter sets (`finger`, `needle`)"),
            "{msg}"
        );
        let e = file.set(Some("neddle")).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("no parameter set named `neddle`; its sets: `finger`, `needle`"),
            "{msg}"
        );
        assert!(matches!(e, IoError::NoSuchSet { available, .. } if available.len() == 2));

        let empty = ParamFile {
            path: "mem.toml".into(),
            ..ParamFile::default()
        };
        let msg = empty.set(None).unwrap_err().to_string();
        assert_eq!(msg, "mem.toml holds no parameter sets");

        let (_dir, _path, result) = read_text_file(&GOOD[..GOOD.find("[sets.finger]").unwrap()]);
        let only = result.unwrap();
        assert_eq!(only.set(None).unwrap(), ("needle", &needle()));
    }

    /// `GOOD` with `from` replaced by `to` (which must occur).
    fn edited(from: &str, to: &str) -> String {
        assert!(GOOD.contains(from), "{from}");
        GOOD.replacen(from, to, 1)
    }

    #[test]
    fn missing_keys_are_named() {
        let msg = error_of(&edited("alpha = 0.0008", ""));
        assert!(
            msg.contains("set `needle`: missing key `alpha` (a number)"),
            "{msg}"
        );
        let msg = error_of(&edited("model = \"continuum\"", ""));
        assert!(msg.contains("set `finger`: missing key `model`"), "{msg}");
        let msg = error_of(&edited("radius_mm = 20", ""));
        assert!(
            msg.contains("set `finger`: missing key `radius_mm`"),
            "{msg}"
        );
        let msg = error_of(&edited("indenter = \"needle\"", ""));
        assert!(
            msg.contains("set `needle`: missing key `indenter`"),
            "{msg}"
        );
        let msg = error_of(&edited("source = \"...\"", ""));
        assert!(msg.contains("set `finger`: missing key `source`"), "{msg}");
    }

    #[test]
    fn misspelt_and_foreign_keys_are_named() {
        let msg = error_of(&edited("alpha = ", "alpah = "));
        assert!(
            msg.contains("set `needle`: unknown key `alpah` (did you mean `alpha`?)"),
            "{msg}"
        );
        let msg = error_of(&edited("lambda_mm = 4.0", "lambda = 4.0"));
        assert!(
            msg.contains("set `finger`: unknown key `lambda` (did you mean `lambda_mm`?)"),
            "{msg}"
        );
        let msg = error_of(&edited("radius_mm = 20", "radius = 20"));
        assert!(msg.contains("(did you mean `radius_mm`?)"), "{msg}");
        let msg = error_of(&edited("c2 = 0.0", "c2 = 0.0\nlambda_mm = 1.0"));
        assert!(
            msg.contains("set `needle`: key `lambda_mm` is a parameter of model = \"continuum\""),
            "{msg}"
        );
        let msg = error_of(&edited("[sets.finger]", "[set.finger]"));
        assert!(msg.contains("unknown top-level key `set`"), "{msg}");
    }

    #[test]
    fn unknown_models_and_wrong_types_are_named() {
        let msg = error_of(&edited("model = \"clem\"", "model = \"lem\""));
        assert!(
            msg.contains("set `needle`: key `model`: unknown model \"lem\""),
            "{msg}"
        );
        let msg = error_of(&edited("model = \"clem\"", "model = 1"));
        assert!(
            msg.contains("set `needle`: key `model`: expected the string"),
            "{msg}"
        );
        let msg = error_of(&edited("c1 = 0.25", "c1 = \"0.25\""));
        assert!(
            msg.contains("set `needle`: key `c1`: expected a number, found the string \"0.25\""),
            "{msg}"
        );
        let msg = error_of(&edited("c1 = 0.25", "c1 = true"));
        assert!(
            msg.contains("key `c1`: expected a number, found the boolean"),
            "{msg}"
        );
        let msg = error_of(&edited("indenter = \"finger\"", "indenter = 3"));
        assert!(
            msg.contains("set `finger`: key `indenter`: expected a string, found the integer 3"),
            "{msg}"
        );
        let msg = error_of(&edited("samples = 61", "samples = 61.5"));
        assert!(
            msg.contains("key `samples`: expected a whole number"),
            "{msg}"
        );
        let msg = error_of(&edited("samples = 61", "samples = -1"));
        assert!(msg.contains("key `samples`: expected a count"), "{msg}");
        let msg = error_of(&edited("[sets.finger]", "[sets]\nfinger = 3\n[sets.other]"));
        assert!(msg.contains("`sets.finger` must be a table"), "{msg}");
        let msg = error_of("sets = 3\n");
        assert!(msg.contains("`sets` must hold tables"), "{msg}");
    }

    #[test]
    fn non_finite_and_out_of_range_numbers_are_refused() {
        for (from, to, key) in [
            ("alpha = 0.0008", "alpha = nan", "alpha"),
            ("c1 = 0.25", "c1 = inf", "c1"),
            ("c2 = 0.0", "c2 = -inf", "c2"),
            ("radius_mm = 15.0", "radius_mm = +inf", "radius_mm"),
            ("rmse = 0.004", "rmse = nan", "rmse"),
            ("lambda_mm = 4.0", "lambda_mm = -nan", "lambda_mm"),
            (
                "contact_radius_mm = 3.0",
                "contact_radius_mm = inf",
                "contact_radius_mm",
            ),
        ] {
            let msg = error_of(&edited(from, to));
            assert!(
                msg.contains(&format!("key `{key}` must be a finite number")),
                "{to}: {msg}"
            );
        }
        for (from, to, key) in [
            ("radius_mm = 15.0", "radius_mm = 0.0", "radius_mm"),
            ("radius_mm = 20", "radius_mm = -2", "radius_mm"),
            ("lambda_mm = 4.0", "lambda_mm = 0", "lambda_mm"),
            (
                "contact_radius_mm = 3.0",
                "contact_radius_mm = -1e-3",
                "contact_radius_mm",
            ),
            (
                "stiffness_n_per_mm = 0.2",
                "stiffness_n_per_mm = 0",
                "stiffness_n_per_mm",
            ),
            ("young_mpa = 0.02", "young_mpa = -0.02", "young_mpa"),
        ] {
            let msg = error_of(&edited(from, to));
            assert!(
                msg.contains(&format!("key `{key}` must be positive")),
                "{to}: {msg}"
            );
        }
        let msg = error_of(&edited("length_mm = 10\n", ""));
        assert!(msg.contains("needs all three of `young_mpa`"), "{msg}");
        let msg = error_of(&edited("rmse = 0.004", "rmse = -0.1"));
        assert!(msg.contains("key `rmse` must not be negative"), "{msg}");
        // Negative C-LEM constants are legitimate fits.
        let (_dir, _path, result) = read_text_file(&edited("c1 = 0.25", "c1 = -0.25"));
        assert!(result.is_ok());
    }

    #[test]
    fn empty_files_and_files_without_sets() {
        for text in ["", "\n\n", "# just a comment\n", "[sets]\n"] {
            let msg = error_of(text);
            assert!(msg.contains("holds no parameter sets"), "{text:?}: {msg}");
        }
    }

    #[test]
    fn toml_syntax_errors_are_one_line_with_a_place() {
        let msg = error_of("[sets.needle]\nmodel = \"clem\"\nalpha = 0.1.2\n");
        assert!(
            msg.contains("params.toml is not a valid TOML file: line 3, column"),
            "{msg}"
        );
        let msg = error_of("[sets.a]\nmodel = \"clem\"\nmodel = \"clem\"\n");
        assert!(msg.contains("line 3"), "{msg}");
        let msg = error_of("\u{0}\u{1}binary");
        assert!(msg.contains("not a valid TOML file"), "{msg}");
    }

    #[test]
    fn unreadable_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let msg = read_params(&dir.path().join("none.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            msg.starts_with("cannot read ") && msg.contains("none.toml"),
            "{msg}"
        );
        let msg = read_params(dir.path()).unwrap_err().to_string();
        assert!(msg.contains("folder"), "{msg}");
        let path = dir.path().join("bin.toml");
        fs::write(&path, [0xff, 0xfe, b'a']).unwrap();
        let msg = read_params(&path).unwrap_err().to_string();
        assert!(msg.contains("not UTF-8"), "{msg}");
    }

    #[test]
    fn hints_use_edit_distance() {
        assert_eq!(edit_distance("alpah", "alpha"), 2);
        assert_eq!(edit_distance("c3", "c2"), 1);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("radius", "radius_mm"), 3);
    }
}
