use serde::Serialize;

/// A procedure to record (one row).
///
/// One procedure as the records keep it: from its start to its outcome, its attempts being
/// its needle passes.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct Procedure {
    /// Who did it.
    pub trainee: String,
    /// When it started, UTC ([`crate::now_utc`]'s form).
    pub started_at: String,
    /// The scene: `builtin` or the scene folder.
    pub scene: String,
    /// The generated patient's seed, if the scene is one.
    pub patient: Option<String>,
    /// The haptic device (`virtual`, `udp:ADDR`, ...).
    pub device: Option<String>,
    /// The device model whose limits the forces were mapped for (`touch`, ...).
    pub device_model: Option<String>,
    /// The skin's parameter sets (the file, or `shipped`, and the sets' names).
    pub params: Option<String>,
    /// `success`, `arterial_puncture`, `pneumothorax`, `no_target` or `aborted`.
    pub outcome: String,
    /// The complications by name, in the order they happened.
    pub complications: Vec<String>,
    /// Needle passes (skin punctures).
    pub attempts: u32,
    /// Re-aimings of an inserted needle.
    pub redirections: u32,
    /// From the first skin contact to the flashback, s.
    pub time_to_flashback_s: Option<f64>,
    /// The needle's angle to the skin at the last puncture, degrees.
    pub angle_to_skin_deg: Option<f64>,
    /// The needle's angle from the direction to the sternal notch, degrees.
    pub angle_to_notch_deg: Option<f64>,
    /// Deepest tip depth past the skin, mm.
    pub max_depth_mm: f64,
    /// Bone contacts.
    pub bone_contacts: Option<u32>,
    /// The session's length, s.
    pub duration_s: Option<f64>,
    /// Closest approach of the needle tip to the artery, mm (NULL until the session measures
    /// it).
    pub closest_artery_mm: Option<f64>,
    /// Closest approach of the needle tip to the pleura, mm (NULL until the session measures
    /// it).
    pub closest_pleura_mm: Option<f64>,
    /// The score, 0-100 (clem-sim's rules, docs/scoring.md).
    pub score: f64,
    /// The session log, stored compressed in the database.
    #[serde(skip)]
    pub log: Option<SessionLog>,
}

/// A session log to keep with a procedure.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SessionLog {
    /// Where it was written when recorded (for reference; the database keeps the bytes).
    pub path: Option<String>,
    /// The log's text (JSON Lines, `clem sim --out`'s session.jsonl).
    pub jsonl: Vec<u8>,
}

impl Procedure {
    /// A procedure from a run's summary: the keys of `clem sim --json` (clem-sim's
    /// `Metrics::to_json`): `outcome`, `complications`, `attempts`, `redirections`,
    /// `time_to_flashback_s`, `angle_to_skin_deg`, `angle_to_notch_deg`, `max_depth_mm`,
    /// `bone_contacts`, `time_s`, `score`, and `closest_artery_mm` / `closest_pleura_mm` when
    /// the summary has them (NULL otherwise). The caller fills in who, when, where and how.
    pub fn from_summary(summary: &serde_json::Value) -> Self {
        let f = |k: &str| summary.get(k).and_then(serde_json::Value::as_f64);
        let u = |k: &str| {
            summary
                .get(k)
                .and_then(serde_json::Value::as_u64)
                .map(|v| u32::try_from(v).unwrap_or(u32::MAX))
        };
        Self {
            outcome: summary
                .get("outcome")
                .and_then(serde_json::Value::as_str)
                .unwrap_or("no_target")
                .to_owned(),
            complications: summary
                .get("complications")
                .and_then(serde_json::Value::as_array)
                .map(|a| {
                    a.iter()
                        .filter_map(|c| c.as_str().map(str::to_owned))
                        .collect()
                })
                .unwrap_or_default(),
            attempts: u("attempts").unwrap_or(0),
            redirections: u("redirections").unwrap_or(0),
            time_to_flashback_s: f("time_to_flashback_s"),
            angle_to_skin_deg: f("angle_to_skin_deg"),
            angle_to_notch_deg: f("angle_to_notch_deg"),
            max_depth_mm: f("max_depth_mm").unwrap_or(0.0),
            bone_contacts: u("bone_contacts"),
            duration_s: f("time_s"),
            closest_artery_mm: f("closest_artery_mm"),
            closest_pleura_mm: f("closest_pleura_mm"),
            score: f("score").unwrap_or(0.0),
            ..Self::default()
        }
    }

    /// Whether the procedure counts as a failure on the CUSUM chart: any outcome other than
    /// `success` (a complication, no vein reached, or stopped).
    pub fn failed(&self) -> bool {
        self.outcome != "success"
    }

    /// Whether the artery was punctured.
    pub fn arterial_puncture(&self) -> bool {
        self.complications.iter().any(|c| c == "arterial_puncture")
    }

    /// Whether the pleura was punctured.
    pub fn pneumothorax(&self) -> bool {
        self.complications.iter().any(|c| c == "pneumothorax")
    }
}

/// A procedure read back from the database.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredProcedure {
    /// Its id (increasing in the order procedures were recorded).
    pub id: i64,
    /// What was recorded (`log` left empty: read it with [`crate::Records::log`]).
    pub procedure: Procedure,
    /// The stored log's compressed size, bytes, if a log is stored.
    pub log_bytes: Option<u64>,
    /// Where the log was written when recorded.
    pub log_path: Option<String>,
}

impl StoredProcedure {
    /// The procedure as `clem records list --json` gives it.
    pub fn to_json(&self) -> serde_json::Value {
        let p = &self.procedure;
        serde_json::json!({
            "id": self.id,
            "trainee": p.trainee,
            "started_at": p.started_at,
            "outcome": p.outcome,
            "complications": p.complications,
            "attempts": p.attempts,
            "redirections": p.redirections,
            "score": p.score,
            "time_to_flashback_s": p.time_to_flashback_s,
            "angle_to_skin_deg": p.angle_to_skin_deg,
            "angle_to_notch_deg": p.angle_to_notch_deg,
            "max_depth_mm": p.max_depth_mm,
            "closest_artery_mm": p.closest_artery_mm,
            "closest_pleura_mm": p.closest_pleura_mm,
            "scene": p.scene,
            "patient": p.patient,
            "device": p.device,
            "device_model": p.device_model,
            "params": p.params,
            "log": self.log_bytes.map(|bytes| serde_json::json!({
                "stored_bytes": bytes,
                "path": self.log_path,
            })),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_a_run_summary() {
        let s = serde_json::json!({
            "outcome": "arterial_puncture", "attempts": 2, "redirections": 1,
            "complications": ["arterial_puncture"], "max_depth_mm": 41.5,
            "time_to_flashback_s": null, "angle_to_skin_deg": 30.0, "angle_to_notch_deg": 12.0,
            "bone_contacts": 0, "time_s": 9.5, "score": 0.0
        });
        let p = Procedure::from_summary(&s);
        assert_eq!(p.outcome, "arterial_puncture");
        assert!(p.failed() && p.arterial_puncture() && !p.pneumothorax());
        assert_eq!((p.attempts, p.redirections), (2, 1));
        assert_eq!(p.max_depth_mm, 41.5);
        assert_eq!(p.duration_s, Some(9.5));
        assert_eq!(p.time_to_flashback_s, None);
        assert_eq!(p.closest_artery_mm, None);
    }
}
