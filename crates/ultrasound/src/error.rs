use thiserror::Error;

/// Why an ultrasound frame could not be made. Every message is one line that names the input.
#[derive(Debug, Error)]
pub enum UltrasoundError {
    /// The scene lacks what the request needs (a skin, a vein for the short or long plane).
    #[error("{0}")]
    Scene(String),
    /// A mesh could not be indexed for ray casts.
    #[error("{0}")]
    Geometry(#[from] clem_geom::GeomError),
    /// The needle's layers could not be found.
    #[error("{0}")]
    Sim(#[from] clem_sim::SimError),
    /// The probe cannot be placed as asked (a point off the skin, a needle along the beam).
    #[error("{0}")]
    Probe(String),
    /// An imaging or press parameter is out of range.
    #[error("{0}")]
    Parameter(String),
}
