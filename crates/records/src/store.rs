//! The records database over its two backends: a SQLite file (WAL, a busy timeout, checked
//! read-only before anything is written) or a PostgreSQL server (the same schema and
//! migrations, migrations under an advisory lock).

use crate::location::Location;
use crate::procedure::{Procedure, SessionLog, StoredProcedure};
use crate::schema::{
    APPLICATION_ID, COLUMNS, Dialect, INSERT_COLUMNS, INSERT_COUNT, LATEST_VERSION, MIGRATIONS,
    SCHEMA_TABLE, spell,
};
use crate::{RecordsError, time};
use rusqlite::OpenFlags;
use std::io::{Read, Write};
use std::path::Path;
use std::time::Duration;

/// How long a writer waits for another's lock before giving up (SQLite's busy timeout; a
/// procedure is one short INSERT, so a wait this long means something is wrong). Chosen.
pub const BUSY_TIMEOUT: Duration = Duration::from_secs(30);

/// The PostgreSQL advisory lock key that serialises migrations (the bytes `"Clem"`).
const ADVISORY_KEY: i64 = APPLICATION_ID as i64;

/// Which procedures to read.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Filter {
    /// Only this trainee's.
    pub trainee: Option<String>,
    /// Only those started at or after this bound ([`time::parse_since`]).
    pub since: Option<String>,
}

impl Filter {
    /// One trainee's procedures.
    pub fn trainee(name: &str) -> Self {
        Self {
            trainee: Some(name.to_owned()),
            since: None,
        }
    }
}

enum Backend {
    Sqlite(rusqlite::Connection),
    Postgres(Box<postgres::Client>),
}

/// An open records database.
pub struct Records {
    backend: Backend,
    location: Location,
}

impl std::fmt::Debug for Records {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Records")
            .field("location", &self.location.display())
            .finish_non_exhaustive()
    }
}

impl Records {
    /// Opens (creating when missing) the database at `location` and brings its schema to
    /// [`LATEST_VERSION`]. A file that is not a clem database, is damaged, or is from a newer
    /// schema is refused and left untouched (it is inspected read-only first).
    pub fn open(location: &Location) -> Result<Self, RecordsError> {
        Self::open_at_version(location, LATEST_VERSION)
    }

    /// [`Records::open`], applying the migrations only up to `version` (1 ..=
    /// [`LATEST_VERSION`]): for tests of the migrations and tools that must write an older
    /// schema. A database already past `version` is left as it is.
    pub fn open_at_version(location: &Location, version: i64) -> Result<Self, RecordsError> {
        if !(1..=LATEST_VERSION).contains(&version) {
            return Err(RecordsError::Invalid(format!(
                "records schema version {version}: this clem knows 1 to {LATEST_VERSION}"
            )));
        }
        let shown = location.display();
        let backend = match location {
            Location::Sqlite(path) => Backend::Sqlite(open_sqlite(path, &shown, version)?),
            Location::Postgres(url) => {
                Backend::Postgres(Box::new(open_postgres(url, &shown, version)?))
            }
        };
        Ok(Self {
            backend,
            location: location.clone(),
        })
    }

    /// Where the database is.
    pub fn location(&self) -> &Location {
        &self.location
    }

    /// The schema version of the database.
    pub fn schema_version(&mut self) -> Result<i64, RecordsError> {
        let sql = "SELECT COALESCE(MAX(version), 0) FROM clem_schema";
        let shown = self.location.display();
        match &mut self.backend {
            Backend::Sqlite(c) => c
                .query_row(sql, [], |r| r.get(0))
                .map_err(|e| read_err(&shown, e)),
            Backend::Postgres(c) => c
                .query_one(sql, &[])
                .and_then(|r| r.try_get(0))
                .map_err(|e| read_err(&shown, e)),
        }
    }

