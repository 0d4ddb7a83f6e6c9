use thiserror::Error;

/// Why a mesh or a geometric query was refused.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum GeomError {
    /// A triangle names a vertex that does not exist.
    #[error(
        "triangle {triangle} refers to vertex {vertex}, but the mesh has only {vertices} vertices"
    )]
    IndexOutOfRange {
        /// Index of the offending triangle.
        triangle: usize,
        /// The vertex index it names.
        vertex: u32,
        /// Number of vertices in the mesh.
        vertices: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {vertex} has a non-finite coordinate ({x}, {y}, {z})")]
    NonFinite {
        /// Index of the offending vertex.
        vertex: usize,
        /// Its x coordinate.
        x: f64,
        /// Its y coordinate.
        y: f64,
        /// Its z coordinate.
        z: f64,
    },
    /// The mesh has no triangles.
    #[error("the mesh has no faces")]
    NoFaces,
    /// More vertices than a `u32` index can address.
    #[error("the mesh has {0} vertices; at most 4294967295 can be indexed")]
    TooManyVertices(usize),
    /// A new set of positions does not match the mesh's vertex count.
    #[error("expected {expected} vertex positions, got {got}")]
    VertexCountMismatch {
        /// The mesh's vertex count.
        expected: usize,
        /// The number given.
        got: usize,
    },
    /// A length such as a cell size or a spacing is not a positive finite number.
    #[error("{name} must be a positive finite length in mm, got {value}")]
    BadLength {
        /// What the length is.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// The ray-cast index (parry3d's BVH) could not be built from the mesh.
    #[error("could not index the mesh for ray casts: {0}")]
    RayIndex(String),
}

/// Checks that a point set can be indexed by `u32` and that every coordinate is finite.
pub(crate) fn check_points(points: &[glam::DVec3]) -> Result<(), GeomError> {
    if u32::try_from(points.len()).is_err() {
        return Err(GeomError::TooManyVertices(points.len()));
    }
    match points.iter().enumerate().find(|(_, p)| !p.is_finite()) {
        Some((vertex, p)) => Err(GeomError::NonFinite {
            vertex,
            x: p.x,
            y: p.y,
            z: p.z,
        }),
        None => Ok(()),
    }
}
