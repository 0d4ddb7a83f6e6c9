//! clem's training records: every procedure a trainee does, kept in a SQLite file (the
//! default, `$XDG_DATA_HOME/clem/records.sqlite`) or in a skills lab's shared PostgreSQL
//! server, with the numbers a supervisor signs competence off on.
//!
//! - [`Location`]: where the records live (`--db FILE|URL`, `CLEM_DB`, the default file).
//! - [`Records`]: open (create, migrate: [`schema`]), [`Records::record`] a [`Procedure`]
//!   (its session log compressed into the row), [`Records::list`] with a [`Filter`],
//!   [`Records::learning_curve`], [`Records::log`].
//! - [`report`]: learning curves, complication rates, the CUSUM of failures (Bolsin &
//!   Colson 2000) and the trend against the first five procedures; [`html`] draws them as a
//!   self-contained page with inline SVG.
//!
//! Guarantees: a procedure is one INSERT (all of it or nothing, whatever happens to the
//! process after); SQLite runs in WAL mode with a busy timeout so several processes write one
//! file; a file that is not a clem database, is damaged, or comes from a newer schema is
//! refused with one line and left byte for byte as it was (it is inspected read-only before
//! anything is written).

pub mod error;
pub mod html;
pub mod location;
pub mod procedure;
pub mod report;
pub mod schema;
pub mod store;
pub mod time;

pub use error::RecordsError;
pub use location::Location;
pub use procedure::{Procedure, SessionLog, StoredProcedure};
pub use report::{CusumParams, Report};
pub use store::{Filter, Records};
