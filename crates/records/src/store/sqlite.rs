//! The SQLite backend: one file, inspected read-only before anything is written, then
//! opened in WAL mode with a busy timeout so that several processes write it.

use super::migrate::{self, MigrationTx};
use super::row::{self, Cell, ReadRow, Value};
use super::{BUSY_TIMEOUT, Backend};
use crate::RecordsError;
use crate::error::Cause;
use crate::procedure::StoredProcedure;
use crate::schema::{APPLICATION_ID, Dialect, LATEST_VERSION};
use rusqlite::{Connection, OpenFlags, ToSql};
use std::path::Path;

/// Opens the file at `path` (creating it, and its folder, when missing) and brings its
/// schema up to `version`. An existing file is inspected read-only first: one that is not a
/// clem database, is damaged or is from a newer schema is refused and left as it was.
/// `shown` names the database in errors.
pub(super) fn open(path: &Path, shown: &str, version: i64) -> Result<Connection, RecordsError> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_dir() => {
            return Err(RecordsError::Unusable {
                location: shown.to_owned(),
                reason: "a folder, not a database file".to_owned(),
            });
        }
        Ok(m) if m.len() > 0 => inspect(path, shown)?,
        Ok(_) => {}
        Err(_) => create_folder(path, shown)?,
    }
    let mut conn = connect(path, shown)?;
    migrate_file(&mut conn, shown, version)?;
    Ok(conn)
}

/// Creates the folder a new file at `path` goes in.
fn create_folder(path: &Path, shown: &str) -> Result<(), RecordsError> {
    match path.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(folder) => std::fs::create_dir_all(folder).map_err(|source| RecordsError::Folder {
            location: shown.to_owned(),
            folder: folder.to_path_buf(),
            source,
        }),
        None => Ok(()),
    }
}

/// What a SQLite error opening or inspecting `shown` means for the caller.
fn open_error(shown: &str, e: rusqlite::Error) -> RecordsError {
    use rusqlite::ErrorCode;
    let location = shown.to_owned();
    match e.sqlite_error_code() {
        Some(ErrorCode::NotADatabase) => RecordsError::NotClem {
            location,
            reason: "not a SQLite database".to_owned(),
        },
        Some(ErrorCode::DatabaseCorrupt) => RecordsError::Damaged {
            location,
            reason: e.to_string(),
        },
        _ => RecordsError::Open {
            location,
            source: e.into(),
        },
    }
}

/// Checks an existing file read-only: a SQLite database, clem's (or empty), not from a newer
/// schema, its pages intact. Nothing is written.
fn inspect(path: &Path, shown: &str) -> Result<(), RecordsError> {
    let err = |e| open_error(shown, e);
    let conn = Connection::open_with_flags(
        path,
        OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(err)?;
    conn.busy_timeout(BUSY_TIMEOUT).map_err(err)?;
    if check_header(&conn, shown)? {
        check_pages(&conn, shown)?;
    }
    Ok(())
}

/// Refuses a file of another application or from a newer schema; `false` for an empty
/// database (which clem may make its own), `true` for a clem one.
fn check_header(conn: &Connection, shown: &str) -> Result<bool, RecordsError> {
    let application_id: i32 = pragma(conn, shown, "PRAGMA application_id")?;
    let objects: i64 = pragma(conn, shown, "SELECT COUNT(*) FROM sqlite_master")?;
    if application_id != APPLICATION_ID {
        if application_id == 0 && objects == 0 {
            return Ok(false);
        }
        return Err(RecordsError::NotClem {
            location: shown.to_owned(),
            reason: format!(
                "a SQLite database of another application (application_id {application_id:#x}, \
                 {objects} schema objects)"
            ),
        });
    }
    let user_version: i64 = pragma(conn, shown, "PRAGMA user_version")?;
    if user_version > LATEST_VERSION {
        return Err(RecordsError::NewerSchema {
            location: shown.to_owned(),
            found: user_version,
            known: LATEST_VERSION,
        });
    }
    Ok(true)
}

/// The value the one-row, one-column `sql` gives (a pragma, a count) while inspecting.
fn pragma<T: rusqlite::types::FromSql>(
    conn: &Connection,
    shown: &str,
    sql: &str,
) -> Result<T, RecordsError> {
    conn.query_row(sql, [], |r| r.get(0))
        .map_err(|e| open_error(shown, e))
}

/// Refuses a file whose pages SQLite's quick check finds damaged.
fn check_pages(conn: &Connection, shown: &str) -> Result<(), RecordsError> {
    let problems: Vec<String> = conn
        .prepare("PRAGMA quick_check")
        .and_then(|mut stmt| {
            stmt.query_map([], |r| r.get::<_, String>(0))
                .and_then(|rows| rows.collect())
        })
        .map_err(|e| open_error(shown, e))?;
    if problems.first().map(String::as_str) == Some("ok") {
        return Ok(());
    }
    let mut reason = problems.into_iter().take(3).collect::<Vec<_>>().join("; ");
    if reason.is_empty() {
        reason = "the integrity check gave no answer".to_owned();
    }
    Err(RecordsError::Damaged {
        location: shown.to_owned(),
        reason,
    })
}

/// Opens `path` to read and write (creating it): WAL, synchronous commits, the busy timeout.
fn connect(path: &Path, shown: &str) -> Result<Connection, RecordsError> {
    let err = |e| open_error(shown, e);
    let conn = Connection::open_with_flags(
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
    // SQLite answers a journal-mode change with SQLITE_BUSY at once, without the busy
    // handler, when it would have to upgrade a lock another connection also holds (deadlock
    // avoidance): two processes creating the file together meet it (the CLI's two-process
    // test did, one run in a few). The change is retried for the busy timeout.
    let started = std::time::Instant::now();
    let mode: String = loop {
        match conn.query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0)) {
            Err(rusqlite::Error::SqliteFailure(f, _))
                if f.code == rusqlite::ErrorCode::DatabaseBusy
                    && started.elapsed() < BUSY_TIMEOUT =>
            {
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            answer => break answer.map_err(err)?,
        }
    };
    if !mode.eq_ignore_ascii_case("wal") {
        return Err(RecordsError::Unusable {
            location: shown.to_owned(),
            reason: format!("cannot switch to write-ahead logging (journal mode {mode})"),
        });
    }
    conn.execute_batch("PRAGMA synchronous = FULL")
        .map_err(err)?;
    Ok(conn)
}

/// Brings the schema up to `target` in one IMMEDIATE transaction (one process migrates at a
/// time; the others wait, then find it done), and stamps the file's header with the version
/// and clem's application id.
fn migrate_file(conn: &mut Connection, shown: &str, target: i64) -> Result<(), RecordsError> {
    let err = |e: rusqlite::Error| RecordsError::Migrate {
        location: shown.to_owned(),
        source: e.into(),
    };
    let mut tx = conn
        .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)
        .map_err(err)?;
    let version = migrate::migrate(&mut tx, shown, target)?;
    tx.execute_batch(&format!(
        "PRAGMA user_version = {version}; PRAGMA application_id = {APPLICATION_ID};"
    ))
    .map_err(err)?;
    tx.commit().map_err(err)
}

