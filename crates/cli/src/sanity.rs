//! Sanity checks that catch wrong units and wrong places before they give a silently wrong
//! result: a CT not in Hounsfield units, a mesh in metres, a point given off the surface it
//! belongs to, a dent the data cannot resolve. Each finding is one line naming the input and
//! the likely cause.

use anyhow::{Result, bail};
use clem_geom::{DVec3, RayCaster, TriMesh, Volume};

/// A CT in Hounsfield units has voxels below this, HU: air is -1000 HU by the scale's
/// definition and aerated lung about -900 to -500 HU (e.g. Kalender, *Computed Tomography*,
/// 3rd ed., 2011), and a field of view that shows skin shows air beside it. A volume with no
/// voxel below -500 is therefore not in HU (raw scanner units, an MRI, a rescaled export).
pub const AIR_BELOW_HU: f64 = -500.0;

/// The farthest a point said to lie on a surface (a contact, the insertion site) may be from
/// it, mm. A point picked on a rendering or measured on the skin is within about a voxel or a
/// mesh edge of it (CT voxels and scan meshes are 0.5–3 mm); 5 mm allows for that and still
/// catches a point in another frame or unit, which is tens to hundreds of mm off.
pub const MAX_OFF_SURFACE_MM: f64 = 5.0;

/// A mesh smaller than this across its largest side, in its own units, is not in mm: the
/// smallest skin patch worth deforming is a fingertip's dent, about 10 mm across, while a
/// torso in metres is 0.3–0.6 units (a mesh in inches, 10–25 units for a torso, is caught by
/// [`MAX_OFF_SURFACE_MM`] once a point in mm is given on it).
pub const MIN_MESH_EXTENT_MM: f64 = 3.0;

/// The value range of a volume, and whether it looks like Hounsfield units.
#[derive(Debug, Clone, Copy)]
pub struct CtValues {
    /// The smallest finite voxel value.
    pub min: f64,
    /// The largest finite voxel value.
    pub max: f64,
}

impl CtValues {
    /// The range of `volume`'s finite values.
    pub fn of(volume: &Volume<f32>) -> Self {
        let (min, max) = volume
            .data()
            .iter()
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(f64::from(v)), hi.max(f64::from(v)))
            });
        Self { min, max }
    }

    /// Whether the values can be HU (some voxel below [`AIR_BELOW_HU`]).
    pub fn looks_like_hu(&self) -> bool {
        self.min < AIR_BELOW_HU
    }

    /// The one-line finding for a volume not in HU, naming `label`.
    pub fn not_hu(&self, label: &str) -> String {
        format!(
            "{label}: values {:.0}..{:.0}, none below {AIR_BELOW_HU:.0} (air is about -1000 HU): \
             is this a CT in Hounsfield units?",
            self.min, self.max
        )
    }
}

/// A warning when `mesh` (given as `label`) is too small to be in mm.
pub fn mesh_units(mesh: &TriMesh, label: &str) -> Option<String> {
    let (lo, hi) = mesh.bounds()?;
    let extent = (hi - lo).max_element();
    (extent < MIN_MESH_EXTENT_MM).then(|| {
        format!(
            "warning: {label} is {extent:.3} units across; clem reads mm: is it in metres \
             (scale it by 1000)?"
        )
    })
}

/// Refuses `point` (given as `what`, e.g. `--contact -60,5,-30`) when it is farther than
/// [`MAX_OFF_SURFACE_MM`] from `surface` (named `surface_label`); returns the distance.
pub fn on_surface(
    caster: &RayCaster,
    point: DVec3,
    what: &str,
    surface_label: &str,
) -> Result<f64> {
    let reach = 1e6;
    let Some(near) = caster.nearest_point(point, reach) else {
        bail!("{what}: {surface_label} has no surface to measure against");
    };
    let d = near.point.distance(point);
    if d > MAX_OFF_SURFACE_MM {
        bail!(
            "{what} is {d:.1} mm from {surface_label} (nearest point {:.1},{:.1},{:.1}); it must \
             lie on the surface (within {MAX_OFF_SURFACE_MM} mm): is it in another frame or unit?",
            near.point.x,
            near.point.y,
            near.point.z
        );
    }
    Ok(d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hu_ranges() {
        let hu = CtValues {
            min: -1024.0,
            max: 1500.0,
        };
        assert!(hu.looks_like_hu());
        let raw = CtValues {
            min: 1.0,
            max: 3000.0,
        };
        assert!(!raw.looks_like_hu());
        assert!(raw.not_hu("head.nii").contains("values 1..3000"));
    }

    #[test]
    fn a_mesh_in_metres_is_named() {
        let metres = TriMesh::planar_grid(3, 3, 0.2).unwrap();
        assert!(mesh_units(&metres, "m.obj").unwrap().contains("metres"));
        let mm = TriMesh::planar_grid(3, 3, 2.0).unwrap();
        assert!(mesh_units(&mm, "mm.obj").is_none());
    }

    #[test]
    fn points_off_the_surface_are_refused() {
        let mesh = TriMesh::planar_grid(11, 11, 1.0).unwrap();
        let caster = RayCaster::new(&mesh).unwrap();
        let d = on_surface(&caster, DVec3::new(5.0, 5.0, 2.0), "--contact", "m").unwrap();
        assert!((d - 2.0).abs() < 1e-9);
        let e = on_surface(&caster, DVec3::new(5.0, 5.0, 1000.0), "--contact", "m.obj")
            .unwrap_err()
            .to_string();
        assert!(e.contains("1000.0 mm from m.obj"), "{e}");
    }
}
