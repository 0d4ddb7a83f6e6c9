//! Where the probe sits and which plane it images: the skin point under it, its pose
//! ([`ProbePose`]), and the plane across or along the vein or through the needle
//! ([`UltrasoundScene::place_probe`]).

use crate::UltrasoundError;
use crate::bmode::{NeedleState, UltrasoundScene};
use clem_geom::{DVec3, RayCaster, TriMesh};
use clem_scene::TissueRole;
pub use clem_sim::ProbePlane;

/// How far from the skin a probe or needle point may be given, mm: the probe sits on the
/// skin point nearest it.
pub const MAX_OFF_SKIN_MM: f64 = 10.0;

/// The neighbourhood a vessel's local axis is fitted over (`tube_frame`), mm (chosen:
/// about the diameter of the subclavian vessels, so that the fit sees a short, straight
/// stretch of the tube).
pub const VESSEL_FRAME_RADIUS_MM: f64 = 12.0;

/// The probe's pose at rest on the skin: a point on the skin and an orthonormal frame.
///
/// Image coordinates: lateral `x` along [`Self::lateral`] (image left to right), depth along
/// [`Self::axial`] (downwards in the image), the plane's normal [`Self::elevation`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbePose {
    /// The centre of the face at rest, on (or tangent to) the skin, mm.
    pub origin_mm: DVec3,
    /// Into the body: minus the skin's outward normal at the origin.
    pub axial: DVec3,
    /// Along the face, in the image plane.
    pub lateral: DVec3,
    /// The image plane's normal, `axial × lateral`.
    pub elevation: DVec3,
}

impl ProbePose {
    /// A pose from an origin, an inward axis and a lateral direction (made orthogonal to it).
    pub fn new(origin_mm: DVec3, axial: DVec3, lateral: DVec3) -> Result<Self, UltrasoundError> {
        let axial = axial
            .try_normalize()
            .ok_or_else(|| UltrasoundError::Probe("the probe's axis is zero".to_owned()))?;
        let lateral = (lateral - lateral.dot(axial) * axial)
            .try_normalize()
            .ok_or_else(|| {
                UltrasoundError::Probe(
                    "the image plane's lateral direction is along the beam".to_owned(),
                )
            })?;
        Ok(Self {
            origin_mm,
            axial,
            lateral,
            elevation: axial.cross(lateral),
        })
    }

    /// The point at lateral `x_mm` and depth `z_mm` (from the rest face) in the plane, with an
    /// elevation offset `e_mm`.
    pub fn point(&self, x_mm: f64, z_mm: f64, e_mm: f64) -> DVec3 {
        self.origin_mm + x_mm * self.lateral + z_mm * self.axial + e_mm * self.elevation
    }

    /// `(x, z, e)` of a point in the probe frame, mm.
    pub fn local(&self, p: DVec3) -> DVec3 {
        let d = p - self.origin_mm;
        DVec3::new(
            d.dot(self.lateral),
            d.dot(self.axial),
            d.dot(self.elevation),
        )
    }
}

/// The skin point nearest `point` and its smooth outward normal (vertex normals interpolated).
pub fn skin_point(
    skin: &RayCaster,
    skin_mesh: &TriMesh,
    normals: &[DVec3],
    point: DVec3,
    what: &str,
) -> Result<(DVec3, DVec3), UltrasoundError> {
    let near = skin.nearest_point(point, MAX_OFF_SKIN_MM).ok_or_else(|| {
        let far = skin
            .nearest_point(point, 1e6)
            .map_or("far".to_owned(), |n| format!("{:.1} mm", n.distance_mm));
        UltrasoundError::Probe(format!(
            "{what} ({:.1}, {:.1}, {:.1}) is {far} from the skin: it must be within \
             {MAX_OFF_SKIN_MM} mm of it (the probe sits on the skin)",
            point.x, point.y, point.z
        ))
    })?;
    let tri = skin_mesh.triangles()[near.triangle as usize];
    let n: DVec3 = (0..3)
        .map(|k| near.barycentric[k] * normals[tri[k] as usize])
        .sum();
    let n = n.try_normalize().unwrap_or(near.normal);
    Ok((near.point, n))
}

/// The local axis and centre of a tube-like mesh near `point`: the principal direction of
/// its vertices within `radius_mm` of the mesh point nearest `point` (power iteration on
/// their covariance), and the centroid of the ring of vertices around that point's
/// cross-section (on the axis for a tube).
pub fn tube_frame(
    mesh: &TriMesh,
    caster: &RayCaster,
    point: DVec3,
    radius_mm: f64,
) -> Option<(DVec3, DVec3)> {
    let near = caster.nearest_point(point, 1e6)?;
    let q = near.point;
    let pts: Vec<DVec3> = mesh
        .positions()
        .iter()
        .copied()
        .filter(|p| p.distance_squared(q) <= radius_mm * radius_mm)
        .collect();
    if pts.len() < 8 {
        return None;
    }
    let mean = pts.iter().copied().sum::<DVec3>() / pts.len() as f64;
    let mut cov = [[0.0f64; 3]; 3];
    for p in &pts {
        let d = (*p - mean).to_array();
        for i in 0..3 {
            for j in 0..3 {
                cov[i][j] += d[i] * d[j];
            }
        }
    }
    let mul = |v: DVec3| {
        let a = v.to_array();
        DVec3::new(
            cov[0][0] * a[0] + cov[0][1] * a[1] + cov[0][2] * a[2],
            cov[1][0] * a[0] + cov[1][1] * a[1] + cov[1][2] * a[2],
            cov[2][0] * a[0] + cov[2][1] * a[1] + cov[2][2] * a[2],
        )
    };
    let mut axis = DVec3::new(0.577, 0.578, 0.576);
    for _ in 0..100 {
        axis = mul(axis).try_normalize()?;
    }
    // A ring of the tube around q's cross-section: its centroid is on the axis.
    let ring: Vec<DVec3> = mesh
        .positions()
        .iter()
        .copied()
        .filter(|p| {
            (*p - q).dot(axis).abs() <= 3.0 && p.distance_squared(q) <= 4.0 * radius_mm * radius_mm
        })
        .collect();
    if ring.is_empty() {
        return None;
    }
    let centre = ring.iter().copied().sum::<DVec3>() / ring.len() as f64;
    Some((centre, axis))
}

