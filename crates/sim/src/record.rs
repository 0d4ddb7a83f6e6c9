use crate::SimError;
use crate::needle::NeedleEvent;
use crate::probe::{ProbePlacement, ProbePlane};
use crate::session::SessionConfig;
use clem_geom::DVec3;
use clem_haptics::ToolState;
use crossbeam_channel::{Receiver, RecvTimeoutError};
use glam::DQuat;
use serde::{Deserialize, Serialize};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// The log format's version.
pub const LOG_VERSION: u32 = 2;

/// The longest a record waits in the recorder's buffer before it is written to the file, when
/// records keep coming (the buffer is written whenever the channel is momentarily empty, about
/// every tick at the servo's rate): the longest before a failing write is seen.
pub const FLUSH_EVERY: Duration = Duration::from_millis(20);

/// What identifies the scene and configuration of a recorded session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// [`LOG_VERSION`].
    pub version: u32,
    /// The clem that wrote it (its package version).
    pub clem: String,
    /// `"builtin"` or the scene folder's path.
    pub scene: String,
    /// The session configuration, serialised ([`SessionConfig`]'s fields, JSON object).
    pub config: serde_json::Value,
    /// [`config_hash`] of `config`: a replay needs a configuration with the same hash.
    pub config_hash: String,
}

impl Header {
    /// The header of a log of a session on `scene` with `config`.
    pub fn new(scene: impl Into<String>, config: &SessionConfig) -> Result<Self, SimError> {
        let config = config_json(config)?;
        Ok(Self {
            version: LOG_VERSION,
            clem: env!("CARGO_PKG_VERSION").to_owned(),
            scene: scene.into(),
            config_hash: hash_of(&config),
            config,
        })
    }
}

/// `config` serialised as a JSON object (the source texts of the parameter sets left out: the
/// numbers decide the session).
pub fn config_json(config: &SessionConfig) -> Result<serde_json::Value, SimError> {
    serde_json::to_value(config)
        .map_err(|e| SimError::Config(format!("cannot serialise the session configuration: {e}")))
}

/// The SHA-256 of `config`'s compact JSON text, in hex: what a replay compares.
pub fn config_hash(config: &SessionConfig) -> Result<String, SimError> {
    Ok(hash_of(&config_json(config)?))
}

fn hash_of(config: &serde_json::Value) -> String {
    use sha2::Digest;
    let digest = sha2::Sha256::digest(config.to_string().as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// One servo tick as the session saw it (`Copy`: sent from the servo thread without
/// allocating).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickRecord {
    /// Tick number (from 1).
    pub n: u64,
    /// Time step, s.
    pub dt_s: f64,
    /// The tool state.
    pub tool: ToolState,
    /// The force returned, N.
    pub force_n: DVec3,
}

/// What the servo thread sends to the recorder.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Record {
    /// A tick.
    Tick(TickRecord),
    /// The session was aborted before tick `n`.
    Aborted {
        /// The first tick run as aborted.
        n: u64,
    },
    /// A needle event at session time `t_s`.
    Event {
        /// Session time, s.
        t_s: f64,
        /// The event.
        event: NeedleEvent,
    },
    /// The servo's safety tripped and the session restarted its contact before tick `n`.
    ContactRestart {
        /// The first tick run after the restart.
        n: u64,
    },
    /// The ultrasound probe was placed (sent from the frame side, not the servo).
    Probe(ProbePlacement),
}

#[derive(Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
enum Line {
    Header(Header),
    Tick {
        n: u64,
        dt: f64,
        p: [f64; 3],
        q: [f64; 4],
        v: [f64; 3],
        b: u32,
        f: [f64; 3],
    },
    Event {
        t: f64,
        event: String,
    },
    Aborted {
        n: u64,
    },
    Restart {
        n: u64,
    },
    Probe {
        t: f64,
        at: [f64; 3],
        plane: ProbePlane,
        press: f64,
        tilt: f64,
    },
    Summary(serde_json::Value),
}

