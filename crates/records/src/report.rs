//! A trainee's numbers: learning curves, complication rates, the CUSUM of failures and the
//! trend against their first five procedures.
//!
//! **CUSUM for failure** (Bolsin & Colson, "The use of the Cusum technique in the assessment
//! of trainee competence in new procedures", Int J Qual Health Care 2000;12:433–8, after
//! Wald's sequential probability ratio test). With an acceptable failure rate p0, an
//! unacceptable one p1, and the risks α (of calling an acceptable trainee unacceptable) and β
//! (the reverse):
//!
//! ```text
//! P = ln(p1 / p0),  Q = ln((1 − p0) / (1 − p1))
//! s  = Q / (P + Q)                       the step a success subtracts (a failure adds 1 − s)
//! h0 = ln((1 − α) / β) / (P + Q)         lower decision limit: −h0, −2 h0, ... (acceptable)
//! h1 = ln((1 − β) / α) / (P + Q)         upper decision limit: h1 (unacceptable)
//! C_n = C_{n−1} + (x_n − s),  C_0 = 0,  x_n = 1 for a failure, 0 for a success
//! ```
//!
//! The chart is Bolsin & Colson's: the plain cumulative sum, without resetting at zero. A
//! curve that crosses h1 upwards signals a failure rate worse than p1; one that crosses −h0
//! (and each further −h0) downwards signals a rate no worse than p0.
//!
//! Defaults ([`CusumParams::default`]): p0 = 10 %, p1 = 20 %, α = β = 0.10. Chosen: these
//! are the values often used for central venous catheterisation in CUSUM studies of trainees
//! (rates of failed or complicated cannulation around 10 % are commonly taken as acceptable),
//! giving s = 0.1452, h0 = h1 = 2.7095.
//!
//! **Failure** is any outcome other than `success`: a complication (arterial puncture,
//! pneumothorax), no vein reached, or a procedure stopped.

use crate::RecordsError;
use crate::procedure::StoredProcedure;

/// The CUSUM's rates and risks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CusumParams {
    /// Acceptable failure rate p0.
    pub acceptable: f64,
    /// Unacceptable failure rate p1 (> p0).
    pub unacceptable: f64,
    /// Type I risk α.
    pub alpha: f64,
    /// Type II risk β.
    pub beta: f64,
}

impl Default for CusumParams {
    fn default() -> Self {
        Self {
            acceptable: 0.10,
            unacceptable: 0.20,
            alpha: 0.10,
            beta: 0.10,
        }
    }
}

impl CusumParams {
    /// Checks 0 < p0 < p1 < 1 and 0 < α, β < 1/2.
    pub fn validate(&self) -> Result<(), RecordsError> {
        let (p0, p1) = (self.acceptable, self.unacceptable);
        if !(p0 > 0.0 && p0 < p1 && p1 < 1.0) {
            return Err(RecordsError::Invalid(format!(
                "CUSUM rates: need 0 < acceptable ({p0}) < unacceptable ({p1}) < 1"
            )));
        }
        for (name, v) in [("alpha", self.alpha), ("beta", self.beta)] {
            if !(v > 0.0 && v < 0.5) {
                return Err(RecordsError::Invalid(format!(
                    "CUSUM {name} {v}: must be between 0 and 0.5"
                )));
            }
        }
        Ok(())
    }

    /// P = ln(p1 / p0).
    pub fn p(&self) -> f64 {
        (self.unacceptable / self.acceptable).ln()
    }

    /// Q = ln((1 − p0) / (1 − p1)).
    pub fn q(&self) -> f64 {
        ((1.0 - self.acceptable) / (1.0 - self.unacceptable)).ln()
    }

    /// s = Q / (P + Q).
    pub fn s(&self) -> f64 {
        self.q() / (self.p() + self.q())
    }

    /// h0 = ln((1 − α) / β) / (P + Q).
    pub fn h0(&self) -> f64 {
        ((1.0 - self.alpha) / self.beta).ln() / (self.p() + self.q())
    }

    /// h1 = ln((1 − β) / α) / (P + Q).
    pub fn h1(&self) -> f64 {
        ((1.0 - self.beta) / self.alpha).ln() / (self.p() + self.q())
    }

    /// The cumulative sum after each procedure (`true`: a failure).
    pub fn cusum(&self, failures: &[bool]) -> Vec<f64> {
        let s = self.s();
        failures
            .iter()
            .scan(0.0, |c, &failed| {
                *c += f64::from(u8::from(failed)) - s;
                Some(*c)
            })
            .collect()
    }
}

/// Where a CUSUM curve first crossed a decision limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CusumSignal {
    /// Crossed h1 upwards at this procedure (1-based): unacceptable.
    Unacceptable(usize),
    /// Crossed −h0 downwards at this procedure (1-based): acceptable.
    Acceptable(usize),
}

/// A crossing of a decision limit by the CUSUM curve, at a procedure (1-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Crossing {
    /// Rose to h1 or above: unacceptable.
    AboveH1(usize),
    /// Fell back below h1.
    BackBelowH1(usize),
    /// Fell to −k·h0 or below (k = 1, 2, ...): acceptable.
    BelowMinusH0 {
        /// The procedure.
        at: usize,
        /// Which multiple of h0.
        k: u32,
    },
}

