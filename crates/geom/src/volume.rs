//! Regular 3D grids of samples placed in the patient frame (CT volumes, label maps, masks).

use glam::{DMat3, DVec3};
use thiserror::Error;

/// Why a [`Volume`] could not be built.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum VolumeError {
    /// A dimension is zero, or their product overflows `usize`.
    #[error(
        "volume dimensions {0:?} are invalid: each must be at least 1 and their product must fit in memory"
    )]
    BadDims([usize; 3]),
    /// The sample count does not match the dimensions.
    #[error("volume dimensions {dims:?} need {expected} samples, got {got}")]
    DataLength {
        /// The dimensions given.
        dims: [usize; 3],
        /// `nx · ny · nz`.
        expected: usize,
        /// The number of samples given.
        got: usize,
    },
    /// A voxel spacing is not a positive finite length.
    #[error("voxel spacing must be positive and finite in mm, got {0:?}")]
    BadSpacing([f64; 3]),
    /// The origin has a non-finite coordinate.
    #[error("volume origin must be finite, got {0:?}")]
    BadOrigin([f64; 3]),
    /// The direction matrix is not a rotation/reflection (columns not orthonormal within 1e-6).
    #[error(
        "volume direction must have orthonormal columns (within 1e-6), got columns {0:?}, {1:?}, {2:?}"
    )]
    BadDirection([f64; 3], [f64; 3], [f64; 3]),
}

/// A regular grid of samples with its placement in the patient frame (LPS, millimetres).
///
/// Sample `(i, j, k)` is stored at `data[i + nx·(j + ny·k)]` (x fastest). Its centre lies at
/// `origin_mm + direction · (i·sx, j·sy, k·sz)`: `origin_mm` is the centre of voxel `(0, 0, 0)`
/// and the columns of `direction` are the world directions of the `i`, `j` and `k` axes.
///
/// Invariants (checked by the constructors): every dimension is at least 1 and their product
/// equals `data.len()`, spacings are positive and finite, the origin is finite, and the
/// direction has orthonormal columns (within 1e-6; a reflection is allowed).
#[derive(Debug, Clone, PartialEq)]
pub struct Volume<T> {
    dims: [usize; 3],
    spacing_mm: [f64; 3],
    origin_mm: DVec3,
    direction: DMat3,
    data: Vec<T>,
}

/// Checks `dims` and returns their product.
fn checked_len(dims: [usize; 3]) -> Result<usize, VolumeError> {
    if dims.contains(&0) {
        return Err(VolumeError::BadDims(dims));
    }
    dims[0]
        .checked_mul(dims[1])
        .and_then(|n| n.checked_mul(dims[2]))
        .ok_or(VolumeError::BadDims(dims))
}

impl<T> Volume<T> {
    /// Builds a volume with the identity direction (axes along world x, y, z).
    pub fn new(
        dims: [usize; 3],
        spacing_mm: [f64; 3],
        origin_mm: DVec3,
        data: Vec<T>,
    ) -> Result<Self, VolumeError> {
        Self::with_direction(dims, spacing_mm, origin_mm, DMat3::IDENTITY, data)
    }

