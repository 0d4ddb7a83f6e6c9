//! Training records from a run: the one row a finished procedure makes ([`procedure_row`],
//! [`record_procedure`]; `clem sim --headless --trainee` and the window both record through
//! them), and the window's records thread ([`RecordsWorker`]) that writes those rows and reads
//! a trainee's history off the frame loop.
//!
//! The window's procedure runs from the start of a session (the window's first, or the one
//! New attempt starts) to the first of: its outcome with the needle then out of the skin, New
//! attempt (or applying a parameter set), closing the window. Its session log is written to a
//! temporary file while it runs; at its end the log is closed (with its summary) and the row,
//! with the log compressed into it, is written by the records thread; the temporary file is
//! then removed (kept, and named in the message, when the row could not be written). A
//! procedure in which the needle never went through the skin is not recorded.

use crate::history::HistoryState;
use crate::settings::{Settings, default_settings_path};
use anyhow::{Context, Result};
use clem_records::{Location, Procedure, Records, SessionLog, StoredProcedure};
use clem_sim::{LogTarget, Metrics};
use crossbeam_channel::{Receiver, Sender};
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

/// What the window records and where (`clem sim --trainee NAME --db FILE|URL`).
#[derive(Debug, Clone, PartialEq)]
pub struct RecordsOptions {
    /// The trainee (`--trainee`); `None`: the one the window remembers
    /// (the settings file in the user's configuration folder).
    pub trainee: Option<String>,
    /// The database (`--db`), else `CLEM_DB`, else `$XDG_DATA_HOME/clem/records.sqlite`.
    pub db: Option<String>,
    /// The `--params` file the skin's sets came from, for the row's parameter sets.
    pub params_file: Option<PathBuf>,
    /// The generated patient's seed, when the scene is one.
    pub patient: Option<u64>,
    /// The haptic device as given (`virtual`, `udp:ADDR`, ...).
    pub device: String,
}

impl Default for RecordsOptions {
    fn default() -> Self {
        Self {
            trainee: None,
            db: None,
            params_file: None,
            patient: None,
            device: "virtual".to_owned(),
        }
    }
}

/// Who did a procedure, when, where and how: what a row holds beyond the run's summary.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunInfo {
    /// The trainee.
    pub trainee: String,
    /// When the procedure started, UTC (`clem_records::now_utc`).
    pub started_at: String,
    /// The scene: `builtin` or its folder.
    pub scene: String,
    /// The generated patient's seed, if the scene is one.
    pub patient: Option<u64>,
    /// The haptic device as given (`virtual`, `udp:ADDR`, ...).
    pub device: String,
    /// The device model whose limits the forces were mapped for (`touch`, ...).
    pub device_model: String,
}

/// The row of a finished procedure: `summary` is the run's result (the keys of
/// `clem sim --json`: the metrics, and `params` when known), `log` its session log.
pub fn procedure_row(
    run: &RunInfo,
    summary: &serde_json::Value,
    log: Option<SessionLog>,
) -> Procedure {
    Procedure {
        trainee: run.trainee.clone(),
        started_at: run.started_at.clone(),
        scene: run.scene.clone(),
        patient: run.patient.map(|s| s.to_string()),
        device: Some(run.device.clone()),
        device_model: Some(run.device_model.clone()),
        params: summary.get("params").map(|p| p.to_string()),
        log,
        ..Procedure::from_summary(summary)
    }
}

/// Records a finished procedure at `location`: its row with the session
/// log read from `log` (compressed into the row). `temporary`: the log is a temporary file
/// (its path is not kept in the row, and it is removed once the row is written). Returns the
/// procedure's id.
pub fn record_procedure(
    location: &Location,
    run: &RunInfo,
    summary: &serde_json::Value,
    log: Option<&Path>,
    temporary: bool,
) -> Result<i64> {
    let jsonl = match log {
        Some(path) => Some(
            std::fs::read(path)
                .with_context(|| format!("cannot read the session log {}", path.display()))?,
        ),
        None => None,
    };
    let log_row = jsonl.map(|jsonl| SessionLog {
        path: log.filter(|_| !temporary).map(|p| p.display().to_string()),
        jsonl,
    });
    let procedure = procedure_row(run, summary, log_row);
    let id = Records::open(location).and_then(|mut r| r.record(&procedure))?;
    if temporary && let Some(path) = log {
        let _ = std::fs::remove_file(path);
    }
    Ok(id)
}

