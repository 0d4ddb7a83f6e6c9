//! The needle's tissue model: per tissue role, the force that punctures its boundary, how
//! stiffly the boundary tents before it gives way, the cutting force at the tip and the
//! friction along the shaft.
//!
//! The insertion force is decomposed as in Okamura, Simone & O'Leary, "Force modeling for
//! needle insertion into soft tissue", IEEE Trans. Biomed. Eng. 51(10), 2004: a stiffness
//! phase (the boundary deforms before the puncture), then cutting at the tip plus friction
//! along the inserted length. Jiang et al., "Experimental study of needle–tissue interaction
//! forces", J. Biomech. 47, 2014, find the same three phases (deformation, insertion,
//! extraction) for needles of 0.7–3.2 mm. The values below are representative of an 18 G
//! (1.2 mm) introducer needle and are of the orders these and other studies report; they
//! are configuration, not measurements of this project:
//!
//! | role | puncture, N | boundary stiffness, N/mm | cutting, N | friction, N/mm | notes |
//! |---|---|---|---|---|---|
//! | skin | 1.2 | the skin set's stiffness (`stiffness_n_per_mm`) | 0.4 | 0.010 | skin peak forces of about 0.5–3 N for hypodermic needles (Schneider, Peck & Melvin 1978, UM-HSRI-78-23; Jiang et al. 2014); 1.2 N, the middle of the range, with the 18 G skin stiffness of 0.205 N/mm tents the skin about 6 mm |
//! | fat | 0 (no membrane) | — | 0.15 | 0.004 | fat cuts with little force |
//! | muscle | 0.8 (fascia) | 0.25 | 0.4 | 0.015 | fascia gives a second, smaller peak |
//! | vein | 0.4 | 0.12 | 0.1 | 0.008 | the thin venous wall tents, then gives way with a distinct drop (the peak automatic venipuncture detects) |
//! | artery | 1.0 | 0.35 | 0.2 | 0.010 | a thicker, muscular wall |
//! | lung (pleura) | 0.6 | 0.25 | 0.1 | 0.005 | parietal pleura |
//! | bone | ∞ (never) | 3.0 | — | — | stops the needle |

use clem_scene::TissueRole;

/// How one tissue resists the needle. Units: N, N/mm.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct NeedleTissue {
    /// The axial force at which the needle breaks through this tissue's boundary, N
    /// (0: no membrane; infinite: never, as bone).
    pub puncture_n: f64,
    /// Stiffness of the boundary while it tents before the puncture, N/mm.
    pub boundary_stiffness_n_per_mm: f64,
    /// Cutting force at the tip while it advances through this tissue, N.
    pub cutting_n: f64,
    /// Friction along the shaft per mm of needle inside this tissue, N/mm.
    pub friction_n_per_mm: f64,
}

