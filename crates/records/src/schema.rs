/// SQLite's `application_id` of a clem records file: the bytes `"Clem"`.
pub const APPLICATION_ID: i32 = 0x436C_656D;

/// The schema version this build writes (the last migration).
///
/// The records schema and its versioned migrations, one text for both backends (the column
/// types spelt per backend).
///
/// The version applied is kept in the table `clem_schema` (one row per migration applied, with
/// when), on both backends; SQLite files also carry it in `PRAGMA user_version` and carry
/// [`APPLICATION_ID`] in `PRAGMA application_id`, so that a clem database is recognised from
/// its header.
pub const LATEST_VERSION: i64 = 2;

/// Which backend a statement is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dialect {
    /// SQLite.
    Sqlite,
    /// PostgreSQL.
    Postgres,
}

/// The table of applied migrations.
pub const SCHEMA_TABLE: &str = "CREATE TABLE IF NOT EXISTS clem_schema (version {int} NOT NULL PRIMARY KEY, applied_at TEXT NOT NULL)";

/// The migrations, in order: `MIGRATIONS[i]` takes the schema from version `i` to `i + 1`.
///
/// - 1: the first schema: one row per procedure with who, when, where, the outcome,
///   complications, attempts, redirections, time to flashback, depth, score and the log's path.
/// - 2: the device and its model, the parameter sets, the patient, the angles, bone contacts,
///   the session's length, the near misses (closest approach to the artery and the pleura) and
///   the session log itself, compressed.
pub const MIGRATIONS: [&[&str]; 2] = [
    &[
        "CREATE TABLE procedures (
            id {id},
            trainee TEXT NOT NULL,
            started_at TEXT NOT NULL,
            scene TEXT NOT NULL,
            outcome TEXT NOT NULL,
            complications TEXT NOT NULL,
            attempts {int} NOT NULL,
            redirections {int} NOT NULL,
            time_to_flashback_s {real},
            max_depth_mm {real} NOT NULL,
            score {real} NOT NULL,
            log_path TEXT
        )",
        "CREATE INDEX procedures_by_trainee ON procedures (trainee, started_at, id)",
    ],
    &[
        "ALTER TABLE procedures ADD COLUMN patient TEXT",
        "ALTER TABLE procedures ADD COLUMN device TEXT",
        "ALTER TABLE procedures ADD COLUMN device_model TEXT",
        "ALTER TABLE procedures ADD COLUMN params TEXT",
        "ALTER TABLE procedures ADD COLUMN angle_to_skin_deg {real}",
        "ALTER TABLE procedures ADD COLUMN angle_to_notch_deg {real}",
        "ALTER TABLE procedures ADD COLUMN bone_contacts {int}",
        "ALTER TABLE procedures ADD COLUMN duration_s {real}",
        "ALTER TABLE procedures ADD COLUMN closest_artery_mm {real}",
        "ALTER TABLE procedures ADD COLUMN closest_pleura_mm {real}",
        "ALTER TABLE procedures ADD COLUMN log_gz {blob}",
        "ALTER TABLE procedures ADD COLUMN clem_version TEXT",
    ],
];

/// `statement` with its column types spelt for `dialect`.
pub fn spell(statement: &str, dialect: Dialect) -> String {
    let (id, int, real, blob) = match dialect {
        Dialect::Sqlite => (
            "INTEGER PRIMARY KEY AUTOINCREMENT",
            "INTEGER",
            "REAL",
            "BLOB",
        ),
        Dialect::Postgres => (
            "BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY",
            "BIGINT",
            "DOUBLE PRECISION",
            "BYTEA",
        ),
    };
    statement
        .replace("{id}", id)
        .replace("{int}", int)
        .replace("{real}", real)
        .replace("{blob}", blob)
}
