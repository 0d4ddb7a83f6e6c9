//! clem's training records: every procedure a trainee does, kept in a SQLite file (the
//! default, `$XDG_DATA_HOME/clem/records.sqlite`) or in a skills lab's shared PostgreSQL
//! server, with the numbers a supervisor signs competence off on.
//!
//! - [`Location`]: where the records live (`--db FILE|URL`, `CLEM_DB`, the default file).
//! - [`Records`]: open (create, migrate to [`LATEST_VERSION`]), [`Records::record`] a [`Procedure`]
//!   (its session log compressed into the row), [`Records::list`] with a [`Filter`],
//!   [`Records::learning_curve`], [`Records::log`].
//! - [`report`]: learning curves, complication rates, the CUSUM of failures (Bolsin &
//!   Colson 2000) and the trend against the first five procedures; [`report_html`] draws them as a
//!   self-contained page with inline SVG.
//!
//! Guarantees: a procedure is one INSERT (all of it or nothing, whatever happens to the
//! process after); SQLite runs in WAL mode with a busy timeout so several processes write one
//! file; a file that is not a clem database, is damaged, or comes from a newer schema is
//! refused with one line and left byte for byte as it was (it is inspected read-only before
//! anything is written).
//!
//! # Example
//!
//! Two procedures of one trainee in a new SQLite file, read back as their learning curve:
//!
//! ```
//! use clem_records::{Filter, Location, Procedure, Records};
//! use clem_records::report::{CusumParams, Report};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let dir = tempfile::tempdir()?;
//! let location = Location::Sqlite(dir.path().join("records.sqlite"));
//! let mut records = Records::open(&location)?;
//! let first = Procedure {
//!     trainee: "ann".to_owned(),
//!     started_at: "2026-12-01T09:00:00.000Z".to_owned(),
//!     scene: "builtin".to_owned(),
//!     outcome: "arterial_puncture".to_owned(),
//!     complications: vec!["arterial_puncture".to_owned()],
//!     attempts: 2,
//!     max_depth_mm: 42.0,
//!     score: 0.0,
//!     ..Procedure::default()
//! };
//! let second = Procedure {
//!     started_at: "2026-12-02T09:00:00.000Z".to_owned(),
//!     outcome: "success".to_owned(),
//!     complications: Vec::new(),
//!     attempts: 1,
//!     time_to_flashback_s: Some(4.5),
//!     score: 100.0,
//!     ..first.clone()
//! };
//! // Recorded out of order: the curve comes back in the order they started.
//! let id = records.record(&second)?;
//! records.record(&first)?;
//!
//! let curve = records.learning_curve("ann")?;
//! let scores: Vec<f64> = curve.iter().map(|p| p.procedure.score).collect();
//! assert_eq!(scores, [0.0, 100.0]);
//! assert_eq!(curve[1].id, id);
//! assert_eq!(curve[1].procedure, second);
//! assert!(records.learning_curve("bob")?.is_empty());
//!
//! let since = Filter {
//!     since: Some("2026-12-02T00:00:00.000Z".to_owned()),
//!     ..Filter::trainee("ann")
//! };
//! assert_eq!(records.list(&since)?.len(), 1);
//! assert_eq!(records.trainees()?, [("ann".to_owned(), 2)]);
//!
//! // One failure, one success: the CUSUM rises by 1 − s, then falls by s.
//! let report = Report::new("ann", curve, CusumParams::default())?;
//! let s = CusumParams::default().s();
//! assert!((report.cusum[1] - (1.0 - 2.0 * s)).abs() < 1e-12);
//! # Ok(())
//! # }
//! ```

mod error;
mod html;
mod location;
mod procedure;
pub mod report;
mod schema;
mod store;
mod time;

pub use error::{Cause, RecordsError};
pub use html::report_html;
pub use location::{DEFAULT_FILE, ENV_DB, Location, default_path};
pub use procedure::{Procedure, SessionLog, StoredProcedure};
pub use schema::{APPLICATION_ID, LATEST_VERSION};
pub use store::{BUSY_TIMEOUT, Filter, Records};
pub use time::{now_utc, parse_since};
