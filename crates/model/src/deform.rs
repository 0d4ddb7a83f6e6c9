//! Applying a profile to a mesh (eq. 17), touching only the vertices in range.

use crate::profile::Profile;
use clem_geom::{DVec3, GeomError, SpatialGrid};
use std::sync::Arc;

/// Spatial grid cells per profile radius.
const CELLS_PER_RADIUS: f64 = 3.0;

/// One contact between a tool and the surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// `x0`: the rest position of the touched surface point, mm.
    pub rest_point_mm: DVec3,
    /// `x_tool`: where the tool tip is now, mm.
    pub tool_tip_mm: DVec3,
}

impl Contact {
    /// The tool's displacement from the touched point, `x_tool − x0`, mm.
    pub fn displacement_mm(&self) -> DVec3 {
        self.tool_tip_mm - self.rest_point_mm
    }
}

/// Vertices evaluated together by [`deform_slice`]: enough for the loops over them to
/// vectorise, few enough for the scratch arrays to live on the stack.
const CHUNK: usize = 128;

/// Eq. 17 for several contacts: `x' = x + Σ_c w(|x − x0_c|) (x_tool_c − x0_c)`, the sum
/// taken in the order of `contacts`, with `w = 0` beyond R, for the positions `rest`, written to
/// `out` (same length).
///
/// Superposition is what the LEM itself does without incompressibility (its equations are
/// linear), so a needle and a palpating finger pressing at once simply add their dents.
///
/// The indexed [`Deformer`] and [`deformed_position`] evaluate eq. 17 through here, chunk by
/// chunk (distances, then weights, then offsets, so that each loop vectorises).
fn deform_slice<P: Profile>(rest: &[DVec3], profile: &P, contacts: &[Contact], out: &mut [DVec3]) {
    let mut r = [0.0; CHUNK];
    let mut w = [0.0; CHUNK];
    let mut offset = [DVec3::ZERO; CHUNK];
    for (xs, os) in rest.chunks(CHUNK).zip(out.chunks_mut(CHUNK)) {
        let n = xs.len();
        offset[..n].fill(DVec3::ZERO);
        for c in contacts {
            let (x0, d) = (c.rest_point_mm, c.displacement_mm());
            for (r, x) in r.iter_mut().zip(xs) {
                *r = x.distance(x0);
            }
            profile.weights(&r[..n], &mut w[..n]);
            for (o, &w) in offset.iter_mut().zip(&w[..n]) {
                *o += w * d;
            }
        }
        for ((o, &x), &off) in os.iter_mut().zip(xs).zip(&offset) {
            *o = x + off;
        }
    }
}

/// Eq. 17 for one vertex (see `deform_slice` (private) for the definition).
pub fn deformed_position<P: Profile>(rest: DVec3, profile: &P, contacts: &[Contact]) -> DVec3 {
    let mut out = [DVec3::ZERO];
    deform_slice(&[rest], profile, contacts, &mut out);
    out[0]
}

/// The reference: eq. 17 evaluated for every vertex of the mesh.
pub fn deform_brute_force<P: Profile>(
    rest: &[DVec3],
    profile: &P,
    contacts: &[Contact],
) -> Vec<DVec3> {
    let mut out = vec![DVec3::ZERO; rest.len()];
    deform_brute_force_into(rest, profile, contacts, &mut out);
    out
}

/// [`deform_brute_force`] into a caller's buffer (`out.len()` positions are written).
///
/// This is the obvious per-frame alternative to [`Deformer`] and its speed baseline: one pass
/// over every vertex, each tested against R before its weight is evaluated. It computes the
/// same expression as `deform_slice` vertex by vertex, so the results are equal (they can
/// differ only in the sign of a zero offset).
pub fn deform_brute_force_into<P: Profile>(
    rest: &[DVec3],
    profile: &P,
    contacts: &[Contact],
    out: &mut [DVec3],
) {
    let radius = profile.radius_mm();
    for (o, &x) in out.iter_mut().zip(rest) {
        let mut offset = DVec3::ZERO;
        for c in contacts {
            let r = x.distance(c.rest_point_mm);
            if r <= radius {
                offset += profile.weight(r) * c.displacement_mm();
            }
        }
        *o = x + offset;
    }
}