/// A short name for an event in the log.
pub fn event_name(e: &NeedleEvent) -> String {
    match e {
        NeedleEvent::SkinContact { .. } => "skin_contact".to_owned(),
        NeedleEvent::SkinPuncture { force_n, .. } => format!("skin_puncture at {force_n:.3} N"),
        NeedleEvent::Entered {
            role,
            depth_mm,
            force_n,
        } => format!(
            "entered {} at {depth_mm:.1} mm, {force_n:.3} N",
            role.name()
        ),
        NeedleEvent::BoneContact { depth_mm } => format!("bone at {depth_mm:.1} mm"),
        NeedleEvent::Redirected { .. } => "redirected".to_owned(),
        NeedleEvent::Withdrawn => "withdrawn".to_owned(),
    }
}

/// Writes records to a JSON Lines file on its own thread.
///
/// Recording a session as JSON Lines, and reading it back for replay.
///
/// One JSON object per line:
/// - `{"kind":"header","version":2,"clem":"0.1.0","scene":"…","config":{…},"config_hash":"…"}`
///   first;
/// - `{"kind":"tick","n":…,"dt":…,"p":[x,y,z],"q":[x,y,z,w],"v":[x,y,z],"b":…,"f":[x,y,z]}`
///   for every servo tick (1 kHz): the tool state the session was given and the force it
///   returned. f64 values are written in the shortest form that reads back to the same bits,
///   so a replay is exact;
/// - `{"kind":"event","t":…,"event":"…"}` for every needle event;
/// - `{"kind":"aborted","n":…}` when the user or the safety layer stopped the session;
/// - `{"kind":"summary",…}` with the metrics when the run ends normally.
///
/// The recorder thread writes to the file whenever it has caught up with the records, and at
/// least every [`FLUSH_EVERY`], so a killed run leaves a log that reads back up to its last
/// complete line ([`read_log`] ignores a torn last line), and a failing write (a full disk) is
/// seen within that time: the thread then stops, raises [`Recorder::failure_flag`] (which
/// [`crate::SessionField::watch_recorder`] turns into stale inputs, so the servo's watchdog
/// ramps the force to zero) and [`Recorder::finish`] returns [`SimError::Recording`] naming the
/// file and the OS's cause.
#[derive(Debug)]
pub struct Recorder {
    thread: Option<std::thread::JoinHandle<Result<u64, SimError>>>,
    path: PathBuf,
    failed: Arc<AtomicBool>,
}

impl Recorder {
    /// Creates `path` (truncating it), writes `header` (a file that cannot take it is an error
    /// here, before anything runs), and starts the thread that writes every record received
    /// from `records` until every sender is gone, then waits for the summary sent on
    /// `summary` (none when its sender is dropped unsent). On the first failed write the thread
    /// raises [`Self::failure_flag`] and stops.
    pub fn start(
        path: &Path,
        header: &Header,
        records: Receiver<Record>,
        summary: Receiver<serde_json::Value>,
    ) -> Result<Self, SimError> {
        let failed = |source: std::io::Error| SimError::Recording {
            path: path.to_path_buf(),
            source,
        };
        let file = std::fs::File::create(path).map_err(failed)?;
        let mut out = std::io::BufWriter::new(file);
        write_line(&mut out, &Line::Header(header.clone())).map_err(failed)?;
        out.flush().map_err(failed)?;
        let flag = Arc::new(AtomicBool::new(false));
        let thread_flag = Arc::clone(&flag);
        let p = path.to_path_buf();
        let thread = std::thread::Builder::new()
            .name("clem-recorder".to_owned())
            .spawn(move || {
                write_loop(&mut out, &records, &summary).map_err(|source| {
                    thread_flag.store(true, Ordering::Release);
                    SimError::Recording { path: p, source }
                })
            })
            .map_err(failed)?;
        Ok(Self {
            thread: Some(thread),
            path: path.to_path_buf(),
            failed: flag,
        })
    }

    /// The log's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether a write to the log failed (the thread has stopped; [`Self::finish`] gives the
    /// error).
    pub fn failed(&self) -> bool {
        self.failed.load(Ordering::Acquire)
    }