/// A procedure the window finished, to record.
#[derive(Debug, Clone, PartialEq)]
pub struct FinishedProcedure {
    /// Who, when, where, how.
    pub run: RunInfo,
    /// The skin's parameter sets (`clem_app::material::params_json`).
    pub params: serde_json::Value,
    /// The closed session log (a temporary file); the summary is read from it.
    pub log: PathBuf,
}

/// What the records thread is asked.
#[derive(Debug)]
enum Request {
    Record(Box<FinishedProcedure>),
    History(String),
    Log(i64),
}

/// What the records thread answers.
#[derive(Debug, Clone, PartialEq)]
pub enum RecordsReply {
    /// A procedure was recorded under this id.
    Recorded {
        /// Its id.
        id: i64,
        /// Its trainee.
        trainee: String,
    },
    /// Something could not be written or read: one line saying what and where.
    Failed(String),
    /// A trainee's procedures, oldest first.
    History {
        /// The trainee.
        trainee: String,
        /// Their procedures.
        procedures: Vec<StoredProcedure>,
    },
    /// A stored session log.
    Log {
        /// The procedure's id.
        id: i64,
        /// The log's text (JSON Lines).
        jsonl: Vec<u8>,
    },
}

/// The window's records thread: rows written and histories read in the order asked, off the
/// frame loop (a slow or failing database never stalls a frame or the servo).
#[derive(Debug)]
pub struct RecordsWorker {
    location: Location,
    requests: Option<Sender<Request>>,
    replies: Receiver<RecordsReply>,
    thread: Option<JoinHandle<()>>,
}

impl RecordsWorker {
    /// Starts the thread for the database at `location` (opened on first use; a database that
    /// cannot be opened answers [`RecordsReply::Failed`]).
    pub fn start(location: Location) -> Result<Self> {
        let (requests, rx) = crossbeam_channel::unbounded::<Request>();
        let (tx, replies) = crossbeam_channel::unbounded();
        let at = location.clone();
        let thread = std::thread::Builder::new()
            .name("clem-records".to_owned())
            .spawn(move || {
                for request in rx {
                    if tx.send(answer(&at, request)).is_err() {
                        return;
                    }
                }
            })
            .context("cannot start the records thread")?;
        Ok(Self {
            location,
            requests: Some(requests),
            replies,
            thread: Some(thread),
        })
    }

    /// Where the records go.
    pub fn location(&self) -> &Location {
        &self.location
    }

    fn send(&self, request: Request) {
        if let Some(tx) = &self.requests {
            // The thread only ends when this sender is dropped.
            let _ = tx.send(request);
        }
    }

    /// Records `procedure` (answered by [`RecordsReply::Recorded`] or `Failed`).
    pub fn record(&self, procedure: FinishedProcedure) {
        self.send(Request::Record(Box::new(procedure)));
    }

    /// Reads `trainee`'s procedures (answered by [`RecordsReply::History`]).
    pub fn history(&self, trainee: &str) {
        self.send(Request::History(trainee.to_owned()));
    }

    /// Reads procedure `id`'s session log (answered by [`RecordsReply::Log`]).
    pub fn log(&self, id: i64) {
        self.send(Request::Log(id));
    }

    /// The answers so far.
    pub fn poll(&self) -> Vec<RecordsReply> {
        self.replies.try_iter().collect()
    }

    /// Waits until everything asked is done (the window closing); returns the last answers.
    pub fn finish(mut self) -> Vec<RecordsReply> {
        self.requests = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.replies.try_iter().collect()
    }
}