    /// Records `procedure` (its log compressed with gzip into the row) and returns its id.
    /// One statement, so the row is either all there or not at all, whatever happens to the
    /// process afterwards.
    pub fn record(&mut self, procedure: &Procedure) -> Result<i64, RecordsError> {
        let shown = self.location.display();
        let write = |reason: String| RecordsError::Write {
            location: shown.clone(),
            reason,
        };
        let log_gz = match &procedure.log {
            Some(log) => Some(gzip(&log.jsonl).map_err(|e| write(e.to_string()))?),
            None => None,
        };
        let log_path = procedure.log.as_ref().and_then(|l| l.path.clone());
        let p = procedure;
        let complications = p.complications.join(",");
        let (attempts, redirections) = (i64::from(p.attempts), i64::from(p.redirections));
        let bone_contacts = p.bone_contacts.map(i64::from);
        let version = env!("CARGO_PKG_VERSION").to_owned();
        match &mut self.backend {
            Backend::Sqlite(c) => {
                let sql = insert_sql(Dialect::Sqlite);
                c.execute(
                    &sql,
                    rusqlite::params![
                        p.trainee,
                        p.started_at,
                        p.scene,
                        p.patient,
                        p.device,
                        p.device_model,
                        p.params,
                        p.outcome,
                        complications,
                        attempts,
                        redirections,
                        p.time_to_flashback_s,
                        p.angle_to_skin_deg,
                        p.angle_to_notch_deg,
                        p.max_depth_mm,
                        bone_contacts,
                        p.duration_s,
                        p.closest_artery_mm,
                        p.closest_pleura_mm,
                        p.score,
                        log_path,
                        log_gz,
                        version,
                    ],
                )
                .map_err(|e| write(e.to_string()))?;
                Ok(c.last_insert_rowid())
            }
            Backend::Postgres(c) => {
                let sql = format!("{} RETURNING id", insert_sql(Dialect::Postgres));
                let row = c
                    .query_one(
                        &sql,
                        &[
                            &p.trainee,
                            &p.started_at,
                            &p.scene,
                            &p.patient,
                            &p.device,
                            &p.device_model,
                            &p.params,
                            &p.outcome,
                            &complications,
                            &attempts,
                            &redirections,
                            &p.time_to_flashback_s,
                            &p.angle_to_skin_deg,
                            &p.angle_to_notch_deg,
                            &p.max_depth_mm,
                            &bone_contacts,
                            &p.duration_s,
                            &p.closest_artery_mm,
                            &p.closest_pleura_mm,
                            &p.score,
                            &log_path,
                            &log_gz,
                            &version,
                        ],
                    )
                    .map_err(|e| write(pg_reason(&e)))?;
                row.try_get(0).map_err(|e| write(pg_reason(&e)))
            }
        }
    }

    /// The procedures `filter` selects, in the order they started (ties by id).
    pub fn list(&mut self, filter: &Filter) -> Result<Vec<StoredProcedure>, RecordsError> {
        let shown = self.location.display();
        let dialect = self.dialect();
        let mut conditions = Vec::new();
        let mut values: Vec<String> = Vec::new();
        for (column, op, value) in [
            ("trainee", "=", &filter.trainee),
            ("started_at", ">=", &filter.since),
        ] {
            if let Some(v) = value {
                values.push(v.clone());
                conditions.push(format!(
                    "{column} {op} {}",
                    placeholder(dialect, values.len())
                ));
            }
        }
        let filter_sql = if conditions.is_empty() {
            String::new()
        } else {
            format!(" WHERE {}", conditions.join(" AND "))
        };
        let sql = format!(
            "SELECT {COLUMNS}, {} FROM procedures{filter_sql} ORDER BY started_at, id",
            log_length(dialect)
        );
        self.query(&sql, &values)
            .map_err(|reason| RecordsError::Read {
                location: shown,
                reason,
            })
    }

    /// One trainee's procedures in order: their learning curve.
    pub fn learning_curve(&mut self, trainee: &str) -> Result<Vec<StoredProcedure>, RecordsError> {
        self.list(&Filter::trainee(trainee))
    }

    /// The procedure `id`, if there is one.
    pub fn get(&mut self, id: i64) -> Result<Option<StoredProcedure>, RecordsError> {
        let shown = self.location.display();
        let dialect = self.dialect();
        let sql = format!(
            "SELECT {COLUMNS}, {} FROM procedures WHERE id = {}",
            log_length(dialect),
            match dialect {
                Dialect::Sqlite => "?1",
                Dialect::Postgres => "$1::BIGINT",
            }
        );
        let rows = match &mut self.backend {
            Backend::Sqlite(c) => sqlite_rows(c, &sql, rusqlite::params![id]),
            Backend::Postgres(c) => c
                .query(&sql, &[&id])
                .map_err(|e| pg_reason(&e))
                .and_then(|rows| rows.iter().map(pg_row).collect()),
        };
        rows.map(|r| r.into_iter().next())
            .map_err(|reason| RecordsError::Read {
                location: shown,
                reason,
            })
    }

