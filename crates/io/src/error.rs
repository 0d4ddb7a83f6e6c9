//! The one error type of `clem-io`.

use clem_geom::{GeomError, VolumeError};
use clem_scene::SceneError;
use std::error::Error as StdError;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The library error a message was made from, kept as the [`source`](StdError::source) of the
/// [`IoError`] that quotes it.
type Cause = Box<dyn StdError + Send + Sync + 'static>;

/// Why a file could not be read or written.
///
/// Every message is one line that names the file and says what is wrong with it, so it can be
/// shown to a user as it is.
#[derive(Debug, Error)]
pub enum IoError {
    /// The file could not be opened or read (missing, a folder, no permission, a read error).
    /// `source` carries the operating system's reason.
    #[error("cannot read {}: {source}", .path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// The file name's extension names no format this crate reads or writes.
    #[error("{}: unknown file extension; expected {expected}", .path.display())]
    UnknownExtension {
        /// The file.
        path: PathBuf,
        /// The extensions that would have been understood, e.g. `".obj, .ply or .stl"`.
        expected: &'static str,
    },
    /// The file's contents do not follow its format: a bad header, a malformed line, a
    /// truncated file, or a header that declares more data than the file holds.
    #[error("{} is not a valid {format} file: {reason}", .path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The format it was read as, e.g. `"PLY"`.
        format: &'static str,
        /// What is wrong, on one line (the parser's own reason where there is one, quoted
        /// from `source`).
        reason: String,
        /// The parser's or the reader's error, where `reason` quotes one (the NIfTI header
        /// parser's, a DICOM parser's, a CSV or STL reader's, an I/O error reading the data).
        #[source]
        source: Option<Cause>,
    },
    /// The file parsed, but the mesh it holds is not usable: no faces, a non-finite
    /// coordinate, a face naming a vertex that does not exist, or too many vertices.
    #[error("{}: {source}", .path.display())]
    InvalidMesh {
        /// The file.
        path: PathBuf,
        /// What is wrong with the mesh.
        source: GeomError,
    },
    /// A point file holds no points.
    #[error("{} has no points", .path.display())]
    NoPoints {
        /// The file.
        path: PathBuf,
    },
    /// The file could not be written. Nothing was left at `path`: output goes to a temporary
    /// file beside it that is renamed into place only when complete.
    #[error("cannot write {}: {source}", .path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: std::io::Error,
    },
    /// The mesh cannot be stored in the requested format (for example an STL file with no
    /// triangles, which could hold none of the vertices). Nothing was written.
    #[error("cannot write {} as {format}: {reason}", .path.display())]
    Unrepresentable {
        /// The file.
        path: PathBuf,
        /// The format asked for, e.g. `"STL"`.
        format: &'static str,
        /// Why the mesh does not fit the format.
        reason: String,
    },
    /// A parameter file parsed as TOML but does not hold valid parameter sets: a missing,
    /// unknown or misspelt key, an unknown model, a value of the wrong type, a number that is
    /// not finite or out of range, or no sets at all. `reason` names the set and the key.
    #[error("{}: {reason}", .path.display())]
    Params {
        /// The file.
        path: PathBuf,
        /// What is wrong, on one line, e.g. ``"set `needle`: missing key `alpha`"``.
        reason: String,
    },
    /// A parameter set was asked for that the file does not hold, or none was named and the
    /// file holds several. The caller can offer `available` to the user.
    #[error("{}", no_such_set_message(.path, .requested.as_deref(), .available))]
    NoSuchSet {
        /// The file.
        path: PathBuf,
        /// The name asked for; `None` when no name was given and the file holds several sets.
        requested: Option<String>,
        /// The names of the sets the file holds, sorted.
        available: Vec<String>,
    },
    /// A folder holds no DICOM file (files without the DICOM preamble are skipped).
    #[error("{} holds no DICOM files ({skipped} other files skipped)", .path.display())]
    NoDicom {
        /// The folder.
        path: PathBuf,
        /// How many files were not DICOM.
        skipped: usize,
    },
    /// A DICOM series was asked for that the folder does not hold, or none was named and the
    /// folder holds several. The caller can offer `available` (one line per series) to the user.
    #[error("{}", no_such_series_message(.path, .requested.as_deref(), .available))]
    NoSuchSeries {
        /// The folder.
        path: PathBuf,
        /// The SeriesInstanceUID asked for; `None` when none was given and there are several.
        requested: Option<String>,
        /// The series the folder holds, each as `UID ("description", MODALITY, N slices)`.
        available: Vec<String>,
    },
    /// The slices of a DICOM series do not make one volume: different orientations or sizes,
    /// two slices at one position, a single slice, or a missing attribute.
    #[error("{}: {reason}", .path.display())]
    Series {
        /// The folder (or the offending slice file).
        path: PathBuf,
        /// What is wrong, on one line.
        reason: String,
    },
    /// The pixel data is stored in a transfer syntax that this build cannot decode.
    #[error("{}: cannot decode pixel data stored as {syntax}: {reason}", .path.display())]
    UnsupportedTransferSyntax {
        /// The file.
        path: PathBuf,
        /// The transfer syntax, by name and UID.
        syntax: String,
        /// The decoder's reason, on one line (quoted from `source` where there is one).
        reason: String,
        /// The decoder's error; `None` for a syntax no decoder knows, or a decoder that
        /// panicked (its message is `reason`).
        #[source]
        source: Option<Cause>,
    },
    /// A header declares a volume larger than the file can hold or than the reader accepts.
    /// Nothing was allocated for it.
    #[error("{}: {reason}", .path.display())]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// What was declared and what the limit is.
        reason: String,
    },
    /// A scene folder's `scene.toml` is not a valid scene description: malformed TOML, an
    /// unknown role or field, a bad frame, name, mesh path, colour, opacity or landmark.
    #[error("{}: {source}", .path.display())]
    Scene {
        /// The `scene.toml` file.
        path: PathBuf,
        /// What is wrong with it.
        source: SceneError,
    },
    /// The file parsed, but its geometry makes no valid volume (zero spacing, a non-finite
    /// or non-orthonormal orientation).
    #[error("{}: {source}", .path.display())]
    InvalidVolume {
        /// The file.
        path: PathBuf,
        /// What is wrong with the volume.
        source: VolumeError,
    },
}

