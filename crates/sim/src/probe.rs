use clem_geom::DVec3;
use serde::{Deserialize, Serialize};

/// The image plane (as `clem ultrasound --plane` names them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ProbePlane {
    /// Across the vein at its point nearest the probe (short axis).
    #[default]
    Short,
    /// Along the vein (long axis).
    Long,
    /// Holding the needle's axis (in-plane technique).
    Needle,
}

impl ProbePlane {
    /// `short`, `long` or `needle`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Short => "short",
            Self::Long => "long",
            Self::Needle => "needle",
        }
    }

    /// The plane a name gives (`None` for any other text).
    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "short" => Some(Self::Short),
            "long" => Some(Self::Long),
            "needle" => Some(Self::Needle),
            _ => None,
        }
    }
}

/// The probe put on the skin at session time `t_s` (it stays there until the next placement).
///
/// Where the ultrasound probe was, over a session: the placements a script's `probe` steps make
/// or the trainer's probe tool takes, kept in the session log (a `probe` line each) so that a
/// replay shows the images the trainee saw. The image itself is `clem-ultrasound`'s: this is
/// only the pose, in the scene frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbePlacement {
    /// Session time, s.
    pub t_s: f64,
    /// The point the probe sits on (it goes on the skin point nearest it, along the skin's
    /// normal), mm, scene frame.
    pub at_mm: DVec3,
    /// The image plane.
    pub plane: ProbePlane,
    /// How far the probe is pressed into the skin, mm.
    pub press_mm: f64,
    /// The tilt about the probe's long face, rad (0: along the skin's normal).
    pub tilt_rad: f64,
}

/// The placement in force at session time `t_s`: the last of `placements` (in time order) at
/// or before it.
pub fn placement_at(placements: &[ProbePlacement], t_s: f64) -> Option<&ProbePlacement> {
    let i = placements.partition_point(|p| p.t_s <= t_s);
    i.checked_sub(1).map(|i| &placements[i])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_placement_in_force_is_the_last_one_begun() {
        let at = |t_s| ProbePlacement {
            t_s,
            at_mm: DVec3::splat(t_s),
            plane: ProbePlane::Short,
            press_mm: 0.0,
            tilt_rad: 0.0,
        };
        let ps = [at(1.0), at(2.0), at(5.0)];
        assert_eq!(placement_at(&ps, 0.5), None);
        assert_eq!(placement_at(&ps, 1.0).map(|p| p.t_s), Some(1.0));
        assert_eq!(placement_at(&ps, 4.9).map(|p| p.t_s), Some(2.0));
        assert_eq!(placement_at(&ps, 60.0).map(|p| p.t_s), Some(5.0));
        for n in ["short", "long", "needle"] {
            assert_eq!(ProbePlane::parse(n).map(ProbePlane::name), Some(n));
        }
        assert_eq!(ProbePlane::parse("sagittal"), None);
    }
}