    /// Builds a volume with an explicit direction matrix (columns: world directions of the
    /// `i`, `j`, `k` axes), checking every invariant listed on [`Volume`].
    pub fn with_direction(
        dims: [usize; 3],
        spacing_mm: [f64; 3],
        origin_mm: DVec3,
        direction: DMat3,
        data: Vec<T>,
    ) -> Result<Self, VolumeError> {
        let expected = checked_len(dims)?;
        if data.len() != expected {
            return Err(VolumeError::DataLength {
                dims,
                expected,
                got: data.len(),
            });
        }
        if !spacing_mm.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(VolumeError::BadSpacing(spacing_mm));
        }
        if !origin_mm.is_finite() {
            return Err(VolumeError::BadOrigin(origin_mm.to_array()));
        }
        let gram = direction.transpose() * direction;
        let off = (gram - DMat3::IDENTITY).to_cols_array();
        if !off.iter().all(|e| e.is_finite() && e.abs() <= 1e-6) {
            return Err(VolumeError::BadDirection(
                direction.x_axis.to_array(),
                direction.y_axis.to_array(),
                direction.z_axis.to_array(),
            ));
        }
        Ok(Self {
            dims,
            spacing_mm,
            origin_mm,
            direction,
            data,
        })
    }

    /// A volume of the same geometry filled with `value`.
    pub fn filled_like<U: Clone>(&self, value: U) -> Volume<U> {
        Volume {
            dims: self.dims,
            spacing_mm: self.spacing_mm,
            origin_mm: self.origin_mm,
            direction: self.direction,
            data: vec![value; self.data.len()],
        }
    }

    /// Samples along `i`, `j`, `k`: `[nx, ny, nz]`.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Distance between sample centres along `i`, `j`, `k`, mm.
    pub fn spacing_mm(&self) -> [f64; 3] {
        self.spacing_mm
    }

    /// World position (patient LPS, mm) of the centre of voxel `(0, 0, 0)`.
    pub fn origin_mm(&self) -> DVec3 {
        self.origin_mm
    }

    /// Columns: world directions of the `i`, `j`, `k` axes.
    pub fn direction(&self) -> DMat3 {
        self.direction
    }

    /// The samples, x fastest.
    pub fn data(&self) -> &[T] {
        &self.data
    }

    /// The samples, mutable (the geometry stays fixed).
    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// Always false: a volume has at least one sample (kept for the `len` convention).
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Flat index of sample `(i, j, k)`, or `None` outside the grid.
    pub fn index(&self, i: usize, j: usize, k: usize) -> Option<usize> {
        let [nx, ny, nz] = self.dims;
        (i < nx && j < ny && k < nz).then(|| i + nx * (j + ny * k))
    }

    /// Sample `(i, j, k)`, or `None` outside the grid.
    pub fn get(&self, i: usize, j: usize, k: usize) -> Option<&T> {
        self.index(i, j, k).map(|n| &self.data[n])
    }

    /// World position (mm) of continuous grid coordinates `(i, j, k)` (voxel centres at whole
    /// numbers; values outside the grid extrapolate).
    pub fn index_to_world(&self, i: f64, j: f64, k: f64) -> DVec3 {
        let [sx, sy, sz] = self.spacing_mm;
        self.origin_mm + self.direction * DVec3::new(i * sx, j * sy, k * sz)
    }

    /// Continuous grid coordinates of a world position (the inverse of
    /// [`Volume::index_to_world`]).
    pub fn world_to_index(&self, p_mm: DVec3) -> DVec3 {
        let [sx, sy, sz] = self.spacing_mm;
        // The direction is orthonormal (constructor invariant), so its inverse is its transpose.
        let local = self.direction.transpose() * (p_mm - self.origin_mm);
        DVec3::new(local.x / sx, local.y / sy, local.z / sz)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    #[test]
    fn layout_is_x_fastest() {
        let v = Volume::new([2, 3, 4], [1.0; 3], DVec3::ZERO, (0..24).collect()).unwrap();
        assert_eq!(v.get(1, 0, 0), Some(&1));
        assert_eq!(v.get(0, 1, 0), Some(&2));
        assert_eq!(v.get(0, 0, 1), Some(&6));
        assert_eq!(v.get(1, 2, 3), Some(&23));
        assert_eq!(v.get(2, 0, 0), None);
        assert_eq!(v.get(0, 3, 0), None);
        assert_eq!(v.get(0, 0, 4), None);
        assert_eq!(v.len(), 24);
    }

    #[test]
    fn rejects_bad_input() {
        let o = DVec3::ZERO;
        assert_eq!(
            Volume::<u8>::new([0, 1, 1], [1.0; 3], o, vec![]),
            Err(VolumeError::BadDims([0, 1, 1]))
        );
        assert!(matches!(
            Volume::new([2, 2, 2], [1.0; 3], o, vec![0u8; 7]),
            Err(VolumeError::DataLength {
                expected: 8,
                got: 7,
                ..
            })
        ));
        assert_eq!(
            Volume::<u8>::new([usize::MAX, 2, 1], [1.0; 3], o, vec![]),
            Err(VolumeError::BadDims([usize::MAX, 2, 1]))
        );
        for s in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                Volume::new([1, 1, 1], [1.0, s, 1.0], o, vec![0u8]),
                Err(VolumeError::BadSpacing(_))
            ));
        }
        assert!(matches!(
            Volume::new(
                [1, 1, 1],
                [1.0; 3],
                DVec3::new(f64::NAN, 0.0, 0.0),
                vec![0u8]
            ),
            Err(VolumeError::BadOrigin(_))
        ));
        let sheared = DMat3::from_cols(DVec3::X, DVec3::new(0.1, 1.0, 0.0), DVec3::Z);
        assert!(matches!(
            Volume::with_direction([1, 1, 1], [1.0; 3], o, sheared, vec![0u8]),
            Err(VolumeError::BadDirection(..))
        ));
        let scaled = DMat3::from_diagonal(DVec3::new(2.0, 1.0, 1.0));
        assert!(matches!(
            Volume::with_direction([1, 1, 1], [1.0; 3], o, scaled, vec![0u8]),
            Err(VolumeError::BadDirection(..))
        ));
    }

    #[test]
    fn world_coordinates_follow_spacing_origin_and_direction() {
        // i along world -y, j along world +x, k along +z (a rotation about z by 90°... mirrored
        // orders are allowed too).
        let dir = DMat3::from_cols(-DVec3::Y, DVec3::X, DVec3::Z);
        let origin = DVec3::new(10.0, 20.0, 30.0);
        let v = Volume::with_direction([4, 5, 6], [0.5, 2.0, 3.0], origin, dir, vec![0u8; 120])
            .unwrap();
        assert_eq!(v.index_to_world(0.0, 0.0, 0.0), origin);
        let p = v.index_to_world(2.0, 1.0, 1.5);
        assert!((p - DVec3::new(12.0, 19.0, 34.5)).length() < 1e-12);
        let back = v.world_to_index(p);
        assert!((back - DVec3::new(2.0, 1.0, 1.5)).length() < 1e-12);
        // A reflection (LPS ↔ RAS flips) is a valid direction too.
        let flip = DMat3::from_diagonal(DVec3::new(-1.0, -1.0, 1.0));
        let w = Volume::with_direction([1, 1, 1], [1.0; 3], DVec3::ZERO, flip, vec![0u8]).unwrap();
        assert_eq!(w.index_to_world(1.0, 2.0, 3.0), DVec3::new(-1.0, -2.0, 3.0));
        assert_eq!(w.filled_like(1.5f32).data(), &[1.5]);
    }
}