/// `v`, or `-v`, whichever points to the image's left by the screen conventions: in a plane
/// closer to transverse, image left is the patient's right (lateral towards +x, patient
/// left, in LPS); closer to sagittal, image left is cephalad (lateral towards -z, inferior).
fn towards_left(v: DVec3) -> DVec3 {
    let flip = if v.x.abs() >= v.z.abs() {
        v.x < 0.0
    } else {
        v.z > 0.0
    };
    if flip { -v } else { v }
}

impl UltrasoundScene {
    /// The skin point nearest `point` (within [`MAX_OFF_SKIN_MM`]) and its outward normal;
    /// `what` names the input in the error.
    pub fn on_skin(&self, point: DVec3, what: &str) -> Result<(DVec3, DVec3), UltrasoundError> {
        let skin = &self.tissues[self.skin];
        skin_point(&skin.caster, &skin.mesh, &self.skin_normals, point, what)
    }

    /// The first vessel of `role` and its local frame near `point`: its tissue index, a
    /// point on its axis (mm) and the axis.
    fn vessel_frame(&self, role: TissueRole, point: DVec3) -> Option<(usize, DVec3, DVec3)> {
        self.tissues
            .iter()
            .enumerate()
            .filter(|(_, t)| t.role == role)
            .filter_map(|(i, t)| {
                tube_frame(&t.mesh, &t.caster, point, VESSEL_FRAME_RADIUS_MM)
                    .map(|(c, a)| (i, c, a))
            })
            .min_by(|a, b| a.1.distance(point).total_cmp(&b.1.distance(point)))
    }

    /// The probe on the skin at the point nearest `point`, along the skin's normal, imaging
    /// `plane`: `short` across the vein, `long` along it (image left is the patient's right
    /// in a plane nearer transverse, cephalad in one nearer sagittal), `needle` the plane
    /// holding the needle's axis (the needle advances left to right; the probe slides across
    /// onto that plane).
    pub fn place_probe(
        &self,
        point: DVec3,
        plane: ProbePlane,
        needle: Option<&NeedleState>,
    ) -> Result<ProbePose, UltrasoundError> {
        let (origin, normal) = self.on_skin(point, "the probe point")?;
        let axial = -normal;
        match plane {
            ProbePlane::Short | ProbePlane::Long => self.vein_plane(origin, axial, plane),
            ProbePlane::Needle => {
                let n = needle.ok_or_else(|| {
                    UltrasoundError::Probe("the needle plane needs a needle (--needle)".to_owned())
                })?;
                needle_plane(origin, axial, n)
            }
        }
    }

    /// The probe at `origin` with the beam along `axial` imaging the vein nearest across
    /// (`Short`) or along (`Long`).
    fn vein_plane(
        &self,
        origin: DVec3,
        axial: DVec3,
        plane: ProbePlane,
    ) -> Result<ProbePose, UltrasoundError> {
        let (_, _, axis) = self.vessel_frame(TissueRole::Vein, origin).ok_or_else(|| {
            UltrasoundError::Scene(format!(
                "the {} plane follows the vein, but the scene has no vein tissue",
                plane.name()
            ))
        })?;
        let along = axis - axis.dot(axial) * axial;
        if along.length() < 0.2 {
            return Err(UltrasoundError::Probe(
                "the vein runs along the beam here: no short or long axis plane".to_owned(),
            ));
        }
        let lateral = match plane {
            ProbePlane::Short => axial.cross(along),
            _ => along,
        };
        ProbePose::new(origin, axial, towards_left(lateral))
    }
}

/// The probe at `origin` with the beam along `axial` imaging the plane that holds the needle
/// `n`'s axis (the needle advancing left to right), slid across onto its entry.
fn needle_plane(
    origin: DVec3,
    axial: DVec3,
    n: &NeedleState,
) -> Result<ProbePose, UltrasoundError> {
    let lateral = n.direction - n.direction.dot(axial) * axial;
    if lateral.length() < 0.05 {
        return Err(UltrasoundError::Probe(
            "the needle is along the probe's beam: no plane holds both".to_owned(),
        ));
    }
    let pose = ProbePose::new(origin, axial, lateral)?;
    // Slide the probe across its plane onto the needle's entry.
    let off = (origin - n.entry_mm).dot(pose.elevation);
    ProbePose::new(origin - off * pose.elevation, axial, lateral)
}
