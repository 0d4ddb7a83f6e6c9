use serde::{Deserialize, Serialize};

/// How a session ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The vein's lumen was reached with no complication.
    Success,
    /// The subclavian artery was punctured.
    ArterialPuncture,
    /// The pleura was punctured (pneumothorax).
    Pneumothorax,
    /// Neither vein nor complication.
    #[default]
    NoTarget,
    /// Stopped by the user or the safety layer.
    Aborted,
}

impl Outcome {
    /// The snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::ArterialPuncture => "arterial_puncture",
            Outcome::Pneumothorax => "pneumothorax",
            Outcome::NoTarget => "no_target",
            Outcome::Aborted => "aborted",
        }
    }
}

/// How far from the artery or the pleura a needle tip's approach is measured, mm (chosen:
/// beyond it an approach is no near miss; the generated patients' vein-to-pleura distance is
/// 6 ± 2 mm, docs/patients).
pub const NEAR_MISS_RANGE_MM: f64 = 30.0;

/// The session's numbers. `Copy`, so the servo thread can publish it every tick.
///
/// What a clinical teacher reads after a session: the outcome, complications, attempts,
/// redirections, time to flashback, depth, angles, and a score.
///
/// **Outcome.** `arterial_puncture` or `pneumothorax` if either happened (the first one),
/// otherwise `success` once the vein's lumen is reached (flashback), otherwise `aborted` when
/// the run was stopped by the safety layer or the user, otherwise `no_target`.
///
/// **Score** (0–100), written down so teachers can argue with it: 0 for any outcome other than
/// `success`; for a success, 100 minus 15 per extra skin puncture (attempts beyond the first),
/// minus 5 per redirection, minus 10 when the insertion angle to the skin exceeds 45° (a steep
/// needle heads for the pleura), minus 10 when the needle points more than 30° away from the
/// sternal notch (the landmark the infraclavicular approach aims at), never below 0.
///
/// Where the rules come from: the landmark infraclavicular technique enters 1–2 cm below the
/// clavicle at the junction of its medial and middle thirds and aims the needle at the
/// suprasternal notch, kept flat against the chest wall (Braner et al., "Central venous
/// catheterization — subclavian vein", N Engl J Med 2007;357:e26); complications and failures
/// rise with the number of needle passes (Mansfield et al., N Engl J Med 1994;331:1735–8),
/// hence the deductions per attempt and redirection. The weights (15, 5, 10) and the angle
/// limits (45°, 30°) are chosen, not published: the technique names a direction, not a
/// tolerance. The notch angle is the needle's heading along the skin: the needle and the
/// direction to the notch, both projected onto the skin's tangent plane at the entry. Aiming
/// at the notch is a direction on the chest; the needle must also descend to the vein, which
/// the angle to the skin measures, so the 3D angle between them would penalise every needle
/// that reaches a vein (the generated patients' textbook lines lie within 42° of the skin and
/// 20° of the notch, `clem_anatomy::patient`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Metrics {
    /// Skin punctures.
    pub attempts: u32,
    /// Re-aimings of an inserted needle.
    pub redirections: u32,
    /// Session time of the first skin contact, s.
    pub first_contact_s: Option<f64>,
    /// Session time of the flashback (the vein's lumen reached), s.
    pub flashback_s: Option<f64>,
    /// Deepest tip depth past the skin, mm.
    pub max_depth_mm: f64,
    /// Angle between the needle and the skin surface at the last puncture, degrees (90:
    /// perpendicular).
    pub angle_to_skin_deg: Option<f64>,
    /// The needle's heading off the sternal notch along the skin, degrees: the angle between
    /// the needle and the direction from the entry to the notch, both projected onto the skin's
    /// tangent plane at the entry.
    pub angle_to_notch_deg: Option<f64>,
    /// Whether the artery was punctured.
    pub arterial_puncture: bool,
    /// Whether the pleura was punctured.
    pub pneumothorax: bool,
    /// Which complication came first (`Outcome::ArterialPuncture` or `Pneumothorax`).
    pub first_complication: Option<Outcome>,
    /// Bone contacts.
    pub bone_contacts: u32,
    /// Whether the session was stopped by the safety layer or the user.
    pub aborted: bool,
    /// Session time, s.
    pub time_s: f64,
    /// The closest the inserted needle's tip came to the artery's wall, mm (0 once punctured;
    /// `None`: never within [`NEAR_MISS_RANGE_MM`]): a near miss.
    pub closest_artery_mm: Option<f64>,
    /// The closest the inserted needle's tip came to the pleura, mm, as `closest_artery_mm`.
    pub closest_pleura_mm: Option<f64>,
}