    /// The session log stored with procedure `id` (decompressed), if it has one.
    pub fn log(&mut self, id: i64) -> Result<Option<SessionLog>, RecordsError> {
        let shown = self.location.display();
        let read = |reason: String| RecordsError::Read {
            location: shown.clone(),
            reason,
        };
        let found: Option<(Option<Vec<u8>>, Option<String>)> = match &mut self.backend {
            Backend::Sqlite(c) => {
                let mut stmt = c
                    .prepare("SELECT log_gz, log_path FROM procedures WHERE id = ?1")
                    .map_err(|e| read(e.to_string()))?;
                let mut rows = stmt
                    .query_map([id], |r| Ok((r.get(0)?, r.get(1)?)))
                    .map_err(|e| read(e.to_string()))?;
                rows.next().transpose().map_err(|e| read(e.to_string()))?
            }
            Backend::Postgres(c) => {
                let rows = c
                    .query(
                        "SELECT log_gz, log_path FROM procedures WHERE id = $1::BIGINT",
                        &[&id],
                    )
                    .map_err(|e| read(pg_reason(&e)))?;
                match rows.first() {
                    Some(r) => Some((
                        r.try_get(0).map_err(|e| read(pg_reason(&e)))?,
                        r.try_get(1).map_err(|e| read(pg_reason(&e)))?,
                    )),
                    None => None,
                }
            }
        };
        match found {
            Some((Some(gz), path)) => {
                let jsonl = gunzip(&gz).map_err(|e| RecordsError::Log {
                    location: shown.clone(),
                    id,
                    reason: e.to_string(),
                })?;
                Ok(Some(SessionLog { path, jsonl }))
            }
            _ => Ok(None),
        }
    }

    /// The trainees with their number of procedures, by name.
    pub fn trainees(&mut self) -> Result<Vec<(String, u64)>, RecordsError> {
        let shown = self.location.display();
        let sql = "SELECT trainee, COUNT(*) FROM procedures GROUP BY trainee ORDER BY trainee";
        let rows: Result<Vec<(String, i64)>, String> = match &mut self.backend {
            Backend::Sqlite(c) => c.prepare(sql).map_err(|e| e.to_string()).and_then(|mut s| {
                s.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
                    .and_then(|rows| rows.collect())
                    .map_err(|e| e.to_string())
            }),
            Backend::Postgres(c) => c
                .query(sql, &[])
                .map_err(|e| pg_reason(&e))
                .and_then(|rows| {
                    rows.iter()
                        .map(|r| Ok((r.try_get(0)?, r.try_get(1)?)))
                        .collect::<Result<_, postgres::Error>>()
                        .map_err(|e| pg_reason(&e))
                }),
        };
        rows.map(|r| {
            r.into_iter()
                .map(|(t, n)| (t, u64::try_from(n).unwrap_or(0)))
                .collect()
        })
        .map_err(|reason| RecordsError::Read {
            location: shown,
            reason,
        })
    }

    fn dialect(&self) -> Dialect {
        match self.backend {
            Backend::Sqlite(_) => Dialect::Sqlite,
            Backend::Postgres(_) => Dialect::Postgres,
        }
    }

    fn query(&mut self, sql: &str, values: &[String]) -> Result<Vec<StoredProcedure>, String> {
        match &mut self.backend {
            Backend::Sqlite(c) => sqlite_rows(c, sql, rusqlite::params_from_iter(values.iter())),
            Backend::Postgres(c) => {
                let params: Vec<&(dyn postgres::types::ToSql + Sync)> = values
                    .iter()
                    .map(|v| v as &(dyn postgres::types::ToSql + Sync))
                    .collect();
                c.query(sql, &params)
                    .map_err(|e| pg_reason(&e))
                    .and_then(|rows| rows.iter().map(pg_row).collect())
            }
        }
    }
}

/// The INSERT of a procedure with `dialect`'s placeholders.
fn insert_sql(dialect: Dialect) -> String {
    let marks: Vec<String> = (1..=INSERT_COUNT)
        .map(|i| placeholder(dialect, i))
        .collect();
    format!(
        "INSERT INTO procedures ({INSERT_COLUMNS}) VALUES ({})",
        marks.join(", ")
    )
}

fn placeholder(dialect: Dialect, i: usize) -> String {
    match dialect {
        Dialect::Sqlite => format!("?{i}"),
        Dialect::Postgres => format!("${i}"),
    }
}