/// The records thread's answer to one request.
fn answer(location: &Location, request: Request) -> RecordsReply {
    let failed = |what: &str, e: anyhow::Error| RecordsReply::Failed(format!("{what}: {e:#}"));
    match request {
        Request::Record(p) => match record_finished(location, &p) {
            Ok(id) => RecordsReply::Recorded {
                id,
                trainee: p.run.trainee.clone(),
            },
            Err(e) => failed(
                &format!(
                    "procedure of {} not recorded in {} (its session log is kept at {})",
                    p.run.trainee,
                    location.display(),
                    p.log.display()
                ),
                e,
            ),
        },
        Request::History(trainee) => {
            match Records::open(location).and_then(|mut r| r.learning_curve(&trainee)) {
                Ok(procedures) => RecordsReply::History {
                    trainee,
                    procedures,
                },
                Err(e) => failed("cannot read the records", e.into()),
            }
        }
        Request::Log(id) => match Records::open(location).and_then(|mut r| r.log(id)) {
            Ok(Some(log)) => RecordsReply::Log {
                id,
                jsonl: log.jsonl,
            },
            Ok(None) => RecordsReply::Failed(format!(
                "procedure {id}: no session log was stored with it, nothing to replay"
            )),
            Err(e) => failed(&format!("cannot read procedure {id}'s log"), e.into()),
        },
    }
}

/// Records a procedure the window finished: the summary read from its closed log, the
/// parameter sets added, through [`record_procedure`] as a headless run does.
pub fn record_finished(location: &Location, p: &FinishedProcedure) -> Result<i64> {
    let log = clem_sim::read_log(&p.log)?;
    let mut summary = log.summary.with_context(|| {
        format!(
            "the session log {} has no summary (it was not closed)",
            p.log.display()
        )
    })?;
    summary["params"] = p.params.clone();
    record_procedure(location, &p.run, &summary, Some(&p.log), true)
}

/// The window's record keeping: the trainee, the current procedure's log, the records thread,
/// and what the history section shows ([`HistoryState`]).
#[derive(Debug)]
pub struct WindowRecords {
    worker: Option<RecordsWorker>,
    /// The row's who-where-how; its trainee is set at each procedure's end.
    run: RunInfo,
    params: serde_json::Value,
    settings_path: Option<PathBuf>,
    scene_label: String,
    /// The procedure running now: its log and when it started.
    current: Option<(PathBuf, String)>,
    /// The next procedure's, named before the restart that starts it.
    pending: Option<(PathBuf, String)>,
    logs_started: u32,
}

impl WindowRecords {
    /// The records of a window on `scene_label` (`builtin` or its folder): the trainee from
    /// `options` or the settings file, the records thread started on the database, the
    /// trainee's history asked for. Problems (settings unreadable, no thread) are shown in
    /// `history`'s message; the window runs on.
    pub fn start(
        options: &RecordsOptions,
        params: serde_json::Value,
        scene_label: &str,
        device_model: &str,
        history: &mut HistoryState,
    ) -> Self {
        let settings_path = default_settings_path();
        let settings = settings_path
            .as_ref()
            .map_err(|e| anyhow::anyhow!("{e:#}"))
            .and_then(|p| Settings::load(p));
        let remembered = match settings {
            Ok(s) => s.trainee,
            Err(e) => {
                history.message = Some((format!("{e:#}"), true));
                None
            }
        };
        let trainee = options
            .trainee
            .clone()
            .or(remembered)
            .unwrap_or_default()
            .trim()
            .to_owned();
        let worker = Location::resolve(options.db.as_deref())
            .map_err(anyhow::Error::from)
            .and_then(RecordsWorker::start);
        let worker = match worker {
            Ok(w) => {
                history.db = w.location().display();
                Some(w)
            }
            Err(e) => {
                history.message = Some((format!("not recording: {e:#}"), true));
                None
            }
        };
        let mut records = Self {
            worker,
            run: RunInfo {
                trainee: String::new(),
                started_at: String::new(),
                scene: scene_label.to_owned(),
                patient: options.patient,
                device: options.device.clone(),
                device_model: device_model.to_owned(),
            },
            params,
            settings_path: settings_path.ok(),
            scene_label: scene_label.to_owned(),
            current: None,
            pending: None,
            logs_started: 0,
        };
        history.trainee_edit = trainee.clone();
        records.set_trainee(&trainee, history, options.trainee.is_some());
        records
    }

