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
    /// A log or output file could not be written or read.
    #[error("{0}")]
    Io(String),
    /// Writing the session log failed (the run was stopped).
    #[error("recording to {} failed: {cause}", path.display())]
    Recording {
        /// The log.
        path: std::path::PathBuf,
        /// What the OS said.
        cause: std::io::Error,
    },
}