impl Metrics {
    /// The outcome (see [`Metrics`]).
    pub fn outcome(&self) -> Outcome {
        if let Some(first) = self.first_complication {
            first
        } else if self.flashback_s.is_some() {
            Outcome::Success
        } else if self.aborted {
            Outcome::Aborted
        } else {
            Outcome::NoTarget
        }
    }

    /// Whether a target or a complication has been reached (a scripted step stops there).
    pub fn finished(&self) -> bool {
        self.flashback_s.is_some() || self.first_complication.is_some()
    }

    /// The complications, by name, in the order they happened.
    pub fn complications(&self) -> Vec<&'static str> {
        let mut out = Vec::new();
        let (a, p) = (
            Outcome::ArterialPuncture.name(),
            Outcome::Pneumothorax.name(),
        );
        match self.first_complication {
            Some(Outcome::Pneumothorax) => {
                out.push(p);
                if self.arterial_puncture {
                    out.push(a);
                }
            }
            Some(_) => {
                out.push(a);
                if self.pneumothorax {
                    out.push(p);
                }
            }
            None => {}
        }
        out
    }

    /// Time from the first skin contact to the flashback, s.
    pub fn time_to_flashback_s(&self) -> Option<f64> {
        Some(self.flashback_s? - self.first_contact_s.unwrap_or(0.0))
    }

    /// The score (see [`Metrics`]).
    pub fn score(&self) -> f64 {
        if self.outcome() != Outcome::Success {
            return 0.0;
        }
        let mut score = 100.0;
        score -= 15.0 * f64::from(self.attempts.saturating_sub(1));
        score -= 5.0 * f64::from(self.redirections);
        if self.angle_to_skin_deg.is_some_and(|a| a > 45.0) {
            score -= 10.0;
        }
        if self.angle_to_notch_deg.is_some_and(|a| a > 30.0) {
            score -= 10.0;
        }
        score.max(0.0)
    }

    /// The metrics as JSON (the keys of `clem sim --json` without `servo`).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "outcome": self.outcome().name(),
            "attempts": self.attempts,
            "redirections": self.redirections,
            "complications": self.complications(),
            "max_depth_mm": self.max_depth_mm,
            "time_to_flashback_s": self.time_to_flashback_s(),
            "angle_to_skin_deg": self.angle_to_skin_deg,
            "angle_to_notch_deg": self.angle_to_notch_deg,
            "bone_contacts": self.bone_contacts,
            "time_s": self.time_s,
            "score": self.score(),
            "closest_artery_mm": self.closest_artery_mm,
            "closest_pleura_mm": self.closest_pleura_mm,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outcome_and_score_rules() {
        let mut m = Metrics::default();
        assert_eq!(m.outcome(), Outcome::NoTarget);
        assert_eq!(m.score(), 0.0);
        m.attempts = 2;
        m.redirections = 1;
        m.flashback_s = Some(7.0);
        m.first_contact_s = Some(2.0);
        m.angle_to_skin_deg = Some(20.0);
        m.angle_to_notch_deg = Some(35.0);
        assert_eq!(m.outcome(), Outcome::Success);
        assert_eq!(m.time_to_flashback_s(), Some(5.0));
        assert_eq!(m.score(), 100.0 - 15.0 - 5.0 - 10.0);
        m.first_complication = Some(Outcome::ArterialPuncture);
        m.arterial_puncture = true;
        assert_eq!(m.outcome(), Outcome::ArterialPuncture);
        assert_eq!(m.complications(), vec!["arterial_puncture"]);
        assert_eq!(m.score(), 0.0);
    }
}