/// Every crossing of h1 (both ways) and of each −k·h0 (downwards) along `cusum`, in order.
pub fn crossings(cusum: &[f64], h0: f64, h1: f64) -> Vec<Crossing> {
    let mut out = Vec::new();
    let mut prev = 0.0f64;
    for (i, &c) in cusum.iter().enumerate() {
        let at = i + 1;
        if prev < h1 && c >= h1 {
            out.push(Crossing::AboveH1(at));
        } else if prev >= h1 && c < h1 {
            out.push(Crossing::BackBelowH1(at));
        }
        // −k·h0 for every k with prev > −k·h0 >= c.
        if h0 > 0.0 && c < prev {
            let mut k = 1u32;
            while f64::from(k) * h0 <= -c && k <= 1000 {
                if -f64::from(k) * h0 < prev {
                    out.push(Crossing::BelowMinusH0 { at, k });
                }
                k += 1;
            }
        }
        prev = c;
    }
    out
}

/// Means over a group of procedures.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GroupStats {
    /// How many.
    pub n: usize,
    /// Mean score.
    pub score: f64,
    /// Mean needle passes.
    pub attempts: f64,
    /// Mean time to flashback over those that reached it, s.
    pub time_to_flashback_s: Option<f64>,
    /// Fraction that succeeded.
    pub success_rate: f64,
    /// Fraction with an arterial puncture.
    pub arterial_rate: f64,
    /// Fraction with a pneumothorax.
    pub pneumothorax_rate: f64,
    /// Fraction with any complication.
    pub complication_rate: f64,
}

impl GroupStats {
    /// The means over `group` (all zero for an empty group).
    pub fn of(group: &[StoredProcedure]) -> Self {
        let n = group.len();
        if n == 0 {
            return Self::default();
        }
        let nf = n as f64;
        let frac = |f: &dyn Fn(&StoredProcedure) -> bool| {
            group.iter().filter(|p| f(p)).count() as f64 / nf
        };
        let times: Vec<f64> = group
            .iter()
            .filter_map(|p| p.procedure.time_to_flashback_s)
            .collect();
        Self {
            n,
            score: group.iter().map(|p| p.procedure.score).sum::<f64>() / nf,
            attempts: group
                .iter()
                .map(|p| f64::from(p.procedure.attempts))
                .sum::<f64>()
                / nf,
            time_to_flashback_s: (!times.is_empty())
                .then(|| times.iter().sum::<f64>() / times.len() as f64),
            success_rate: frac(&|p| !p.procedure.failed()),
            arterial_rate: frac(&|p| p.procedure.arterial_puncture()),
            pneumothorax_rate: frac(&|p| p.procedure.pneumothorax()),
            complication_rate: frac(&|p| !p.procedure.complications.is_empty()),
        }
    }
}

/// How many of a trainee's first procedures make the baseline of the trend.
pub const BASELINE: usize = 5;

/// A trainee's report's numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// The trainee.
    pub trainee: String,
    /// Their procedures in order.
    pub procedures: Vec<StoredProcedure>,
    /// The CUSUM's parameters.
    pub cusum_params: CusumParams,
    /// The CUSUM after each procedure.
    pub cusum: Vec<f64>,
    /// The first crossing of a decision limit, if any.
    pub signal: Option<CusumSignal>,
    /// Every crossing of the decision limits, in order.
    pub crossings: Vec<Crossing>,
    /// All procedures.
    pub overall: GroupStats,
    /// The first [`BASELINE`].
    pub first_five: GroupStats,
    /// Those after the first [`BASELINE`].
    pub after_first_five: GroupStats,
    /// The last [`BASELINE`] (overlapping the first when there are fewer than ten).
    pub last_five: GroupStats,
}

impl Report {
    /// The numbers of `trainee`'s `procedures` (in order).
    pub fn new(
        trainee: &str,
        procedures: Vec<StoredProcedure>,
        cusum_params: CusumParams,
    ) -> Result<Self, RecordsError> {
        cusum_params.validate()?;
        let failures: Vec<bool> = procedures.iter().map(|p| p.procedure.failed()).collect();
        let cusum = cusum_params.cusum(&failures);
        let (h0, h1) = (cusum_params.h0(), cusum_params.h1());
        let signal = cusum.iter().enumerate().find_map(|(i, &c)| {
            if c >= h1 {
                Some(CusumSignal::Unacceptable(i + 1))
            } else if c <= -h0 {
                Some(CusumSignal::Acceptable(i + 1))
            } else {
                None
            }
        });
        let n = procedures.len();
        let first = &procedures[..n.min(BASELINE)];
        let after = &procedures[n.min(BASELINE)..];
        let last = &procedures[n.saturating_sub(BASELINE)..];
        Ok(Self {
            trainee: trainee.to_owned(),
            overall: GroupStats::of(&procedures),
            first_five: GroupStats::of(first),
            after_first_five: GroupStats::of(after),
            last_five: GroupStats::of(last),
            crossings: crossings(&cusum, h0, h1),
            cusum,
            signal,
            cusum_params,
            procedures,
        })
    }