/// Deforms a surface by eq. 17 at a cost that depends on the number of vertices within R of
/// the contacts, not on the size of the mesh.
///
/// Built once from the rest shape (a spatial grid with cells of side R). Each
/// [`Deformer::apply`] moves the vertices in range, puts back at rest the ones the previous call
/// had moved that are now out of range, and returns the list of vertices whose position
/// changed, so a renderer uploads only those.
#[derive(Debug, Clone)]
pub struct Deformer<P: Profile> {
    profile: P,
    index: SpatialGrid,
    current: Vec<DVec3>,
    /// Vertices the last call may have left away from rest (everything it found in range).
    displaced: Vec<u32>,
    changed: Vec<u32>,
    in_range: Vec<u32>,
    /// Scratch: rest and new positions of the changed vertices.
    gathered: Vec<DVec3>,
    moved: Vec<DVec3>,
}

impl<P: Profile> Deformer<P> {
    /// Indexes the rest positions (mm) for the profile's radius. A slice is copied; an `Arc`
    /// (a mesh's [`TriMesh::shared_positions`](clem_geom::TriMesh::shared_positions)) is
    /// shared, so the rest shape is the mesh's own array.
    pub fn new(rest: impl Into<Arc<[DVec3]>>, profile: P) -> Result<Self, GeomError> {
        // Cells of R/3: the cells a query visits overhang its sphere by little, and there are
        // still few of them to look up.
        let cell = profile.radius_mm() / CELLS_PER_RADIUS;
        let index = SpatialGrid::new(rest, cell)?;
        let current = index.points().to_vec();
        Ok(Self {
            profile,
            index,
            current,
            displaced: Vec::new(),
            changed: Vec::new(),
            in_range: Vec::new(),
            gathered: Vec::new(),
            moved: Vec::new(),
        })
    }

    /// The profile in use.
    pub fn profile(&self) -> &P {
        &self.profile
    }

    /// Replaces the profile (e.g. new parameters from the trainer's panel). The spatial grid is
    /// rebuilt when the radius changes. The current shape is left as it is until the next
    /// [`Deformer::apply`].
    pub fn set_profile(&mut self, profile: P) -> Result<(), GeomError> {
        if profile.radius_mm() != self.profile.radius_mm() {
            self.index = SpatialGrid::new(
                Arc::clone(self.index.points()),
                profile.radius_mm() / CELLS_PER_RADIUS,
            )?;
        }
        self.profile = profile;
        Ok(())
    }

    /// Rest positions, mm.
    pub fn rest(&self) -> &[DVec3] {
        self.index.points()
    }

    /// Current (deformed) positions, mm.
    pub fn positions(&self) -> &[DVec3] {
        &self.current
    }

    /// Deforms for one contact; see [`Deformer::apply_many`].
    pub fn apply(&mut self, rest_point_mm: DVec3, tool_tip_mm: DVec3) -> &[u32] {
        self.apply_many(&[Contact {
            rest_point_mm,
            tool_tip_mm,
        }])
    }

    /// Puts every vertex back at rest; returns the vertices that moved.
    pub fn release(&mut self) -> &[u32] {
        self.apply_many(&[])
    }

