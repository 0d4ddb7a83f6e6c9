use thiserror::Error;

/// Why an anatomy operation was refused.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum AnatomyError {
    /// The volume has fewer than two samples along some axis, so it has no cells to march.
    #[error(
        "volume of {0:?} samples has no cells: marching cubes needs at least 2 along each axis"
    )]
    TooSmall([usize; 3]),
    /// The iso level is NaN or infinite.
    #[error("iso level must be a finite number, got {0}")]
    BadLevel(f64),
    /// The iso level lies outside the range of the data, so there is no surface.
    #[error("iso level {level} is outside the data range [{min}, {max}]")]
    LevelOutsideData {
        /// The level asked for.
        level: f64,
        /// Smallest sample (NaN ignored).
        min: f64,
        /// Largest sample (NaN ignored).
        max: f64,
    },
    /// Every sample is NaN.
    #[error("every sample of the volume is NaN")]
    AllNaN,
    /// The resulting mesh could not be built (e.g. more vertices than `u32` indices reach).
    #[error("could not build the mesh: {0}")]
    Mesh(#[from] clem_geom::GeomError),
    /// A volume could not be built on the grid asked for (a zero or non-finite spacing or
    /// size, or samples that do not fill it).
    #[error("{0}")]
    Volume(#[from] clem_geom::VolumeError),
    /// An option is out of its documented range (the message names it and its range).
    #[error("{0}")]
    BadOption(String),
}
