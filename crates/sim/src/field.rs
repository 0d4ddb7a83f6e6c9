use crate::record::{Record, TickRecord};
use crate::session::{Session, Snapshot};
use crate::trace::TickFacts;
use clem_geom::DVec3;
use clem_haptics::{ForceField, SlotReader, SlotWriter, ToolState, slot};
use crossbeam_channel::Sender;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// The servo-side half.
///
/// The session as the servo's force field: it runs the session every tick on the servo
/// thread, publishes the latest [`Snapshot`] for the frame thread through a lock-free slot, and
/// hands every tick and event to the recorder through a bounded channel (never blocking:
/// records that do not fit are counted as dropped).
pub struct SessionField {
    session: Session,
    snapshot: SlotWriter<Snapshot>,
    records: Option<Sender<Record>>,
    dropped: Arc<AtomicU64>,
    abort: Arc<AtomicBool>,
    /// Raised by the recorder when a write to the log failed ([`SessionField::watch_recorder`]).
    recorder_failed: Option<Arc<AtomicBool>>,
    /// Every tick's facts for the force trace ([`SessionField::trace_to`]).
    trace: Option<Sender<TickFacts>>,
}

impl std::fmt::Debug for SessionField {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SessionField")
            .field("snapshot", self.session.snapshot())
            .finish_non_exhaustive()
    }
}

/// The frame-thread half: the latest snapshot, the dropped-record count, and the abort switch.
#[derive(Debug)]
pub struct SessionView {
    snapshot: SlotReader<Snapshot>,
    dropped: Arc<AtomicU64>,
    abort: Arc<AtomicBool>,
}

impl SessionView {
    /// The latest snapshot (lock-free).
    pub fn latest(&mut self) -> Snapshot {
        *self.snapshot.read()
    }

    /// Records the recorder could not take (a replay of the log would then differ).
    pub fn dropped_records(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Marks the session as aborted (the outcome becomes `aborted` unless a target or a
    /// complication was reached); seen by the servo on its next tick.
    pub fn abort(&self) {
        self.abort.store(true, Ordering::Relaxed);
    }
}

/// Splits a session into the servo's force field and the frame thread's view. `records`
/// receives every tick and event when given.
pub fn session_field(
    session: Session,
    records: Option<Sender<Record>>,
) -> (SessionField, SessionView) {
    let (writer, reader) = slot(*session.snapshot());
    let dropped = Arc::new(AtomicU64::new(0));
    let abort = Arc::new(AtomicBool::new(false));
    (
        SessionField {
            session,
            snapshot: writer,
            records,
            dropped: Arc::clone(&dropped),
            abort: Arc::clone(&abort),
            recorder_failed: None,
            trace: None,
        },
        SessionView {
            snapshot: reader,
            dropped,
            abort,
        },
    )
}

impl SessionField {
    /// Reports stale inputs ([`ForceField::inputs_fresh`] false, so the servo's watchdog ramps
    /// the force to zero) once `failed` is raised: the [`crate::Recorder::failure_flag`] of
    /// the recorder taking this field's records.
    pub fn watch_recorder(&mut self, failed: Arc<AtomicBool>) {
        self.recorder_failed = Some(failed);
    }

    /// Sends every tick's [`TickFacts`] to `facts` (a [`crate::trace::trace_channel`]; a tick
    /// that does not fit is left out, and the [`crate::trace::Tracer`] counts it).
    pub fn trace_to(&mut self, facts: Sender<TickFacts>) {
        self.trace = Some(facts);
    }

    fn send(&self, record: Record) {
        if let Some(tx) = &self.records
            && tx.try_send(record).is_err()
        {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

impl ForceField for SessionField {
    fn force(&mut self, tool: &ToolState, dt_s: f64) -> DVec3 {
        if self.abort.load(Ordering::Relaxed) && !self.session.metrics().aborted {
            self.session.abort();
            self.send(Record::Aborted {
                n: self.session.snapshot().tick + 1,
            });
        }
        let out = self.session.tick(tool, dt_s);
        let snapshot = *self.session.snapshot();
        self.send(Record::Tick(TickRecord {
            n: snapshot.tick,
            dt_s,
            tool: *tool,
            force_n: out.force_n,
        }));
        if let Some(tx) = &self.trace {
            let _ = tx.try_send(TickFacts::new(tool, &snapshot, out.event));
        }
        if let Some(event) = out.event {
            self.send(Record::Event {
                t_s: snapshot.time_s,
                event,
            });
        }
        self.snapshot.write(snapshot);
        out.force_n
    }

    fn restart_contact(&mut self) {
        self.session.restart_contact();
        self.send(Record::ContactRestart {
            n: self.session.snapshot().tick + 1,
        });
    }

    /// False once the recorder watched by [`SessionField::watch_recorder`] failed.
    fn inputs_fresh(&self) -> bool {
        self.recorder_failed
            .as_ref()
            .is_none_or(|failed| !failed.load(Ordering::Acquire))
    }
}