/// The stored log's size in bytes, as an integer column.
fn log_length(dialect: Dialect) -> &'static str {
    match dialect {
        Dialect::Sqlite => "length(log_gz)",
        Dialect::Postgres => "octet_length(log_gz)::BIGINT",
    }
}

fn split_complications(text: &str) -> Vec<String> {
    text.split(',')
        .filter(|c| !c.is_empty())
        .map(str::to_owned)
        .collect()
}

fn to_u32(v: i64) -> u32 {
    u32::try_from(v.max(0)).unwrap_or(u32::MAX)
}

fn sqlite_rows<P: rusqlite::Params>(
    c: &rusqlite::Connection,
    sql: &str,
    params: P,
) -> Result<Vec<StoredProcedure>, String> {
    let mut stmt = c.prepare(sql).map_err(|e| e.to_string())?;
    let rows = stmt
        .query_map(params, |r| {
            Ok(StoredProcedure {
                id: r.get(0)?,
                procedure: Procedure {
                    trainee: r.get(1)?,
                    started_at: r.get(2)?,
                    scene: r.get(3)?,
                    patient: r.get(4)?,
                    device: r.get(5)?,
                    device_model: r.get(6)?,
                    params: r.get(7)?,
                    outcome: r.get(8)?,
                    complications: split_complications(&r.get::<_, String>(9)?),
                    attempts: to_u32(r.get(10)?),
                    redirections: to_u32(r.get(11)?),
                    time_to_flashback_s: r.get(12)?,
                    angle_to_skin_deg: r.get(13)?,
                    angle_to_notch_deg: r.get(14)?,
                    max_depth_mm: r.get(15)?,
                    bone_contacts: r.get::<_, Option<i64>>(16)?.map(to_u32),
                    duration_s: r.get(17)?,
                    closest_artery_mm: r.get(18)?,
                    closest_pleura_mm: r.get(19)?,
                    score: r.get(20)?,
                    log: None,
                },
                log_path: r.get(21)?,
                log_bytes: r
                    .get::<_, Option<i64>>(22)?
                    .map(|n| u64::try_from(n).unwrap_or(0)),
            })
        })
        .map_err(|e| e.to_string())?;
    rows.collect::<Result<_, _>>().map_err(|e| e.to_string())
}

fn pg_row(r: &postgres::Row) -> Result<StoredProcedure, String> {
    let row = || -> Result<StoredProcedure, postgres::Error> {
        Ok(StoredProcedure {
            id: r.try_get(0)?,
            procedure: Procedure {
                trainee: r.try_get(1)?,
                started_at: r.try_get(2)?,
                scene: r.try_get(3)?,
                patient: r.try_get(4)?,
                device: r.try_get(5)?,
                device_model: r.try_get(6)?,
                params: r.try_get(7)?,
                outcome: r.try_get(8)?,
                complications: split_complications(r.try_get::<_, &str>(9)?),
                attempts: to_u32(r.try_get(10)?),
                redirections: to_u32(r.try_get(11)?),
                time_to_flashback_s: r.try_get(12)?,
                angle_to_skin_deg: r.try_get(13)?,
                angle_to_notch_deg: r.try_get(14)?,
                max_depth_mm: r.try_get(15)?,
                bone_contacts: r.try_get::<_, Option<i64>>(16)?.map(to_u32),
                duration_s: r.try_get(17)?,
                closest_artery_mm: r.try_get(18)?,
                closest_pleura_mm: r.try_get(19)?,
                score: r.try_get(20)?,
                log: None,
            },
            log_path: r.try_get(21)?,
            log_bytes: r
                .try_get::<_, Option<i64>>(22)?
                .map(|n| u64::try_from(n).unwrap_or(0)),
        })
    };
    row().map_err(|e| pg_reason(&e))
}

/// A PostgreSQL error with the server's message when there is one (the client's Display
/// says only "db error").
fn pg_reason(e: &postgres::Error) -> String {
    match e.as_db_error() {
        Some(db) => db.message().to_owned(),
        None => match std::error::Error::source(e) {
            Some(cause) => format!("{e}: {cause}"),
            None => e.to_string(),
        },
    }
}

fn read_err(shown: &str, e: impl std::fmt::Display) -> RecordsError {
    RecordsError::Read {
        location: shown.to_owned(),
        reason: e.to_string(),
    }
}

