mod gzip;
mod migrate;
mod postgres;
mod row;
mod sqlite;

use crate::RecordsError;
use crate::error::Cause;
use crate::location::Location;
use crate::procedure::{Procedure, SessionLog, StoredProcedure};
use crate::schema::{Dialect, LATEST_VERSION};
use row::{Value, Written, placeholder};
use std::time::Duration;

/// How long a writer waits for another's lock before giving up (SQLite's busy timeout; a
/// procedure is one short INSERT, so a wait this long means something is wrong). Chosen.
pub const BUSY_TIMEOUT: Duration = Duration::from_secs(30);

/// Which procedures to read.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Filter {
    /// Only this trainee's.
    pub trainee: Option<String>,
    /// Only those started at or after this bound ([`crate::time::parse_since`]).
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

/// A procedure's stored session log (gzipped, if it has one) and the path it was written to.
type StoredLog = (Option<Vec<u8>>, Option<String>);

/// What each backend does with its connection: run the SQL [`Records`] builds in its
/// [`Dialect`].
trait Backend: Send {
    /// The SQL dialect the backend speaks.
    fn dialect(&self) -> Dialect;
    /// The integer the query `sql` gives (one row, one column).
    fn integer(&mut self, sql: &str) -> Result<i64, Cause>;
    /// Runs the INSERT `sql` of one row with `values`; returns the row's id.
    fn insert(&mut self, sql: &str, values: &[Value<'_>]) -> Result<i64, Cause>;
    /// The procedures the SELECT `sql` ([`row::select_sql`]) gives with `values`.
    fn procedures(
        &mut self,
        sql: &str,
        values: &[Value<'_>],
    ) -> Result<Vec<StoredProcedure>, Cause>;
    /// The log the query `sql` gives for procedure `id`, if there is such a procedure.
    fn log(&mut self, sql: &str, id: i64) -> Result<Option<StoredLog>, Cause>;
    /// The (trainee, count) rows the query `sql` gives.
    fn trainees(&mut self, sql: &str) -> Result<Vec<(String, i64)>, Cause>;
}

/// An open records database.
///
/// The records database over its two backends: a SQLite file (WAL, a busy timeout, checked
/// read-only before anything is written) or a PostgreSQL server (the same schema and
/// migrations, migrations under an advisory lock).
///
/// [`Records`] builds the SQL from one definition of a procedure's row for both (`row`);
/// each backend (`sqlite`, `postgres`) runs it on its connection and brings the schema up
/// to date with the same steps (`migrate`); session logs are stored gzipped (`gzip`).
pub struct Records {
    backend: Box<dyn Backend>,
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
        let backend: Box<dyn Backend> = match location {
            Location::Sqlite(path) => Box::new(sqlite::open(path, &shown, version)?),
            Location::Postgres(url) => Box::new(postgres::open(url, &shown, version)?),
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
        self.backend
            .integer(migrate::VERSION_SQL)
            .map_err(|e| self.read_error(e))
    }

    /// Records `procedure` (its log compressed with gzip into the row) and returns its id.
    /// One statement, so the row is either all there or not at all, whatever happens to the
    /// process afterwards.
    pub fn record(&mut self, procedure: &Procedure) -> Result<i64, RecordsError> {
        let written = Written::new(procedure).map_err(|e| self.write_error(e.into()))?;
        let sql = row::insert_sql(self.backend.dialect());
        self.backend
            .insert(&sql, &written.values())
            .map_err(|e| self.write_error(e))
    }

    /// The procedures `filter` selects, in the order they started (ties by id).
    pub fn list(&mut self, filter: &Filter) -> Result<Vec<StoredProcedure>, RecordsError> {
        let dialect = self.backend.dialect();
        let mut conditions = Vec::new();
        let mut values = Vec::new();
        for (column, op, value) in [
            ("trainee", "=", &filter.trainee),
            ("started_at", ">=", &filter.since),
        ] {
            if let Some(v) = value {
                values.push(Value::Text(v));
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
        let sql = row::select_sql(dialect, &format!("{filter_sql} ORDER BY started_at, id"));
        self.backend
            .procedures(&sql, &values)
            .map_err(|e| self.read_error(e))
    }

    /// One trainee's procedures in order: their learning curve.
    pub fn learning_curve(&mut self, trainee: &str) -> Result<Vec<StoredProcedure>, RecordsError> {
        self.list(&Filter::trainee(trainee))
    }

    /// The procedure `id`, if there is one.
    pub fn get(&mut self, id: i64) -> Result<Option<StoredProcedure>, RecordsError> {
        let dialect = self.backend.dialect();
        let sql = row::select_sql(dialect, &format!(" WHERE id = {}", id_parameter(dialect)));
        self.backend
            .procedures(&sql, &[Value::Int(id)])
            .map(|rows| rows.into_iter().next())
            .map_err(|e| self.read_error(e))
    }

    /// The session log stored with procedure `id` (decompressed), if it has one.
    pub fn log(&mut self, id: i64) -> Result<Option<SessionLog>, RecordsError> {
        let sql = format!(
            "SELECT log_gz, log_path FROM procedures WHERE id = {}",
            id_parameter(self.backend.dialect())
        );
        let found = self.backend.log(&sql, id).map_err(|e| self.read_error(e))?;
        let Some((Some(gz), path)) = found else {
            return Ok(None);
        };
        let jsonl = gzip::gunzip(&gz).map_err(|source| RecordsError::Log {
            location: self.location.display(),
            id,
            source,
        })?;
        Ok(Some(SessionLog { path, jsonl }))
    }

    /// The trainees with their number of procedures, by name.
    pub fn trainees(&mut self) -> Result<Vec<(String, u64)>, RecordsError> {
        let sql = "SELECT trainee, COUNT(*) FROM procedures GROUP BY trainee ORDER BY trainee";
        let rows = self.backend.trainees(sql).map_err(|e| self.read_error(e))?;
        Ok(rows
            .into_iter()
            .map(|(t, n)| (t, u64::try_from(n).unwrap_or(0)))
            .collect())
    }

    /// A failed query of this database.
    fn read_error(&self, source: Cause) -> RecordsError {
        RecordsError::Read {
            location: self.location.display(),
            source,
        }
    }

    /// A failed write to this database.
    fn write_error(&self, source: Cause) -> RecordsError {
        RecordsError::Write {
            location: self.location.display(),
            source,
        }
    }
}

/// The parameter of a procedure's id in `dialect`.
fn id_parameter(dialect: Dialect) -> &'static str {
    match dialect {
        Dialect::Sqlite => "?1",
        Dialect::Postgres => "$1::BIGINT",
    }
}
