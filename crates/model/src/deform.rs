//! Applying a profile to a mesh (eq. 17), touching only the vertices in range.

use crate::profile::Profile;
use clem_geom::{DVec3, GeomError, SpatialGrid};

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

/// Eq. 17 for one vertex and several contacts: `x' = x + Σ_c w(|x − x0_c|) (x_tool_c − x0_c)`,
/// the sum taken in the order of `contacts`, each term only where `|x − x0_c| ≤ R`.
///
/// Superposition is what the LEM itself does without incompressibility (its equations are
/// linear), so a needle and a palpating finger pressing at once simply add their dents. The
/// indexed [`Deformer`] and [`deform_brute_force`] both evaluate exactly this expression, so
/// they agree to the last bit.
#[inline]
pub fn deformed_position<P: Profile>(rest: DVec3, profile: &P, contacts: &[Contact]) -> DVec3 {
    let radius = profile.radius_mm();
    let mut offset = DVec3::ZERO;
    for c in contacts {
        let r = rest.distance(c.rest_point_mm);
        if r <= radius {
            offset += profile.weight(r) * c.displacement_mm();
        }
    }
    rest + offset
}

/// The reference: eq. 17 evaluated for every vertex of the mesh.
pub fn deform_brute_force<P: Profile>(
    rest: &[DVec3],
    profile: &P,
    contacts: &[Contact],
) -> Vec<DVec3> {
    rest.iter()
        .map(|&x| deformed_position(x, profile, contacts))
        .collect()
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
    /// Vertices the last call left away from rest (or possibly away: everything in range).
    displaced: Vec<u32>,
    /// `stamp[v] == epoch` marks `v` as already collected in this call.
    stamp: Vec<u32>,
    epoch: u32,
    changed: Vec<u32>,
    in_range: Vec<u32>,
}

impl<P: Profile> Deformer<P> {
    /// Indexes the rest positions (mm) for the profile's radius.
    pub fn new(rest: &[DVec3], profile: P) -> Result<Self, GeomError> {
        let cell = profile.radius_mm();
        let index = SpatialGrid::new(rest, cell)?;
        Ok(Self {
            profile,
            index,
            current: rest.to_vec(),
            displaced: Vec::new(),
            stamp: vec![0; rest.len()],
            epoch: 0,
            changed: Vec::new(),
            in_range: Vec::new(),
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
            self.index = SpatialGrid::new(self.index.points(), profile.radius_mm())?;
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

    /// Deforms for several simultaneous contacts (superposed, see [`deformed_position`]) and
    /// returns the vertices whose position may have changed since the last call: those in range
    /// of a contact now and those that were displaced before. Sorted ascending, no repeats.
    pub fn apply_many(&mut self, contacts: &[Contact]) -> &[u32] {
        self.next_epoch();
        self.in_range.clear();
        let radius = self.profile.radius_mm();
        for c in contacts {
            self.index
                .within(c.rest_point_mm, radius, &mut self.in_range);
        }
        let epoch = self.epoch;
        self.changed.clear();
        for &v in self.displaced.iter().chain(self.in_range.iter()) {
            let s = &mut self.stamp[v as usize];
            if *s != epoch {
                *s = epoch;
                self.changed.push(v);
            }
        }
        self.changed.sort_unstable();
        let rest = self.index.points();
        for &v in &self.changed {
            let v = v as usize;
            self.current[v] = deformed_position(rest[v], &self.profile, contacts);
        }
        // The in-range set (deduplicated, from the stamps of this epoch) is what the next
        // call has to consider displaced.
        self.displaced.clear();
        self.next_epoch();
        let epoch = self.epoch;
        for &v in &self.in_range {
            let s = &mut self.stamp[v as usize];
            if *s != epoch {
                *s = epoch;
                self.displaced.push(v);
            }
        }
        &self.changed
    }

    /// The vertices reported by the last call, as one index range covering them all (for a
    /// renderer that uploads one contiguous slice); `None` when nothing changed.
    pub fn changed_range(&self) -> Option<std::ops::Range<usize>> {
        let first = *self.changed.first()? as usize;
        let last = *self.changed.last()? as usize;
        Some(first..last + 1)
    }

    fn next_epoch(&mut self) {
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.stamp.fill(0);
            self.epoch = 1;
        }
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
            let changed = d.apply(x0, tool).to_vec();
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
                    assert!(
                        changed.binary_search(&(v as u32)).is_ok(),
                        "vertex {v} unreported"
                    );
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