    /// The per-procedure table as CSV: `n,id,started_at,outcome,complications,attempts,
    /// redirections,time_to_flashback_s,score,failure,cusum` (an empty cell where a value is
    /// missing; complications separated by `;`).
    pub fn csv(&self) -> String {
        let mut out = String::from(
            "n,id,started_at,outcome,complications,attempts,redirections,time_to_flashback_s,score,failure,cusum\n",
        );
        for (i, (p, c)) in self.procedures.iter().zip(&self.cusum).enumerate() {
            let q = &p.procedure;
            out.push_str(&format!(
                "{},{},{},{},{},{},{},{},{},{},{:.4}\n",
                i + 1,
                p.id,
                q.started_at,
                q.outcome,
                q.complications.join(";"),
                q.attempts,
                q.redirections,
                q.time_to_flashback_s
                    .map(|t| format!("{t:.3}"))
                    .unwrap_or_default(),
                q.score,
                u8::from(q.failed()),
                c
            ));
        }
        out
    }
}

/// Every column of `procedures` as CSV (`clem records export`): a header line, then a row
/// each; text quoted when it holds a comma, a quote or a line break.
pub fn export_csv(procedures: &[StoredProcedure]) -> String {
    let mut out = String::from(
        "id,trainee,started_at,scene,patient,device,device_model,params,outcome,complications,\
         attempts,redirections,time_to_flashback_s,angle_to_skin_deg,angle_to_notch_deg,\
         max_depth_mm,bone_contacts,duration_s,closest_artery_mm,closest_pleura_mm,score,\
         log_stored_bytes,log_path\n",
    );
    let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
    for sp in procedures {
        let p = &sp.procedure;
        let cells = [
            sp.id.to_string(),
            quote(&p.trainee),
            quote(&p.started_at),
            quote(&p.scene),
            quote(p.patient.as_deref().unwrap_or("")),
            quote(p.device.as_deref().unwrap_or("")),
            quote(p.device_model.as_deref().unwrap_or("")),
            quote(p.params.as_deref().unwrap_or("")),
            quote(&p.outcome),
            quote(&p.complications.join(";")),
            p.attempts.to_string(),
            p.redirections.to_string(),
            opt(p.time_to_flashback_s),
            opt(p.angle_to_skin_deg),
            opt(p.angle_to_notch_deg),
            p.max_depth_mm.to_string(),
            p.bone_contacts.map(|b| b.to_string()).unwrap_or_default(),
            opt(p.duration_s),
            opt(p.closest_artery_mm),
            opt(p.closest_pleura_mm),
            p.score.to_string(),
            sp.log_bytes.map(|b| b.to_string()).unwrap_or_default(),
            quote(sp.log_path.as_deref().unwrap_or("")),
        ];
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    out
}

/// A CSV cell (RFC 4180 quoting).
fn quote(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cusum_limits_by_hand() {
        let c = CusumParams::default();
        // P = ln 2 = 0.693147, Q = ln(0.9/0.8) = 0.117783, P + Q = 0.810930.
        assert!((c.p() - 2f64.ln()).abs() < 1e-12);
        assert!((c.q() - 0.117_783).abs() < 1e-6);
        assert!((c.s() - 0.145_245).abs() < 1e-6);
        // ln 9 / 0.810930 = 2.197225 / 0.810930.
        assert!((c.h0() - 2.709_510).abs() < 1e-5);
        assert!((c.h1() - 2.709_510).abs() < 1e-5);
        let sums = c.cusum(&[true, false, false, true, false]);
        let s = 0.145_245;
        let hand = [
            1.0 - s,
            1.0 - 2.0 * s,
            1.0 - 3.0 * s,
            2.0 - 4.0 * s,
            2.0 - 5.0 * s,
        ];
        for (a, b) in sums.iter().zip(hand) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        assert!(
            CusumParams {
                acceptable: 0.3,
                unacceptable: 0.2,
                ..c
            }
            .validate()
            .is_err()
        );
    }

    #[test]
    fn crossings_both_ways() {
        let (h0, h1) = (1.0, 2.0);
        let got = crossings(&[1.0, 2.5, 1.5, 0.0, -1.0, -2.5, -1.5, -2.0], h0, h1);
        assert_eq!(
            got,
            [
                Crossing::AboveH1(2),
                Crossing::BackBelowH1(3),
                Crossing::BelowMinusH0 { at: 5, k: 1 },
                Crossing::BelowMinusH0 { at: 6, k: 2 },
                Crossing::BelowMinusH0 { at: 8, k: 2 },
            ]
        );
    }

    #[test]
    fn csv_quoting() {
        assert_eq!(quote("a,b"), "\"a,b\"");
        assert_eq!(quote("say \"x\""), "\"say \"\"x\"\"\"");
        assert_eq!(quote("plain"), "plain");
    }
}
