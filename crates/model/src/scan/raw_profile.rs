//! The measured profile: displacement against rest distance from the contact, before
//! normalisation.

use super::Sampling;
use super::error::DropReason;
use clem_geom::DVec3;

/// One point of a measured profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawSample {
    /// Distance from the contact in the rest shape (Euclidean, as the Deformer uses), mm; in
    /// radial mode the mean over the bin.
    pub r_mm: f64,
    /// Displacement from the rest scan to the pressed scan along the measuring direction, mm,
    /// signed so that it is negative at the contact (see [`ScanProfile::normal`]); in radial
    /// mode the mean over the bin.
    pub displacement_mm: f64,
    /// Measurements averaged into it (1 in line mode).
    pub count: usize,
    /// Standard deviation of those measurements, mm (0 in line mode).
    pub spread_mm: f64,
}

/// A raw radial displacement profile measured from a rest scan and a pressed scan.
///
/// Not normalised: the fitter divides by the displacement at the smallest r.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanProfile {
    /// The profile, by increasing `r_mm`.
    pub samples: Vec<RawSample>,
    /// The rest-scan point nearest to the contact given, mm: r is measured from it.
    pub contact_on_surface_mm: DVec3,
    /// How far the contact given was from the rest scan, mm.
    pub contact_offset_mm: f64,
    /// The rest scan's unit normal at the contact, oriented so that the contact displacement
    /// is negative along it: it points out of the skin, towards the indenter.
    pub normal: DVec3,
    /// How the rest surface was sampled.
    pub sampling: Sampling,
    /// Measurements kept: the samples in line mode, the sum of the bins' counts in radial mode.
    pub used: usize,
    /// Measurements left out, by reason (only reasons that occurred, in [`DropReason::ALL`]
    /// order).
    pub dropped: Vec<(DropReason, usize)>,
    /// The radius of the local surface fits on the rest scan, mm: the one given, or the typical
    /// one when each fit takes its own from the density ([`super::ScanOptions::fit_radius_mm`]);
    /// `None` for a mesh.
    pub rest_fit_radius_mm: Option<f64>,
    /// The same for the pressed scan.
    pub pressed_fit_radius_mm: Option<f64>,
}

impl ScanProfile {
    /// Measurements left out, all reasons together.
    pub fn dropped_total(&self) -> usize {
        self.dropped.iter().map(|(_, n)| n).sum()
    }

    /// Measurements left out for `reason`.
    pub fn dropped_for(&self, reason: DropReason) -> usize {
        self.dropped
            .iter()
            .filter(|(r, _)| *r == reason)
            .map(|(_, n)| n)
            .sum()
    }

    /// The displacement at the smallest r, mm (what the fitter normalises by).
    pub fn contact_displacement_mm(&self) -> Option<f64> {
        self.samples.first().map(|s| s.displacement_mm)
    }

    /// One line for people, e.g. "61 samples used, 3 dropped (2 no hit on the pressed scan,
    /// 1 outlier)".
    pub fn summary(&self) -> String {
        let used = match self.sampling {
            Sampling::Line { .. } => format!("{} samples used", self.used),
            Sampling::Radial => format!(
                "{} measurements used in {} radial bins",
                self.used,
                self.samples.len()
            ),
        };
        let total = self.dropped_total();
        if total == 0 {
            return format!("{used}, none dropped");
        }
        let reasons: Vec<String> = self
            .dropped
            .iter()
            .map(|&(reason, n)| {
                if reason == DropReason::Outlier && n != 1 {
                    format!("{n} outliers")
                } else {
                    format!("{n} {reason}")
                }
            })
            .collect();
        format!("{used}, {total} dropped ({})", reasons.join(", "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_reads_as_a_sentence() {
        let sample = RawSample {
            r_mm: 0.0,
            displacement_mm: -5.0,
            count: 1,
            spread_mm: 0.0,
        };
        let mut p = ScanProfile {
            samples: vec![sample; 61],
            contact_on_surface_mm: DVec3::ZERO,
            contact_offset_mm: 0.0,
            normal: DVec3::Z,
            sampling: Sampling::Line {
                direction: DVec3::X,
            },
            used: 61,
            dropped: vec![(DropReason::NoHit, 2), (DropReason::Outlier, 1)],
            rest_fit_radius_mm: None,
            pressed_fit_radius_mm: None,
        };
        assert_eq!(
            p.summary(),
            "61 samples used, 3 dropped (2 no hit on the pressed scan, 1 outlier)"
        );
        assert_eq!(p.dropped_for(DropReason::NoHit), 2);
        assert_eq!(p.dropped_for(DropReason::TooLarge), 0);
        p.dropped = vec![(DropReason::Outlier, 4)];
        p.sampling = Sampling::Radial;
        p.samples.truncate(31);
        p.used = 2790;
        assert_eq!(
            p.summary(),
            "2790 measurements used in 31 radial bins, 4 dropped (4 outliers)"
        );
        p.dropped.clear();
        assert_eq!(p.contact_displacement_mm(), Some(-5.0));
        assert!(p.summary().ends_with("none dropped"));
    }
}
