use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a simulation could not be set up or run. Every message is one line.
#[derive(Debug, Error)]
pub enum SimError {
    /// The scene is unusable (e.g. it has no skin).
    #[error(transparent)]
    Scene(#[from] clem_scene::SceneError),
    /// A mesh could not be indexed.
    #[error("{0}")]
    Geometry(#[from] clem_geom::GeomError),
    /// The procedure script is malformed or names what the scene lacks.
    #[error("script: {0}")]
    Script(String),
    /// A configuration value is wrong.
    #[error("{0}")]
    Config(String),
    /// The servo could not start or stopped abnormally.
    #[error("servo: {0}")]
    Servo(#[from] clem_haptics::ServoError),
    /// A file could not be opened, read or written (`what`: what was being done, e.g.
    /// "cannot read the trace"; empty when the path says enough).
    #[error("{}: {source}", named(what, path))]
    File {
        /// What was being done.
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// A file holds something other than what was asked for (not a trace, a malformed line of
    /// a session log); the message names the file, the line, and what is wrong.
    #[error("{0}")]
    BadFile(String),
    /// A row of a force trace that does not parse.
    #[error("{} line {line}: {source}", path.display())]
    TraceLine {
        /// The trace.
        path: PathBuf,
        /// Its line number, from 1.
        line: usize,
        /// What is wrong with the row.
        #[source]
        source: TraceRowError,
    },
    /// Writing the session log failed (the run was stopped).
    #[error("recording to {} failed: {source}", path.display())]
    Recording {
        /// The log.
        path: PathBuf,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
}

/// `what path`, or the path alone when `what` is empty.
fn named(what: &str, path: &Path) -> String {
    if what.is_empty() {
        path.display().to_string()
    } else {
        format!("{what} {}", path.display())
    }
}

/// Why a line of a force trace (CSV, [`crate::TraceRow::parse_csv`]) was refused.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum TraceRowError {
    /// Not the trace's seven columns.
    #[error("expected 7 columns, found {0}")]
    Columns(usize),
    /// A number column holds something else.
    #[error("{column} '{text}' is not a finite number")]
    NotFinite {
        /// The column's name.
        column: &'static str,
        /// What it holds.
        text: String,
    },
    /// The tool column is not `needle`, `finger` or empty.
    #[error("tool '{0}': expected needle, finger or empty")]
    Tool(String),
    /// The tissue column names no tissue role.
    #[error("unknown tissue '{0}'")]
    Tissue(String),
    /// More than the two events a tick can have.
    #[error("more than two events in '{0}'")]
    TooManyEvents(String),
    /// An event name the trace does not know.
    #[error("unknown event '{0}'")]
    Event(String),
}