fn gzip(bytes: &[u8]) -> std::io::Result<Vec<u8>> {
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    enc.write_all(bytes)?;
    enc.finish()
}

fn gunzip(bytes: &[u8]) -> std::io::Result<Vec<u8>> {
    let mut out = Vec::new();
    flate2::read::GzDecoder::new(bytes).read_to_end(&mut out)?;
    Ok(out)
}

// ---- SQLite --------------------------------------------------------------------------------

/// What a SQLite error opening or inspecting `shown` means for the caller.
fn sqlite_open_err(shown: &str, e: &rusqlite::Error) -> RecordsError {
    use rusqlite::ErrorCode;
    match e.sqlite_error_code() {
        Some(ErrorCode::NotADatabase) => RecordsError::NotClem {
            location: shown.to_owned(),
            reason: "not a SQLite database".to_owned(),
        },
        Some(ErrorCode::DatabaseCorrupt) => RecordsError::Damaged {
            location: shown.to_owned(),
            reason: e.to_string(),
        },
        _ => RecordsError::Open {
            location: shown.to_owned(),
            reason: e.to_string(),
        },
    }
}

/// Checks an existing file read-only: a SQLite database, clem's (or empty), not from a newer
/// schema, its pages intact. Nothing is written.
fn inspect_sqlite(path: &Path, shown: &str) -> Result<(), RecordsError> {
    let err = |e: rusqlite::Error| sqlite_open_err(shown, &e);
    let conn = rusqlite::Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(err)?;
    conn.busy_timeout(BUSY_TIMEOUT).map_err(err)?;
    let application_id: i32 = conn
        .query_row("PRAGMA application_id", [], |r| r.get(0))
        .map_err(err)?;
    let objects: i64 = conn
        .query_row("SELECT COUNT(*) FROM sqlite_master", [], |r| r.get(0))
        .map_err(err)?;
    if application_id != APPLICATION_ID {
        if application_id == 0 && objects == 0 {
            // An empty database: clem may make it its own.
            return Ok(());
        }
        return Err(RecordsError::NotClem {
            location: shown.to_owned(),
            reason: format!(
                "a SQLite database of another application (application_id {application_id:#x}, \
                 {objects} schema objects)"
            ),
        });
    }
    let user_version: i64 = conn
        .query_row("PRAGMA user_version", [], |r| r.get(0))
        .map_err(err)?;
    if user_version > LATEST_VERSION {
        return Err(RecordsError::NewerSchema {
            location: shown.to_owned(),
            found: user_version,
            known: LATEST_VERSION,
        });
    }
    let mut stmt = conn.prepare("PRAGMA quick_check").map_err(err)?;
    let problems: Vec<String> = stmt
        .query_map([], |r| r.get::<_, String>(0))
        .and_then(|rows| rows.collect())
        .map_err(err)?;
    if problems.first().map(String::as_str) != Some("ok") {
        let mut reason = problems.into_iter().take(3).collect::<Vec<_>>().join("; ");
        if reason.is_empty() {
            reason = "the integrity check gave no answer".to_owned();
        }
        return Err(RecordsError::Damaged {
            location: shown.to_owned(),
            reason,
        });
    }
    Ok(())
}

fn open_sqlite(
    path: &Path,
    shown: &str,
    version: i64,
) -> Result<rusqlite::Connection, RecordsError> {
    let open_err = |reason: String| RecordsError::Open {
        location: shown.to_owned(),
        reason,
    };
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => return Err(open_err("a folder, not a database file".to_owned())),
        Ok(m) if m.len() > 0 => inspect_sqlite(path, shown)?,
        Ok(_) => {}
        Err(_) => {
            if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(parent).map_err(|e| {
                    open_err(format!(
                        "cannot create the folder {}: {e}",
                        parent.display()
                    ))
                })?;
            }
        }
    }
    let err = |e: rusqlite::Error| sqlite_open_err(shown, &e);
    let mut conn = rusqlite::Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_WRITE
            | OpenFlags::SQLITE_OPEN_CREATE
            | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(err)?;
    conn.busy_timeout(BUSY_TIMEOUT).map_err(err)?;
    // WAL: readers never block the writer and a killed writer leaves every committed row;
    // FULL: each procedure's commit is synced to disk (survives a power cut, not only a
    // crash). Setting WAL needs a moment's exclusive lock: the busy timeout waits for it.
    let mode: String = conn
        .query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0))
        .map_err(err)?;
    if !mode.eq_ignore_ascii_case("wal") {
        return Err(open_err(format!(
            "cannot switch to write-ahead logging (journal mode {mode})"
        )));
    }
    conn.execute_batch("PRAGMA synchronous = FULL")
        .map_err(err)?;
    migrate_sqlite(&mut conn, shown, version)?;
    Ok(conn)
}

