use crate::RecordsError;
use std::path::{Path, PathBuf};

/// The environment variable that overrides the default location (a file path or a URL).
pub const ENV_DB: &str = "CLEM_DB";

/// The file name of the default database, in the data folder's `clem` folder.
pub const DEFAULT_FILE: &str = "records.sqlite";

/// A records database's location.
///
/// Where the records live: a SQLite file, or a PostgreSQL server for a skills lab.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Location {
    /// A SQLite file (created with its folder when missing).
    Sqlite(PathBuf),
    /// A PostgreSQL connection URL (`postgres://` or `postgresql://`).
    Postgres(String),
}

impl Location {
    /// A location as `--db` or `CLEM_DB` give it: a `postgres://` or `postgresql://` URL is a
    /// server, anything else a file path.
    pub fn parse(text: &str) -> Result<Self, RecordsError> {
        let trimmed = text.trim();
        if trimmed.is_empty() {
            return Err(RecordsError::Location(
                "the records database location is empty: give a file path or a postgres:// URL"
                    .to_owned(),
            ));
        }
        let lower = trimmed.to_ascii_lowercase();
        if lower.starts_with("postgres://") || lower.starts_with("postgresql://") {
            Ok(Self::Postgres(trimmed.to_owned()))
        } else if lower.contains("://") {
            Err(RecordsError::Location(format!(
                "{trimmed}: unknown database URL scheme (expected a file path, postgres:// or \
                 postgresql://)"
            )))
        } else {
            Ok(Self::Sqlite(PathBuf::from(text)))
        }
    }

    /// The location to use: `given` (`--db`) if any, else `CLEM_DB` if set and not empty, else
    /// [`default_path`].
    pub fn resolve(given: Option<&str>) -> Result<Self, RecordsError> {
        if let Some(given) = given {
            return Self::parse(given);
        }
        match std::env::var(ENV_DB) {
            Ok(v) if !v.trim().is_empty() => Self::parse(&v),
            _ => Ok(Self::Sqlite(default_path()?)),
        }
    }

    /// The location as messages show it: the path, or the URL without its password.
    pub fn display(&self) -> String {
        match self {
            Self::Sqlite(p) => p.display().to_string(),
            Self::Postgres(url) => redact_password(url),
        }
    }

    /// The file, for a SQLite location.
    pub fn path(&self) -> Option<&Path> {
        match self {
            Self::Sqlite(p) => Some(p),
            Self::Postgres(_) => None,
        }
    }
}

/// The default database: `$XDG_DATA_HOME/clem/records.sqlite`, falling back to
/// `$HOME/.local/share/clem/records.sqlite` on Linux (the platform's data folder elsewhere,
/// as the `dirs` crate finds it).
pub fn default_path() -> Result<PathBuf, RecordsError> {
    dirs::data_dir()
        .map(|d| d.join("clem").join(DEFAULT_FILE))
        .ok_or_else(|| {
            RecordsError::Location(
                "no data folder for the records database (neither XDG_DATA_HOME nor HOME is \
                 set): give --db FILE or set CLEM_DB"
                    .to_owned(),
            )
        })
}

/// `scheme://user:password@host/...` as `scheme://user:***@host/...`.
fn redact_password(url: &str) -> String {
    let Some(scheme_end) = url.find("://") else {
        return url.to_owned();
    };
    let rest = &url[scheme_end + 3..];
    let authority_end = rest.find('/').unwrap_or(rest.len());
    let authority = &rest[..authority_end];
    match (authority.rfind('@'), authority.find(':')) {
        (Some(at), Some(colon)) if colon < at => format!(
            "{}{}:***{}",
            &url[..scheme_end + 3],
            &authority[..colon],
            &rest[at..]
        ),
        _ => url.to_owned(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_and_paths() {
        assert_eq!(
            Location::parse("postgresql://a@h/db").ok(),
            Some(Location::Postgres("postgresql://a@h/db".to_owned()))
        );
        assert_eq!(
            Location::parse("x/records.sqlite").ok(),
            Some(Location::Sqlite(PathBuf::from("x/records.sqlite")))
        );
        assert!(Location::parse("mysql://h/db").is_err());
        assert!(Location::parse(" ").is_err());
        assert_eq!(
            Location::parse("postgres://clem:secret@127.0.0.1:5432/lab")
                .map(|l| l.display())
                .ok(),
            Some("postgres://clem:***@127.0.0.1:5432/lab".to_owned())
        );
    }
}