    /// The flag raised when a write fails, for the servo side
    /// ([`crate::SessionField::watch_recorder`]).
    pub fn failure_flag(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.failed)
    }

    /// Waits for the thread (after every record sender is dropped and the summary is sent or
    /// its sender dropped): the number of lines written, or the write that failed.
    pub fn finish(mut self) -> Result<u64, SimError> {
        match self.thread.take().map(std::thread::JoinHandle::join) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(SimError::Recording {
                path: self.path.clone(),
                source: std::io::Error::other("the recorder thread panicked"),
            }),
            None => Ok(0),
        }
    }
}

fn write_line(out: &mut impl Write, line: &Line) -> std::io::Result<()> {
    let text = serde_json::to_string(line).map_err(std::io::Error::other)?;
    writeln!(out, "{text}")
}

/// The recorder thread's work: every record, then the summary if one comes; the first write
/// error ends it.
fn write_loop(
    out: &mut std::io::BufWriter<std::fs::File>,
    records: &Receiver<Record>,
    summary: &Receiver<serde_json::Value>,
) -> std::io::Result<u64> {
    let mut lines = 1u64;
    let mut last_flush = Instant::now();
    loop {
        match records.recv_timeout(FLUSH_EVERY) {
            Ok(record) => {
                let line = match record {
                    Record::Tick(t) => Line::Tick {
                        n: t.n,
                        dt: t.dt_s,
                        p: t.tool.position_mm.to_array(),
                        q: t.tool.orientation.to_array(),
                        v: t.tool.velocity_mm_s.unwrap_or(DVec3::ZERO).to_array(),
                        b: t.tool.buttons,
                        f: t.force_n.to_array(),
                    },
                    Record::Event { t_s, event } => Line::Event {
                        t: t_s,
                        event: event_name(&event),
                    },
                    Record::Aborted { n } => Line::Aborted { n },
                    Record::ContactRestart { n } => Line::Restart { n },
                    Record::Probe(p) => Line::Probe {
                        t: p.t_s,
                        at: p.at_mm.to_array(),
                        plane: p.plane,
                        press: p.press_mm,
                        tilt: p.tilt_rad,
                    },
                };
                write_line(out, &line)?;
                lines += 1;
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if records.is_empty() || last_flush.elapsed() >= FLUSH_EVERY {
            out.flush()?;
            last_flush = Instant::now();
        }
    }
    // The run's end: the summary comes after the last record sender is gone (or never, when
    // its sender is dropped unsent).
    if let Ok(s) = summary.recv() {
        write_line(out, &Line::Summary(s))?;
        lines += 1;
    }
    out.flush()?;
    Ok(lines)
}

/// A log read back.
#[derive(Debug, Clone)]
pub struct Log {
    /// Its header.
    pub header: Header,
    /// The ticks, in order: the tool state and the time step.
    pub ticks: Vec<(ToolState, f64)>,
    /// The events, as `(session time, name)`.
    pub events: Vec<(f64, String)>,
    /// The summary, when the run ended normally.
    pub summary: Option<serde_json::Value>,
    /// The tick from which the session ran aborted, if it was.
    pub aborted_at: Option<u64>,
    /// The ticks before which the session restarted its contact (safety trips), in order.
    pub contact_restarts: Vec<u64>,
    /// Whether the last line was torn (a killed run), and skipped.
    pub truncated: bool,
    /// Missing tick numbers (records the recorder could not keep up with).
    pub gaps: u64,
    /// The ultrasound probe's placements, in time order.
    pub probes: Vec<ProbePlacement>,
}

/// Reads a log written by [`Recorder`]; a torn last line is skipped (and reported), a
/// malformed line elsewhere is an error naming the file and line.
pub fn read_log(path: &Path) -> Result<Log, SimError> {
    let bad = |line: usize, what: String| {
        SimError::BadFile(format!("{}: line {line}: {what}", path.display()))
    };
    let unread = |source| SimError::File {
        what: "",
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(unread)?;
    let lines: Vec<String> = std::io::BufReader::new(file)
        .lines()
        .collect::<Result<_, _>>()
        .map_err(unread)?;
    let mut header = None;
    let mut log = Log {
        header: Header {
            version: 0,
            clem: String::new(),
            scene: String::new(),
            config: serde_json::Value::Null,
            config_hash: String::new(),
        },
        ticks: Vec::with_capacity(lines.len()),
        events: Vec::new(),
        summary: None,
        aborted_at: None,
        contact_restarts: Vec::new(),
        truncated: false,
        gaps: 0,
        probes: Vec::new(),
    };
    let mut last_n = 0u64;
    let count = lines.len();
    for (i, text) in lines.iter().enumerate() {
        if text.trim().is_empty() {
            continue;
        }
        let line: Line = match serde_json::from_str(text) {
            Ok(l) => l,
            Err(_) if i + 1 == count => {
                log.truncated = true;
                break;
            }
            Err(e) => return Err(bad(i + 1, e.to_string())),
        };
        match line {
            Line::Header(h) => {
                if h.version != LOG_VERSION {
                    return Err(bad(
                        i + 1,
                        format!("log version {} is not {LOG_VERSION}", h.version),
                    ));
                }
                header = Some(h);
            }
            Line::Tick {
                n,
                dt,
                p,
                q,
                v,
                b,
                f: _,
            } => {
                log.gaps += n.saturating_sub(last_n + 1);
                last_n = n;
                let tool = ToolState {
                    position_mm: DVec3::from_array(p),
                    orientation: DQuat::from_array(q),
                    velocity_mm_s: Some(DVec3::from_array(v)),
                    buttons: b,
                    ..ToolState::default()
                };
                log.ticks.push((tool, dt));
            }
            Line::Event { t, event } => log.events.push((t, event)),
            Line::Aborted { n } => log.aborted_at = Some(n),
            Line::Restart { n } => log.contact_restarts.push(n),
            Line::Probe {
                t,
                at,
                plane,
                press,
                tilt,
            } => log.probes.push(ProbePlacement {
                t_s: t,
                at_mm: DVec3::from_array(at),
                plane,
                press_mm: press,
                tilt_rad: tilt,
            }),
            Line::Summary(s) => log.summary = Some(s),
        }
    }
    log.header =
        header.ok_or_else(|| bad(1, "no header line: not a clem session log".to_owned()))?;
    Ok(log)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> Header {
        Header::new("builtin", &SessionConfig::shipped().unwrap()).unwrap()
    }

    #[test]
    fn the_summary_sent_after_the_last_record_is_kept() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("session.jsonl");
        let (tx, rx) = crossbeam_channel::bounded(4);
        let (summary_tx, summary_rx) = crossbeam_channel::bounded(1);
        let recorder = Recorder::start(&path, &header(), rx, summary_rx).unwrap();
        tx.send(Record::Aborted { n: 7 }).unwrap();
        tx.send(Record::ContactRestart { n: 9 }).unwrap();
        drop(tx);
        // The recorder sees the end of the records long before the summary comes.
        std::thread::sleep(Duration::from_millis(100));
        let summary = serde_json::json!({"outcome": "success"});
        summary_tx.send(summary.clone()).unwrap();
        assert_eq!(recorder.finish().unwrap(), 4);
        let log = read_log(&path).unwrap();
        assert_eq!(log.summary, Some(summary));
        assert_eq!(log.aborted_at, Some(7));
        assert_eq!(log.contact_restarts, [9]);
    }

    #[test]
    fn a_summary_sender_dropped_unsent_ends_the_log_without_one() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("session.jsonl");
        let (tx, rx) = crossbeam_channel::bounded(4);
        let (summary_tx, summary_rx) = crossbeam_channel::bounded(1);
        let recorder = Recorder::start(&path, &header(), rx, summary_rx).unwrap();
        drop(tx);
        drop(summary_tx);
        assert_eq!(recorder.finish().unwrap(), 1);
        assert!(read_log(&path).unwrap().summary.is_none());
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_file_that_cannot_take_the_header_is_refused_at_start() {
        let (_tx, rx) = crossbeam_channel::bounded(4);
        let (_summary_tx, summary_rx) = crossbeam_channel::bounded(1);
        let e = Recorder::start(Path::new("/dev/full"), &header(), rx, summary_rx).unwrap_err();
        assert_eq!(
            e.to_string(),
            "recording to /dev/full failed: No space left on device (os error 28)"
        );
    }
}
