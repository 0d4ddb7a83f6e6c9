//! Bringing a database's schema up to a version, the same steps on both backends: create
//! `clem_schema` when missing, refuse a newer schema, apply [`MIGRATIONS`] in order, each
//! recorded with when, all inside the caller's transaction.

use super::row::{Value, placeholder};
use crate::RecordsError;
use crate::error::Cause;
use crate::schema::{Dialect, LATEST_VERSION, MIGRATIONS, SCHEMA_TABLE, spell};
use crate::time;

/// The query of the schema version a database is at (0 before the first migration).
pub(super) const VERSION_SQL: &str = "SELECT COALESCE(MAX(version), 0) FROM clem_schema";

/// A transaction of either backend, as the migrations use it.
pub(super) trait MigrationTx {
    /// The backend's dialect.
    const DIALECT: Dialect;
    /// Runs `sql`, one or more statements without parameters.
    fn run_batch(&mut self, sql: &str) -> Result<(), Cause>;
    /// Runs the one statement `sql` with `params`.
    fn run(&mut self, sql: &str, params: &[Value<'_>]) -> Result<(), Cause>;
    /// The integer the query `sql` gives (one row, one column).
    fn integer(&mut self, sql: &str) -> Result<i64, Cause>;
}

/// Applies the migrations from the database's version up to `target` in `tx` (not
/// committed: the caller commits) and returns the version the database is at after: the
/// larger of the two. `shown` names the database in errors.
pub(super) fn migrate<T: MigrationTx>(
    tx: &mut T,
    shown: &str,
    target: i64,
) -> Result<i64, RecordsError> {
    let dialect = T::DIALECT;
    let err = |source| RecordsError::Migrate {
        location: shown.to_owned(),
        source,
    };
    tx.run_batch(&spell(SCHEMA_TABLE, dialect)).map_err(err)?;
    let current = tx.integer(VERSION_SQL).map_err(err)?;
    if current > LATEST_VERSION {
        return Err(RecordsError::NewerSchema {
            location: shown.to_owned(),
            found: current,
            known: LATEST_VERSION,
        });
    }
    let applied = format!(
        "INSERT INTO clem_schema (version, applied_at) VALUES ({}, {})",
        placeholder(dialect, 1),
        placeholder(dialect, 2)
    );
    let now = time::now_utc();
    // MIGRATIONS[v - 1] takes the schema to version v.
    for (version, statements) in (1..=target).zip(MIGRATIONS).filter(|(v, _)| *v > current) {
        for statement in statements {
            tx.run_batch(&spell(statement, dialect)).map_err(err)?;
        }
        tx.run(&applied, &[Value::Int(version), Value::Text(&now)])
            .map_err(err)?;
    }
    Ok(current.max(target))
}