    /// The trainee whose procedures are recorded (the settings saved when `remember`).
    fn set_trainee(&mut self, trainee: &str, history: &mut HistoryState, remember: bool) {
        history.trainee = trainee.to_owned();
        history.procedures.clear();
        if remember && let Some(path) = &self.settings_path {
            let saved = Settings {
                trainee: (!trainee.is_empty()).then(|| trainee.to_owned()),
            }
            .save(path);
            if let Err(e) = saved {
                history.message = Some((format!("{e:#}"), true));
            }
        }
        if let Some(w) = &self.worker
            && !trainee.is_empty()
        {
            w.history(trainee);
        }
    }

    /// The trainee field was edited: its name is recorded and shown from now on, and
    /// remembered.
    pub fn trainee_changed(&mut self, history: &mut HistoryState) {
        let trainee = history.trainee_edit.trim().to_owned();
        history.trainee_edit = trainee.clone();
        self.set_trainee(&trainee, history, true);
    }

    /// Where the next procedure's session log goes (a temporary file), noted with its start.
    /// The first one is the window's first session's; each later one is named just before the
    /// restart that ends the current procedure ([`Self::ended`]).
    pub fn next_log(&mut self) -> LogTarget {
        self.logs_started += 1;
        let path = std::env::temp_dir().join(format!(
            "clem-window-{}-{}.jsonl",
            std::process::id(),
            self.logs_started
        ));
        let started = (path.clone(), clem_records::now_utc());
        if self.current.is_none() {
            self.current = Some(started);
        } else {
            self.pending = Some(started);
        }
        LogTarget {
            path,
            scene_label: self.scene_label.clone(),
        }
    }

    /// The current procedure ended with `metrics` (its log closed): recorded when a trainee
    /// is named and the needle went through the skin, else its log removed; the procedure
    /// named by [`Self::next_log`] becomes the current one.
    pub fn ended(&mut self, metrics: &Metrics, history: &mut HistoryState) {
        let Some((log, started_at)) = self.current.take() else {
            return;
        };
        self.current = self.pending.take();
        let worker = self.worker.as_ref().filter(|_| !history.trainee.is_empty());
        match worker {
            Some(w) if metrics.attempts > 0 => {
                w.record(FinishedProcedure {
                    run: RunInfo {
                        trainee: history.trainee.clone(),
                        started_at,
                        ..self.run.clone()
                    },
                    params: self.params.clone(),
                    log,
                });
            }
            _ => {
                let _ = std::fs::remove_file(&log);
            }
        }
    }

    /// Takes the records thread's answers into `history`; returns the session logs asked for
    /// by [`Self::ask_log`], with their procedure's id.
    pub fn poll(&mut self, history: &mut HistoryState) -> Vec<(i64, Vec<u8>)> {
        let Some(w) = &self.worker else {
            return Vec::new();
        };
        let mut logs = Vec::new();
        for reply in w.poll() {
            match reply {
                RecordsReply::Recorded { id, trainee } => {
                    history.message =
                        Some((format!("procedure {id} of {trainee} recorded"), false));
                    if trainee == history.trainee {
                        w.history(&trainee);
                    }
                }
                RecordsReply::Failed(message) => history.message = Some((message, true)),
                RecordsReply::History {
                    trainee,
                    procedures,
                } => {
                    if trainee == history.trainee {
                        history.procedures = procedures;
                    }
                }
                RecordsReply::Log { id, jsonl } => logs.push((id, jsonl)),
            }
        }
        logs
    }

    /// Asks for procedure `id`'s session log (it comes back from [`Self::poll`]).
    pub fn ask_log(&self, id: i64) {
        if let Some(w) = &self.worker {
            w.log(id);
        }
    }

    /// The window is closing: the current procedure (its log closed by the caller) ended with
    /// `metrics`; waits for every row to be written and reports failures on stderr.
    pub fn close(mut self, metrics: &Metrics, history: &mut HistoryState) {
        self.ended(metrics, history);
        if let Some(w) = self.worker.take() {
            for reply in w.finish() {
                match reply {
                    RecordsReply::Recorded { id, trainee } => {
                        eprintln!("clem trainer: procedure {id} of {trainee} recorded");
                    }
                    RecordsReply::Failed(message) => eprintln!("clem trainer: {message}"),
                    _ => {}
                }
            }
        }
    }
}
