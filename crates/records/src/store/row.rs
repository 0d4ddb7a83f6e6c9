//! A procedure's row, one definition for both backends: its columns (the INSERT's and the
//! SELECT's from one list), the values an INSERT binds, and the mapping of a row read back
//! to a [`StoredProcedure`].

use super::gzip;
use crate::procedure::{Procedure, StoredProcedure};
use crate::schema::Dialect;

/// A procedure's own columns: what the INSERT writes (in this order, then [`WRITE_ONLY`]) and
/// the SELECT reads (after `id`, then the stored log's size as `log_bytes`).
const FIELDS: [&str; 21] = [
    "trainee",
    "started_at",
    "scene",
    "patient",
    "device",
    "device_model",
    "params",
    "outcome",
    "complications",
    "attempts",
    "redirections",
    "time_to_flashback_s",
    "angle_to_skin_deg",
    "angle_to_notch_deg",
    "max_depth_mm",
    "bone_contacts",
    "duration_s",
    "closest_artery_mm",
    "closest_pleura_mm",
    "score",
    "log_path",
];

/// The columns only the INSERT writes: the compressed session log and the clem that wrote
/// the row.
const WRITE_ONLY: [&str; 2] = ["log_gz", "clem_version"];

/// How many values the INSERT binds.
const INSERT_COUNT: usize = FIELDS.len() + WRITE_ONLY.len();

/// The `i`th (from 1) parameter of a statement in `dialect`.
pub(super) fn placeholder(dialect: Dialect, i: usize) -> String {
    match dialect {
        Dialect::Sqlite => format!("?{i}"),
        Dialect::Postgres => format!("${i}"),
    }
}

/// The INSERT of one procedure row, its values ([`Written::values`]) as `dialect`'s
/// parameters.
pub(super) fn insert_sql(dialect: Dialect) -> String {
    let columns: Vec<&str> = FIELDS.iter().chain(&WRITE_ONLY).copied().collect();
    let marks: Vec<String> = (1..=columns.len())
        .map(|i| placeholder(dialect, i))
        .collect();
    format!(
        "INSERT INTO procedures ({}) VALUES ({})",
        columns.join(", "),
        marks.join(", ")
    )
}

/// The SELECT of procedure rows (`id`, [`FIELDS`], the stored log's size in bytes as
/// `log_bytes`), followed by `rest` (a WHERE and an ORDER BY in `dialect`'s parameters).
pub(super) fn select_sql(dialect: Dialect, rest: &str) -> String {
    let log_bytes = match dialect {
        Dialect::Sqlite => "length(log_gz)",
        Dialect::Postgres => "octet_length(log_gz)::BIGINT",
    };
    format!(
        "SELECT id, {}, {log_bytes} AS log_bytes FROM procedures{rest}",
        FIELDS.join(", ")
    )
}

