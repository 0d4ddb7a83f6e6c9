//! Helpers for the records tests: a fresh database per test on each backend, and procedures.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use clem_records::{Location, Procedure};

/// The PostgreSQL server of `.ci/run`, if `CLEM_TEST_PG` names one.
pub fn pg_base() -> Option<String> {
    match std::env::var("CLEM_TEST_PG") {
        Ok(url) if !url.trim().is_empty() => Some(url),
        _ => {
            println!("skipping: CLEM_TEST_PG not set");
            None
        }
    }
}

/// A fresh, empty PostgreSQL database named after the test (dropped and created again), as
/// a location; `None` (the test skips) without `CLEM_TEST_PG`.
pub fn fresh_pg(name: &str) -> Option<Location> {
    let base = pg_base()?;
    let db = format!("clem_test_{name}");
    let mut admin =
        postgres::Client::connect(&base, postgres::NoTls).expect("CLEM_TEST_PG reachable");
    admin
        .batch_execute(&format!("DROP DATABASE IF EXISTS {db} WITH (FORCE)"))
        .unwrap();
    admin
        .batch_execute(&format!("CREATE DATABASE {db}"))
        .unwrap();
    Some(Location::Postgres(with_dbname(&base, &db)))
}

/// `url` with its database name replaced by `db`.
pub fn with_dbname(url: &str, db: &str) -> String {
    let (head, query) = match url.split_once('?') {
        Some((h, q)) => (h, format!("?{q}")),
        None => (url, String::new()),
    };
    let authority_start = head.find("://").map(|i| i + 3).unwrap_or(0);
    let base = match head[authority_start..].find('/') {
        Some(i) => &head[..authority_start + i],
        None => head,
    };
    format!("{base}/{db}{query}")
}

/// A fresh SQLite file in a temporary folder (kept alive by the returned guard).
pub fn fresh_sqlite() -> (tempfile::TempDir, Location) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("records.sqlite");
    (dir, Location::Sqlite(path))
}

/// A procedure of `trainee` started at `started_at` with `outcome` and `score`.
pub fn procedure(trainee: &str, started_at: &str, outcome: &str, score: f64) -> Procedure {
    let complications = match outcome {
        "arterial_puncture" | "pneumothorax" => vec![outcome.to_owned()],
        _ => Vec::new(),
    };
    Procedure {
        trainee: trainee.to_owned(),
        started_at: started_at.to_owned(),
        scene: "builtin".to_owned(),
        outcome: outcome.to_owned(),
        complications,
        attempts: 1,
        max_depth_mm: 40.0,
        time_to_flashback_s: (outcome == "success").then_some(5.0),
        score,
        ..Procedure::default()
    }
}
