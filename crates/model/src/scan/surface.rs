//! A scan made ready for queries: a mesh with its BVH and vertex normals, or a point cloud
//! with its spatial grid.

use super::ScanSurface;
use super::cloud::{CloudSurface, LineHit};
use super::error::{DropReason, ScanError, ScanRole};
use clem_geom::{DVec3, RayCaster, TriMesh};

/// The nearest point of a surface to a query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Located {
    /// The point on the surface, mm.
    pub point: DVec3,
    /// The unit normal there (its side as the surface gives it).
    pub normal: DVec3,
}

/// A scan indexed for line intersections.
#[derive(Debug)]
pub(crate) enum Surface<'a> {
    /// A triangle mesh.
    Mesh {
        /// The mesh.
        mesh: &'a TriMesh,
        /// Its BVH (boxed: it is large beside a cloud).
        caster: Box<RayCaster>,
        /// Its area-weighted vertex normals.
        normals: Vec<DVec3>,
    },
    /// A point cloud (or a mesh without faces).
    Cloud(CloudSurface),
}

impl<'a> Surface<'a> {
    /// Indexes a scan.
    pub fn new(
        scan: &'a ScanSurface,
        role: ScanRole,
        fit_radius_mm: Option<f64>,
    ) -> Result<Self, ScanError> {
        match scan {
            ScanSurface::Mesh(mesh) if mesh.triangle_count() > 0 => Ok(Self::Mesh {
                mesh,
                caster: Box::new(
                    RayCaster::new(mesh)
                        .map_err(|source| ScanError::InvalidScan { scan: role, source })?,
                ),
                normals: mesh.vertex_normals(),
            }),
            ScanSurface::Mesh(mesh) => Ok(Self::Cloud(CloudSurface::new(
                mesh.positions(),
                fit_radius_mm,
                role,
            )?)),
            ScanSurface::Points(points) => {
                Ok(Self::Cloud(CloudSurface::new(points, fit_radius_mm, role)?))
            }
        }
    }

    /// The radius of the local fits of a cloud, mm; `None` for a mesh.
    pub fn fit_radius_mm(&self) -> Option<f64> {
        match self {
            Self::Mesh { .. } => None,
            Self::Cloud(c) => Some(c.fit_radius_mm()),
        }
    }

    /// Where the line through `origin` along the unit `dir` meets the surface nearest to
    /// `origin`, within `|t| ≤ max_mm`.
    pub fn intersect_line(
        &self,
        origin: DVec3,
        dir: DVec3,
        max_mm: f64,
    ) -> Result<LineHit, DropReason> {
        match self {
            Self::Mesh {
                mesh,
                caster,
                normals,
            } => {
                let hit = caster
                    .cast_line(origin, dir, max_mm)
                    .ok_or(DropReason::NoHit)?;
                Ok(LineHit {
                    t_mm: hit.t_mm,
                    point: hit.point,
                    normal: interpolated_normal(mesh, normals, hit.triangle, hit.barycentric),
                })
            }
            Self::Cloud(cloud) => cloud.intersect_line(origin, dir, max_mm),
        }
    }

    /// The surface point nearest to `p` if it is within `limit_mm`.
    pub fn locate(&self, p: DVec3, limit_mm: f64) -> Result<Located, ScanError> {
        let off = |distance_mm| ScanError::ContactOffSurface {
            distance_mm,
            limit_mm,
        };
        match self {
            Self::Mesh {
                mesh,
                caster,
                normals,
            } => {
                let near = caster
                    .nearest_point(p, f64::MAX)
                    .ok_or(off(f64::INFINITY))?;
                if near.distance_mm > limit_mm {
                    return Err(off(near.distance_mm));
                }
                Ok(Located {
                    point: near.point,
                    normal: interpolated_normal(mesh, normals, near.triangle, near.barycentric),
                })
            }
            Self::Cloud(cloud) => match cloud.locate(p, limit_mm) {
                Ok((hit, distance_mm)) if distance_mm <= limit_mm => Ok(Located {
                    point: hit.point,
                    normal: hit.normal,
                }),
                Ok((_, distance_mm)) => Err(off(distance_mm)),
                Err((_, nearest_mm)) if nearest_mm > limit_mm => Err(off(nearest_mm)),
                Err((reason, _)) => Err(ScanError::ContactNotFitted { reason }),
            },
        }
    }
}

/// The vertex normals of a triangle blended by barycentric coordinates (Phong normals), or
/// the face normal where they cancel.
fn interpolated_normal(
    mesh: &TriMesh,
    normals: &[DVec3],
    triangle: u32,
    barycentric: [f64; 3],
) -> DVec3 {
    let t = mesh.triangles()[triangle as usize];
    let blended: DVec3 = (0..3)
        .map(|k| barycentric[k] * normals[t[k] as usize])
        .sum();
    blended.try_normalize().unwrap_or_else(|| {
        let [a, b, c] = t.map(|v| mesh.positions()[v as usize]);
        (b - a).cross(c - a).normalize_or(DVec3::Z)
    })
}