/// A value bound to a statement's parameter; each backend passes it on as its own parameter
/// type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Value<'a> {
    /// TEXT NOT NULL.
    Text(&'a str),
    /// TEXT.
    OptText(Option<&'a str>),
    /// An integer, NOT NULL.
    Int(i64),
    /// An integer.
    OptInt(Option<i64>),
    /// A real, NOT NULL.
    Real(f64),
    /// A real.
    OptReal(Option<f64>),
    /// Bytes.
    OptBlob(Option<&'a [u8]>),
}

/// A procedure as its row is written: with its complications joined by commas and its
/// session log compressed.
pub(super) struct Written<'a> {
    /// The procedure.
    procedure: &'a Procedure,
    /// Its complications, comma-separated.
    complications: String,
    /// Its session log, gzipped.
    log_gz: Option<Vec<u8>>,
}

impl<'a> Written<'a> {
    /// `procedure`'s row (its log compressed here).
    pub(super) fn new(procedure: &'a Procedure) -> std::io::Result<Self> {
        Ok(Self {
            procedure,
            complications: procedure.complications.join(","),
            log_gz: procedure
                .log
                .as_ref()
                .map(|log| gzip::gzip(&log.jsonl))
                .transpose()?,
        })
    }

    /// The values of [`insert_sql`]'s parameters: [`FIELDS`] then [`WRITE_ONLY`], in order.
    pub(super) fn values(&self) -> [Value<'_>; INSERT_COUNT] {
        let p = self.procedure;
        [
            Value::Text(&p.trainee),
            Value::Text(&p.started_at),
            Value::Text(&p.scene),
            Value::OptText(p.patient.as_deref()),
            Value::OptText(p.device.as_deref()),
            Value::OptText(p.device_model.as_deref()),
            Value::OptText(p.params.as_deref()),
            Value::Text(&p.outcome),
            Value::Text(&self.complications),
            Value::Int(i64::from(p.attempts)),
            Value::Int(i64::from(p.redirections)),
            Value::OptReal(p.time_to_flashback_s),
            Value::OptReal(p.angle_to_skin_deg),
            Value::OptReal(p.angle_to_notch_deg),
            Value::Real(p.max_depth_mm),
            Value::OptInt(p.bone_contacts.map(i64::from)),
            Value::OptReal(p.duration_s),
            Value::OptReal(p.closest_artery_mm),
            Value::OptReal(p.closest_pleura_mm),
            Value::Real(p.score),
            Value::OptText(p.log.as_ref().and_then(|log| log.path.as_deref())),
            Value::OptBlob(self.log_gz.as_deref()),
            Value::Text(env!("CARGO_PKG_VERSION")),
        ]
    }
}

/// A type a procedure column is read as, on either backend.
pub(super) trait Cell:
    rusqlite::types::FromSql + for<'r> postgres::types::FromSql<'r>
{
}

impl<T: rusqlite::types::FromSql + for<'r> postgres::types::FromSql<'r>> Cell for T {}

/// A row of either backend, its columns read by name.
pub(super) trait ReadRow {
    /// The backend's error.
    type Error;
    /// The value of the column `name`.
    fn column<T: Cell>(&self, name: &str) -> Result<T, Self::Error>;
}

/// The procedure a row of [`select_sql`] holds.
pub(super) fn stored_procedure<R: ReadRow>(r: &R) -> Result<StoredProcedure, R::Error> {
    Ok(StoredProcedure {
        id: r.column("id")?,
        procedure: Procedure {
            trainee: r.column("trainee")?,
            started_at: r.column("started_at")?,
            scene: r.column("scene")?,
            patient: r.column("patient")?,
            device: r.column("device")?,
            device_model: r.column("device_model")?,
            params: r.column("params")?,
            outcome: r.column("outcome")?,
            complications: split_complications(&r.column::<String>("complications")?),
            attempts: to_u32(r.column("attempts")?),
            redirections: to_u32(r.column("redirections")?),
            time_to_flashback_s: r.column("time_to_flashback_s")?,
            angle_to_skin_deg: r.column("angle_to_skin_deg")?,
            angle_to_notch_deg: r.column("angle_to_notch_deg")?,
            max_depth_mm: r.column("max_depth_mm")?,
            bone_contacts: r.column::<Option<i64>>("bone_contacts")?.map(to_u32),
            duration_s: r.column("duration_s")?,
            closest_artery_mm: r.column("closest_artery_mm")?,
            closest_pleura_mm: r.column("closest_pleura_mm")?,
            score: r.column("score")?,
            log: None,
        },
        log_path: r.column("log_path")?,
        log_bytes: r
            .column::<Option<i64>>("log_bytes")?
            .map(|n| u64::try_from(n).unwrap_or(0)),
    })
}

/// The complications of a comma-separated list.
fn split_complications(text: &str) -> Vec<String> {
    text.split(',')
        .filter(|c| !c.is_empty())
        .map(str::to_owned)
        .collect()
}

/// A stored count, clamped to `u32` (a negative one, written by something else, as 0).
fn to_u32(v: i64) -> u32 {
    u32::try_from(v.max(0)).unwrap_or(u32::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_insert_binds_a_value_per_column_in_both_dialects() {
        assert_eq!(
            insert_sql(Dialect::Postgres),
            "INSERT INTO procedures (trainee, started_at, scene, patient, device, device_model, \
             params, outcome, complications, attempts, redirections, time_to_flashback_s, \
             angle_to_skin_deg, angle_to_notch_deg, max_depth_mm, bone_contacts, duration_s, \
             closest_artery_mm, closest_pleura_mm, score, log_path, log_gz, clem_version) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16, \
             $17, $18, $19, $20, $21, $22, $23)"
        );
        assert!(insert_sql(Dialect::Sqlite).ends_with("?22, ?23)"));
        let p = Procedure {
            complications: vec!["arterial_puncture".to_owned(), "pneumothorax".to_owned()],
            bone_contacts: Some(2),
            ..Procedure::default()
        };
        let written = Written::new(&p).ok();
        let values = written.as_ref().map(Written::values);
        let value = |column: &str| {
            let i = FIELDS.iter().chain(&WRITE_ONLY).position(|c| *c == column);
            i.zip(values).map(|(i, v)| v[i])
        };
        assert_eq!(
            value("complications"),
            Some(Value::Text("arterial_puncture,pneumothorax"))
        );
        assert_eq!(value("bone_contacts"), Some(Value::OptInt(Some(2))));
        assert_eq!(value("log_gz"), Some(Value::OptBlob(None)));
    }

    #[test]
    fn stored_counts_and_lists_read_back_clamped() {
        assert_eq!(split_complications(""), Vec::<String>::new());
        assert_eq!(split_complications("a,,b"), ["a", "b"]);
        assert_eq!((to_u32(-3), to_u32(7), to_u32(i64::MAX)), (0, 7, u32::MAX));
    }
}
