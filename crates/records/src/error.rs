use std::path::PathBuf;

/// An error of the records database. Every message names the database (a PostgreSQL URL
/// without its password) and what is wrong, on one line. Where a backend, the file system or
/// the compressor failed, its error is kept as the [`source`](std::error::Error::source) (the
/// message repeats its text).
///
/// What can go wrong with a records database, by what the caller can do about it.
#[derive(Debug, thiserror::Error)]
pub enum RecordsError {
    /// The location is neither a file path nor a `postgres://` URL, or no default folder
    /// could be found: give `--db FILE|URL` or set `CLEM_DB`.
    #[error("{0}")]
    Location(String),
    /// The file or database holds something other than clem's records; it was left
    /// untouched. Point `--db` elsewhere.
    #[error("{location}: not a clem records database ({reason}); it was left untouched")]
    NotClem {
        /// The database.
        location: String,
        /// What was found instead.
        reason: String,
    },
    /// The database was written by a newer clem; it was left untouched. Use that clem.
    #[error(
        "{location}: written by a newer clem (records schema {found}, this clem knows up to \
         {known}); it was left untouched"
    )]
    NewerSchema {
        /// The database.
        location: String,
        /// Its schema version.
        found: i64,
        /// The newest this build knows.
        known: i64,
    },
    /// The file is a clem (or SQLite) database whose pages are damaged; it was left
    /// untouched. Restore it from a backup.
    #[error("{location}: the database is damaged ({reason}); it was left untouched")]
    Damaged {
        /// The database.
        location: String,
        /// What SQLite found (its integrity check, or its refusal of a malformed file).
        reason: String,
    },
    /// The database could not be opened or reached (a file that cannot be opened, no server,
    /// a refused login).
    #[error("cannot open the records database {location}: {source}")]
    Open {
        /// The database.
        location: String,
        /// The backend's error.
        #[source]
        source: Cause,
    },
    /// The location cannot hold a records database (it is a folder, or its file system
    /// refuses SQLite's write-ahead log): point `--db` elsewhere.
    #[error("cannot open the records database {location}: {reason}")]
    Unusable {
        /// The database.
        location: String,
        /// Why it cannot be used.
        reason: String,
    },
    /// The folder of a new database file could not be created.
    #[error(
        "cannot open the records database {location}: cannot create the folder {}: {source}",
        .folder.display()
    )]
    Folder {
        /// The database.
        location: String,
        /// The folder.
        folder: PathBuf,
        /// The file system's error.
        #[source]
        source: std::io::Error,
    },
    /// The schema could not be brought up to date (a read-only file, a login without the
    /// right to create tables); the migration was rolled back as a whole.
    #[error(
        "cannot record the procedure in {location}: cannot bring the schema up to date: {source}"
    )]
    Migrate {
        /// The database.
        location: String,
        /// The backend's error.
        #[source]
        source: Cause,
    },
    /// A procedure could not be written (a full disk, a read-only file, a server gone):
    /// recording has stopped; the procedure is not in the database.
    #[error("cannot record the procedure in {location}: {source}")]
    Write {
        /// The database.
        location: String,
        /// The backend's (or the compressor's) error.
        #[source]
        source: Cause,
    },
    /// A query failed.
    #[error("cannot read the records database {location}: {source}")]
    Read {
        /// The database.
        location: String,
        /// The backend's error.
        #[source]
        source: Cause,
    },
    /// A stored session log could not be decompressed.
    #[error("{location}: procedure {id}: the stored session log is unreadable: {source}")]
    Log {
        /// The database.
        location: String,
        /// The procedure.
        id: i64,
        /// The decompressor's error.
        #[source]
        source: std::io::Error,
    },
    /// A value given by the caller is out of range (a date, a CUSUM rate).
    #[error("{0}")]
    Invalid(String),
}

/// The error beneath a [`RecordsError`] that could not open, read or write: the backend's or
/// the compressor's, as it came.
#[derive(Debug, thiserror::Error)]
pub enum Cause {
    /// SQLite's.
    #[error(transparent)]
    Sqlite(#[from] rusqlite::Error),
    /// PostgreSQL's: shown as the server's message when the server sent one (the client's own
    /// message says only "db error"), else as the client's with its cause.
    #[error("{}", server_message(.0))]
    Postgres(#[from] postgres::Error),
    /// The compressor's (a session log that could not be gzipped).
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

/// `e` as one line: the server's message, or the client's with its cause.
fn server_message(e: &postgres::Error) -> String {
    match e.as_db_error() {
        Some(db) => db.message().to_owned(),
        None => match std::error::Error::source(e) {
            Some(cause) => format!("{e}: {cause}"),
            None => e.to_string(),
        },
    }
}