/// The message of [`IoError::NoSuchSeries`].
fn no_such_series_message(path: &Path, requested: Option<&str>, available: &[String]) -> String {
    let list = available.join("; ");
    match requested {
        Some(uid) => format!(
            "{} has no DICOM series with SeriesInstanceUID {}; its series: {list}",
            path.display(),
            uid.escape_debug()
        ),
        None => format!(
            "{} holds {} DICOM series ({list}); choose one by its SeriesInstanceUID",
            path.display(),
            available.len()
        ),
    }
}

/// The message of [`IoError::NoSuchSet`].
fn no_such_set_message(path: &Path, requested: Option<&str>, available: &[String]) -> String {
    let names = if available.is_empty() {
        "none".to_string()
    } else {
        let quoted: Vec<String> = available
            .iter()
            .map(|n| format!("`{}`", n.escape_debug()))
            .collect();
        quoted.join(", ")
    };
    match requested {
        Some(name) => format!(
            "{} has no parameter set named `{}`; its sets: {names}",
            path.display(),
            name.escape_debug()
        ),
        None if available.is_empty() => format!("{} holds no parameter sets", path.display()),
        None => format!(
            "{} holds {} parameter sets ({names}); name the one to use",
            path.display(),
            available.len()
        ),
    }
}

impl IoError {
    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            Self::Read { path, .. }
            | Self::UnknownExtension { path, .. }
            | Self::Parse { path, .. }
            | Self::InvalidMesh { path, .. }
            | Self::NoPoints { path }
            | Self::Write { path, .. }
            | Self::Unrepresentable { path, .. }
            | Self::Params { path, .. }
            | Self::NoSuchSet { path, .. }
            | Self::NoDicom { path, .. }
            | Self::NoSuchSeries { path, .. }
            | Self::Series { path, .. }
            | Self::UnsupportedTransferSyntax { path, .. }
            | Self::TooLarge { path, .. }
            | Self::Scene { path, .. }
            | Self::InvalidVolume { path, .. } => path,
        }
    }

    pub(crate) fn read(path: &Path, source: std::io::Error) -> Self {
        Self::Read {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn write(path: &Path, source: std::io::Error) -> Self {
        Self::Write {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn invalid_mesh(path: &Path, source: GeomError) -> Self {
        Self::InvalidMesh {
            path: path.to_path_buf(),
            source,
        }
    }

    /// A parameter-file error whose reason is squeezed onto one line of bounded length.
    pub(crate) fn params(path: &Path, reason: impl AsRef<str>) -> Self {
        Self::Params {
            path: path.to_path_buf(),
            reason: one_line(reason.as_ref()),
        }
    }

    /// A series error whose reason is squeezed onto one line of bounded length.
    pub(crate) fn series(path: &Path, reason: impl AsRef<str>) -> Self {
        Self::Series {
            path: path.to_path_buf(),
            reason: one_line(reason.as_ref()),
        }
    }

    /// A parse error whose reason is squeezed onto one line of bounded length.
    pub(crate) fn parse(path: &Path, format: &'static str, reason: impl AsRef<str>) -> Self {
        Self::Parse {
            path: path.to_path_buf(),
            format,
            reason: one_line(reason.as_ref()),
            source: None,
        }
    }

    /// A parse error caused by `source`: the reason is `context` and the messages of `source`
    /// and of the errors under it (`"{context}: {chain}"`, see [`chain`]; the chain alone for
    /// an empty `context`), squeezed onto one line of bounded length; `source` is kept as the
    /// error's source.
    pub(crate) fn parse_from(
        path: &Path,
        format: &'static str,
        context: &str,
        source: impl Into<Cause>,
    ) -> Self {
        let source = source.into();
        Self::Parse {
            path: path.to_path_buf(),
            format,
            reason: with_context(context, &*source),
            source: Some(source),
        }
    }

    /// A transfer syntax whose decoder failed with `source` (the reason is [`chain`]'s).
    pub(crate) fn undecodable(path: &Path, syntax: &str, source: impl Into<Cause>) -> Self {
        let source = source.into();
        Self::UnsupportedTransferSyntax {
            path: path.to_path_buf(),
            syntax: syntax.to_owned(),
            reason: chain(&*source),
            source: Some(source),
        }
    }
}

/// `"{context}: {chain of e}"` (the chain alone for an empty `context`), on one bounded line.
fn with_context(context: &str, e: &(dyn StdError + 'static)) -> String {
    if context.is_empty() {
        chain(e)
    } else {
        one_line(&format!("{context}: {}", chain(e)))
    }
}

/// The messages of `e` and of the errors under it ([`StdError::source`]), joined by `": "`,
/// each left out where the text so far already holds it (a message that quotes its source),
/// squeezed onto one line of bounded length.
pub(crate) fn chain(e: &(dyn StdError + 'static)) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        let s_text = s.to_string();
        if !text.contains(&s_text) {
            text.push_str(": ");
            text.push_str(&s_text);
        }
        source = s.source();
    }
    one_line(&text)
}

/// Longest reason kept in a message; parsers sometimes quote a whole (binary) line.
const MAX_REASON_CHARS: usize = 300;

/// Collapses runs of whitespace (newlines, tabs) to single spaces and cuts the text short.
pub(crate) fn one_line(text: &str) -> String {
    let mut out = String::with_capacity(text.len().min(MAX_REASON_CHARS + 3));
    for (i, word) in text.split_whitespace().enumerate() {
        if i > 0 {
            out.push(' ');
        }
        out.push_str(word);
        if out.chars().count() > MAX_REASON_CHARS {
            out = out.chars().take(MAX_REASON_CHARS).collect();
            out.push_str("...");
            break;
        }
    }
    out
}

/// A number for a message: as written for ordinary magnitudes, in exponent form for huge or
/// tiny ones (`1e300`, not 301 digits).
pub(crate) fn number_text<T>(x: T) -> String
where
    T: Copy + Into<f64> + std::fmt::Display + std::fmt::LowerExp,
{
    let v: f64 = x.into();
    if v == 0.0 || !v.is_finite() || (1e-4..1e9).contains(&v.abs()) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_in_messages_stay_short() {
        assert_eq!(number_text(-1024.0), "-1024");
        assert_eq!(number_text(0.5), "0.5");
        assert_eq!(number_text(f64::NAN), "NaN");
        assert_eq!(number_text(-7.5e240), "-7.5e240");
        assert_eq!(number_text(1e-300), "1e-300");
        assert_eq!(number_text(3e38f32), "3e38");
    }

    #[test]
    fn parse_reasons_are_one_bounded_line() {
        let long = format!("Line 3: bad\n\tString: '{}'\n", "x ".repeat(1000));
        let e = IoError::parse(Path::new("/tmp/a.ply"), "PLY", long);
        let msg = e.to_string();
        assert!(!msg.contains('\n') && !msg.contains('\t'), "{msg}");
        assert!(msg.starts_with("/tmp/a.ply is not a valid PLY file: Line 3: bad String:"));
        assert!(msg.len() < 400, "{}", msg.len());
        assert_eq!(e.path(), Path::new("/tmp/a.ply"));
    }

    #[test]
    fn mesh_errors_name_the_file() {
        let e = IoError::invalid_mesh(Path::new("m.obj"), GeomError::NoFaces);
        assert_eq!(e.to_string(), "m.obj: the mesh has no faces");
    }
}