    /// Deforms for several simultaneous contacts (superposed, see `deform_slice`) and
    /// returns the vertices whose position may have changed since the last call: those in range
    /// of a contact now, then those that were displaced before and are now out of range. No
    /// repeats, in no particular order.
    ///
    /// Which vertices are in range is decided by one predicate ([`SpatialGrid::reaches`] with a
    /// radius a hair wider than R, so the set is a superset of what eq. 17 moves), used both for
    /// the grid query and for deciding which previously displaced vertices go back to rest.
    pub fn apply_many(&mut self, contacts: &[Contact]) -> &[u32] {
        let reach = self.profile.radius_mm() * (1.0 + 1e-12);
        let in_reach = |p: DVec3| {
            contacts
                .iter()
                .any(|c| SpatialGrid::reaches(c.rest_point_mm, reach, p))
        };
        // The new in-range set with its rest positions. A vertex near several contacts is
        // taken from the first of them only.
        self.in_range.clear();
        self.gathered.clear();
        for (k, c) in contacts.iter().enumerate() {
            let start = self.in_range.len();
            self.index.within_points(
                c.rest_point_mm,
                reach,
                &mut self.in_range,
                &mut self.gathered,
            );
            if k > 0 {
                // Drop what an earlier contact already found.
                let earlier = &contacts[..k];
                let mut keep = start;
                for j in start..self.in_range.len() {
                    let p = self.gathered[j];
                    if !earlier
                        .iter()
                        .any(|e| SpatialGrid::reaches(e.rest_point_mm, reach, p))
                    {
                        self.in_range[keep] = self.in_range[j];
                        self.gathered[keep] = p;
                        keep += 1;
                    }
                }
                self.in_range.truncate(keep);
                self.gathered.truncate(keep);
            }
        }
        self.moved.resize(self.gathered.len(), DVec3::ZERO);
        deform_slice(&self.gathered, &self.profile, contacts, &mut self.moved);
        for (&v, &y) in self.in_range.iter().zip(&self.moved) {
            self.current[v as usize] = y;
        }
        // Report the new set, then put back at rest what the last call moved and this one
        // does not reach.
        self.changed.clear();
        self.changed.extend_from_slice(&self.in_range);
        let rest = self.index.points();
        for &v in &self.displaced {
            let p = rest[v as usize];
            if !in_reach(p) {
                self.current[v as usize] = p;
                self.changed.push(v);
            }
        }
        std::mem::swap(&mut self.displaced, &mut self.in_range);
        &self.changed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile::{ClemProfile, ContinuumProfile};
    use clem_geom::TriMesh;

    fn assert_same(a: &[DVec3], b: &[DVec3]) {
        assert_eq!(a.len(), b.len());
        for (i, (p, q)) in a.iter().zip(b).enumerate() {
            assert!(p.to_array() == q.to_array(), "vertex {i}: {p} vs {q}");
        }
    }

    #[test]
    fn matches_brute_force_over_a_moving_sequence() {
        let mesh = TriMesh::planar_grid(161, 121, 0.5).unwrap();
        let rest = mesh.positions();
        let profile = ClemProfile::new(0.0008, 0.25, 0.0, 15.0).unwrap();
        let mut d = Deformer::new(rest, profile).unwrap();
        let mut previous = rest.to_vec();
        for step in 0..40 {
            let x0 = DVec3::new(5.0 + 1.7 * step as f64, 10.0 + 0.9 * step as f64, 0.0);
            let tool = x0 + DVec3::new(0.3, -0.2, -2.0 - 0.1 * step as f64);
            let changed: std::collections::HashSet<u32> =
                d.apply(x0, tool).iter().copied().collect();
            let want = deform_brute_force(
                rest,
                &profile,
                &[Contact {
                    rest_point_mm: x0,
                    tool_tip_mm: tool,
                }],
            );
            assert_same(d.positions(), &want);
            // Every vertex that moved is reported.
            for (v, (p, q)) in previous.iter().zip(&want).enumerate() {
                if p != q {
                    assert!(changed.contains(&(v as u32)), "vertex {v} unreported");
                }
            }
            previous = want;
        }
        d.release();
        assert_same(d.positions(), rest);
    }

    #[test]
    fn two_contacts_superpose() {
        let mesh = TriMesh::planar_grid(101, 101, 0.5).unwrap();
        let rest = mesh.positions();
        let profile = ContinuumProfile::new(3.0, 0.2, 15.0).unwrap();
        let mut d = Deformer::new(rest, profile).unwrap();
        let contacts = [
            Contact {
                rest_point_mm: DVec3::new(20.0, 20.0, 0.0),
                tool_tip_mm: DVec3::new(20.0, 20.0, -3.0),
            },
            Contact {
                rest_point_mm: DVec3::new(30.0, 25.0, 0.0),
                tool_tip_mm: DVec3::new(30.5, 25.0, -1.0),
            },
        ];
        d.apply_many(&contacts);
        assert_same(
            d.positions(),
            &deform_brute_force(rest, &profile, &contacts),
        );
        // Where both reach, the offsets add.
        let v = 50 * 101 + 50; // (25, 25)
        let r0 = rest[v].distance(contacts[0].rest_point_mm);
        let r1 = rest[v].distance(contacts[1].rest_point_mm);
        let want = -3.0 * profile.weight(r0) - profile.weight(r1);
        assert!((d.positions()[v].z - want).abs() < 1e-15);
    }
}
