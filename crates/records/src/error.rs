//! What can go wrong with a records database, by what the caller can do about it.

/// An error of the records database. Every message names the database (a PostgreSQL URL
/// without its password) and what is wrong, on one line.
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
        /// SQLite's integrity check.
        reason: String,
    },
    /// The database could not be opened or reached (a missing folder, no server, a refused
    /// login).
    #[error("cannot open the records database {location}: {reason}")]
    Open {
        /// The database.
        location: String,
        /// The cause.
        reason: String,
    },
    /// A procedure could not be written (a full disk, a read-only file, a server gone):
    /// recording has stopped; the procedure is not in the database.
    #[error("cannot record the procedure in {location}: {reason}")]
    Write {
        /// The database.
        location: String,
        /// The cause.
        reason: String,
    },
    /// A query failed.
    #[error("cannot read the records database {location}: {reason}")]
    Read {
        /// The database.
        location: String,
        /// The cause.
        reason: String,
    },
    /// A stored session log could not be decompressed.
    #[error("{location}: procedure {id}: the stored session log is unreadable: {reason}")]
    Log {
        /// The database.
        location: String,
        /// The procedure.
        id: i64,
        /// The cause.
        reason: String,
    },
    /// A value given by the caller is out of range (a date, a CUSUM rate).
    #[error("{0}")]
    Invalid(String),
}