/// `values` as SQLite parameters.
fn params<'a>(values: &'a [Value<'_>]) -> impl rusqlite::Params + 'a {
    rusqlite::params_from_iter(values.iter().map(param))
}

/// `value` as a SQLite parameter.
fn param<'a>(value: &'a Value<'_>) -> &'a dyn ToSql {
    match value {
        Value::Text(v) => v,
        Value::OptText(v) => v,
        Value::Int(v) => v,
        Value::OptInt(v) => v,
        Value::Real(v) => v,
        Value::OptReal(v) => v,
        Value::OptBlob(v) => v,
    }
}

impl MigrationTx for rusqlite::Transaction<'_> {
    const DIALECT: Dialect = Dialect::Sqlite;

    fn run_batch(&mut self, sql: &str) -> Result<(), Cause> {
        Ok(self.execute_batch(sql)?)
    }

    fn run(&mut self, sql: &str, values: &[Value<'_>]) -> Result<(), Cause> {
        self.execute(sql, params(values))?;
        Ok(())
    }

    fn integer(&mut self, sql: &str) -> Result<i64, Cause> {
        Ok(self.query_row(sql, [], |r| r.get(0))?)
    }
}

impl ReadRow for rusqlite::Row<'_> {
    type Error = rusqlite::Error;

    fn column<T: Cell>(&self, name: &str) -> Result<T, rusqlite::Error> {
        self.get(name)
    }
}

impl Backend for Connection {
    fn dialect(&self) -> Dialect {
        Dialect::Sqlite
    }

    fn integer(&mut self, sql: &str) -> Result<i64, Cause> {
        Ok(self.query_row(sql, [], |r| r.get(0))?)
    }

    fn insert(&mut self, sql: &str, values: &[Value<'_>]) -> Result<i64, Cause> {
        self.execute(sql, params(values))?;
        Ok(self.last_insert_rowid())
    }

    fn procedures(
        &mut self,
        sql: &str,
        values: &[Value<'_>],
    ) -> Result<Vec<StoredProcedure>, Cause> {
        let mut stmt = self.prepare(sql)?;
        let rows = stmt.query_map(params(values), |r| row::stored_procedure(r))?;
        Ok(rows.collect::<Result<_, _>>()?)
    }

    fn log(&mut self, sql: &str, id: i64) -> Result<Option<super::StoredLog>, Cause> {
        let mut stmt = self.prepare(sql)?;
        let mut rows = stmt.query_map([id], |r| Ok((r.get(0)?, r.get(1)?)))?;
        Ok(rows.next().transpose()?)
    }

    fn trainees(&mut self, sql: &str) -> Result<Vec<(String, i64)>, Cause> {
        let mut stmt = self.prepare(sql)?;
        let rows = stmt.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))?;
        Ok(rows.collect::<Result<_, _>>()?)
    }
}
