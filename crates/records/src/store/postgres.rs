//! The PostgreSQL backend: a skills lab's shared server, the same schema as a file, its
//! migrations serialised by an advisory lock.

use super::migrate::{self, MigrationTx};
use super::row::{self, Cell, ReadRow, Value};
use super::{Backend, StoredLog};
use crate::RecordsError;
use crate::error::Cause;
use crate::procedure::StoredProcedure;
use crate::schema::{APPLICATION_ID, Dialect};
use postgres::types::ToSql;
use postgres::{Client, NoTls};

/// The advisory lock key that serialises migrations (the bytes `"Clem"`).
const ADVISORY_KEY: i64 = APPLICATION_ID as i64;

/// Connects to the server at `url` and brings the schema up to `target`. A database with a
/// `procedures` table that is not clem's, or from a newer schema, is refused and left as it
/// was. `shown` names the database in errors.
pub(super) fn open(url: &str, shown: &str, target: i64) -> Result<Client, RecordsError> {
    let mut client = Client::connect(url, NoTls).map_err(|e| RecordsError::Open {
        location: shown.to_owned(),
        source: e.into(),
    })?;
    migrate_locked(&mut client, shown, target)?;
    Ok(client)
}

/// Brings the schema up to `target` in one transaction under the advisory lock (a refusal
/// rolls back to what was there).
fn migrate_locked(client: &mut Client, shown: &str, target: i64) -> Result<(), RecordsError> {
    let err = |e: postgres::Error| RecordsError::Migrate {
        location: shown.to_owned(),
        source: e.into(),
    };
    let mut tx = client.transaction().map_err(err)?;
    tx.execute("SELECT pg_advisory_xact_lock($1)", &[&ADVISORY_KEY])
        .map_err(err)?;
    let has_table = |tx: &mut postgres::Transaction, table: &str| {
        tx.query_one(
            "SELECT COUNT(*) FROM information_schema.tables \
             WHERE table_schema = current_schema() AND table_name = $1",
            &[&table],
        )
        .and_then(|r| r.try_get::<_, i64>(0))
        .map(|n| n > 0)
        .map_err(err)
    };
    if !has_table(&mut tx, "clem_schema")? && has_table(&mut tx, "procedures")? {
        return Err(RecordsError::NotClem {
            location: shown.to_owned(),
            reason: "it has a table named procedures but no clem_schema".to_owned(),
        });
    }
    migrate::migrate(&mut tx, shown, target)?;
    tx.commit().map_err(err)
}

/// `values` as PostgreSQL parameters.
fn params<'a>(values: &'a [Value<'_>]) -> Vec<&'a (dyn ToSql + Sync)> {
    values.iter().map(param).collect()
}

/// `value` as a PostgreSQL parameter.
fn param<'a>(value: &'a Value<'_>) -> &'a (dyn ToSql + Sync) {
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

impl MigrationTx for postgres::Transaction<'_> {
    const DIALECT: Dialect = Dialect::Postgres;

    fn run_batch(&mut self, sql: &str) -> Result<(), Cause> {
        Ok(self.batch_execute(sql)?)
    }

    fn run(&mut self, sql: &str, values: &[Value<'_>]) -> Result<(), Cause> {
        self.execute(sql, &params(values))?;
        Ok(())
    }

    fn integer(&mut self, sql: &str) -> Result<i64, Cause> {
        Ok(self.query_one(sql, &[])?.try_get(0)?)
    }
}

impl ReadRow for postgres::Row {
    type Error = postgres::Error;

    fn column<T: Cell>(&self, name: &str) -> Result<T, postgres::Error> {
        self.try_get(name)
    }
}

impl Backend for Client {
    fn dialect(&self) -> Dialect {
        Dialect::Postgres
    }

    fn integer(&mut self, sql: &str) -> Result<i64, Cause> {
        Ok(self.query_one(sql, &[])?.try_get(0)?)
    }

    fn insert(&mut self, sql: &str, values: &[Value<'_>]) -> Result<i64, Cause> {
        let row = self.query_one(&format!("{sql} RETURNING id"), &params(values))?;
        Ok(row.try_get(0)?)
    }

    fn procedures(
        &mut self,
        sql: &str,
        values: &[Value<'_>],
    ) -> Result<Vec<StoredProcedure>, Cause> {
        let rows = self.query(sql, &params(values))?;
        Ok(rows
            .iter()
            .map(row::stored_procedure)
            .collect::<Result<_, _>>()?)
    }

    fn log(&mut self, sql: &str, id: i64) -> Result<Option<StoredLog>, Cause> {
        let rows = self.query(sql, &[&id])?;
        match rows.first() {
            Some(r) => Ok(Some((r.try_get(0)?, r.try_get(1)?))),
            None => Ok(None),
        }
    }

    fn trainees(&mut self, sql: &str) -> Result<Vec<(String, i64)>, Cause> {
        let rows = self.query(sql, &[])?;
        Ok(rows
            .iter()
            .map(|r| Ok((r.try_get(0)?, r.try_get(1)?)))
            .collect::<Result<_, postgres::Error>>()?)
    }
}