/// The needle's tissue table: one [`NeedleTissue`] per role, and how friction and cutting are
/// rendered along the axis (see [`crate::needle`]: an elastoplastic contact, stuck until the
/// static limit, sliding at the kinetic one).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct NeedleModel {
    /// Per role, in the order of [`TissueRole::ALL`].
    pub tissues: [NeedleTissue; 7],
    /// Stiffness of the shaft's stuck contact with the tissue before it slides, N/mm (the
    /// presliding spring of Hayward & Armstrong, "A new computational model of friction applied
    /// to haptic rendering", ISER 1999). 0.5 N/mm is half the Geomagic Touch's renderable
    /// stiffness (1.02 N/mm on its stiffest-safe axis, 3D Systems data sheet) and makes the
    /// Touch's position noise (one count, 0.055 mm) a force noise under 0.03 N; a held needle
    /// then gives by friction / 0.5 N/mm (about 1 mm at 0.5 N) before it slides, which is of
    /// the order of the tissue's own give around a held needle.
    pub presliding_stiffness_n_per_mm: f64,
    /// The static (breakaway) friction over the kinetic, ≥ 1. Okamura et al. 2004 model the
    /// shaft friction with a Karnopp model whose stuck band holds up to the static level; 1.2 is
    /// chosen here (no measured ratio for these tissues), enough that a held needle breaks away
    /// with a small, felt step and then slides.
    pub static_friction_ratio: f64,
    /// Damping of the needle's axial motion while inserted, N·s/m (force `b · v / 1000`). With
    /// the presliding spring K = 0.5 N/mm at T = 1 ms, the passivity bound of Colgate & Schenkel
    /// (1997) asks for b > K·T/2 = 0.25 N·s/m; 0.5 N·s/m keeps a factor 2.
    pub axial_damping_n_s_per_m: f64,
    /// Over this last stretch before the cutting front, mm, the cutting force fades in with the
    /// tip's depth, so that a tip held at the front (with a device's position noise of
    /// hundredths of a mm) is not switched between cutting and not.
    pub cutting_band_mm: f64,
    /// Skin thickness, mm: inside the body, the first this many mm below the skin surface are
    /// skin; deeper tissue that no tissue mesh claims is treated as muscle.
    pub skin_thickness_mm: f64,
    /// While the tip is shallower than this, mm, the needle may be re-aimed (a redirection).
    pub redirect_depth_mm: f64,
    /// A change of direction larger than this, degrees, counts as a redirection.
    pub redirect_angle_deg: f64,
}

impl Default for NeedleModel {
    fn default() -> Self {
        let t =
            |puncture_n, boundary_stiffness_n_per_mm, cutting_n, friction_n_per_mm| NeedleTissue {
                puncture_n,
                boundary_stiffness_n_per_mm,
                cutting_n,
                friction_n_per_mm,
            };
        Self {
            tissues: [
                // Skin: its boundary stiffness is replaced by the skin model's (see Session).
                t(1.2, 0.3, 0.4, 0.010),
                t(0.0, 0.0, 0.15, 0.004),
                t(0.8, 0.25, 0.4, 0.015),
                t(f64::INFINITY, 3.0, 0.0, 0.0),
                t(0.4, 0.12, 0.1, 0.008),
                t(1.0, 0.35, 0.2, 0.010),
                t(0.6, 0.25, 0.1, 0.005),
            ],
            presliding_stiffness_n_per_mm: 0.5,
            static_friction_ratio: 1.2,
            axial_damping_n_s_per_m: 0.5,
            cutting_band_mm: 0.5,
            skin_thickness_mm: 2.0,
            redirect_depth_mm: 4.0,
            redirect_angle_deg: 5.0,
        }
    }
}

impl NeedleModel {
    /// The parameters of `role`.
    pub fn tissue(&self, role: TissueRole) -> &NeedleTissue {
        &self.tissues[role_index(role)]
    }
}

/// The index of `role` in [`TissueRole::ALL`].
pub fn role_index(role: TissueRole) -> usize {
    match role {
        TissueRole::Skin => 0,
        TissueRole::Fat => 1,
        TissueRole::Muscle => 2,
        TissueRole::Bone => 3,
        TissueRole::Vein => 4,
        TissueRole::Artery => 5,
        TissueRole::Lung => 6,
    }
}

/// Which tissue claims a point inside several: vessels' lumens first, then bone, lung,
/// muscle, fat, and the skin (the whole body) last.
pub fn priority(role: TissueRole) -> u8 {
    match role {
        TissueRole::Vein | TissueRole::Artery => 6,
        TissueRole::Bone => 5,
        TissueRole::Lung => 4,
        TissueRole::Muscle => 3,
        TissueRole::Fat => 2,
        TissueRole::Skin => 1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_follows_role_order() {
        let m = NeedleModel::default();
        for (i, role) in TissueRole::ALL.into_iter().enumerate() {
            assert_eq!(role_index(role), i);
        }
        assert!(m.tissue(TissueRole::Bone).puncture_n.is_infinite());
        assert!(m.tissue(TissueRole::Vein).puncture_n < m.tissue(TissueRole::Artery).puncture_n);
        assert_eq!(m.tissue(TissueRole::Fat).puncture_n, 0.0);
    }
}