fn migrate_sqlite(
    conn: &mut rusqlite::Connection,
    shown: &str,
    target: i64,
) -> Result<(), RecordsError> {
    let err = |e: rusqlite::Error| RecordsError::Write {
        location: shown.to_owned(),
        reason: format!("cannot bring the schema up to date: {e}"),
    };
    // IMMEDIATE: one process migrates at a time; the others wait, then find it done.
    let tx = conn
        .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)
        .map_err(err)?;
    tx.execute_batch(&spell(SCHEMA_TABLE, Dialect::Sqlite))
        .map_err(err)?;
    let current: i64 = tx
        .query_row(
            "SELECT COALESCE(MAX(version), 0) FROM clem_schema",
            [],
            |r| r.get(0),
        )
        .map_err(err)?;
    if current > LATEST_VERSION {
        return Err(RecordsError::NewerSchema {
            location: shown.to_owned(),
            found: current,
            known: LATEST_VERSION,
        });
    }
    let now = time::now_utc();
    for v in current..target {
        for statement in MIGRATIONS[v as usize] {
            tx.execute_batch(&spell(statement, Dialect::Sqlite))
                .map_err(err)?;
        }
        tx.execute(
            "INSERT INTO clem_schema (version, applied_at) VALUES (?1, ?2)",
            rusqlite::params![v + 1, now],
        )
        .map_err(err)?;
    }
    let version = current.max(target);
    tx.execute_batch(&format!(
        "PRAGMA user_version = {version}; PRAGMA application_id = {APPLICATION_ID};"
    ))
    .map_err(err)?;
    tx.commit().map_err(err)
}

// ---- PostgreSQL ----------------------------------------------------------------------------

fn open_postgres(url: &str, shown: &str, target: i64) -> Result<postgres::Client, RecordsError> {
    let mut client =
        postgres::Client::connect(url, postgres::NoTls).map_err(|e| RecordsError::Open {
            location: shown.to_owned(),
            reason: pg_reason(&e),
        })?;
    let err = |e: postgres::Error| RecordsError::Write {
        location: shown.to_owned(),
        reason: format!("cannot bring the schema up to date: {}", pg_reason(&e)),
    };
    // Everything below is one transaction: a refusal rolls back to what was there.
    let mut tx = client.transaction().map_err(err)?;
    tx.execute("SELECT pg_advisory_xact_lock($1)", &[&ADVISORY_KEY])
        .map_err(err)?;
    let exists = |tx: &mut postgres::Transaction, table: &str| -> Result<bool, postgres::Error> {
        let n: i64 = tx
            .query_one(
                "SELECT COUNT(*) FROM information_schema.tables \
                 WHERE table_schema = current_schema() AND table_name = $1",
                &[&table],
            )?
            .try_get(0)?;
        Ok(n > 0)
    };
    let has_schema = exists(&mut tx, "clem_schema").map_err(err)?;
    if !has_schema && exists(&mut tx, "procedures").map_err(err)? {
        return Err(RecordsError::NotClem {
            location: shown.to_owned(),
            reason: "it has a table named procedures but no clem_schema".to_owned(),
        });
    }
    tx.batch_execute(&spell(SCHEMA_TABLE, Dialect::Postgres))
        .map_err(err)?;
    let current: i64 = tx
        .query_one("SELECT COALESCE(MAX(version), 0) FROM clem_schema", &[])
        .and_then(|r| r.try_get(0))
        .map_err(err)?;
    if current > LATEST_VERSION {
        return Err(RecordsError::NewerSchema {
            location: shown.to_owned(),
            found: current,
            known: LATEST_VERSION,
        });
    }
    let now = time::now_utc();
    for v in current..target {
        for statement in MIGRATIONS[v as usize] {
            tx.batch_execute(&spell(statement, Dialect::Postgres))
                .map_err(err)?;
        }
        tx.execute(
            "INSERT INTO clem_schema (version, applied_at) VALUES ($1, $2)",
            &[&(v + 1), &now],
        )
        .map_err(err)?;
    }
    tx.commit().map_err(err)?;
    Ok(client)
}
