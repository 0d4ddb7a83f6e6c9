//! What a headless run sets up around its session and takes down at the end, whichever clock
//! runs the servo ([`crate::run_headless`] and [`crate::run_driven`] on the real servo
//! thread, [`crate::run_simulated`] on a simulated one): the session mapped for the device, its
//! field, the skin view, the recorder, the force trace, the safety log and the frame count.

use crate::SimError;
use crate::field::{SessionField, SessionView, session_field};
use crate::headless::{HeadlessOptions, RECORD_CHANNEL, RunResult, TraceSummary, config_text};
use crate::mapping::HapticMapping;
use crate::record::{Header, LOG_VERSION, Record, Recorder};
use crate::session::{Session, SessionConfig, Snapshot};
use crate::skin_view::SkinView;
use crate::trace::{TraceFile, Tracer, trace_channel};
use clem_anatomy::Scene;
use clem_haptics::{Capabilities, SafetyLog, ServoState, ServoStats};
use crossbeam_channel::Sender;
use std::time::Instant;

/// One headless run's session and everything around it.
pub(crate) struct HeadlessRun {
    /// The session's snapshots.
    pub view: SessionView,
    skin: SkinView,
    mapping: HapticMapping,
    recorder: Option<Recorder>,
    summary: Sender<serde_json::Value>,
    /// A sender of the recorder's channel, to see how full it is (dropped at the end).
    records: Sender<Record>,
    trace: Option<(TraceFile, Tracer)>,
    trace_failed: Option<SimError>,
    safety: SafetyLog,
    frames: u64,
    deform_us: Vec<f64>,
}

impl HeadlessRun {
    /// The session on `scene` with `config`, its forces mapped for a device of `capabilities`,
    /// with the log and the trace of `options`; returns the field for the servo.
    pub fn start(
        scene: &Scene,
        config: SessionConfig,
        capabilities: Capabilities,
        options: &HeadlessOptions,
    ) -> Result<(Self, SessionField), SimError> {
        let config = SessionConfig {
            device: capabilities,
            ..config
        };
        let mechanics = config.skin.clone();
        let header = Header {
            version: LOG_VERSION,
            scene: options.scene_label.clone(),
            config: config_text(&config),
        };
        let session = Session::new(scene, config)?;
        let mapping = session.mapping().clone();
        let skin = SkinView::new(&scene.skin()?.mesh, mechanics)?;
        let (records, records_rx) = crossbeam_channel::bounded::<Record>(RECORD_CHANNEL);
        let (summary, summary_rx) = crossbeam_channel::bounded(1);
        let recorder = match &options.log {
            Some(path) => Some(Recorder::start(path, &header, records_rx, summary_rx)?),
            None => None,
        };
        let (mut field, view) = session_field(session, recorder.as_ref().map(|_| records.clone()));
        if let Some(r) = &recorder {
            field.watch_recorder(r.failure_flag());
        }
        let trace = match &options.trace {
            Some(path) => {
                let file = TraceFile::create(path)?;
                let (facts, tracer) = trace_channel();
                field.trace_to(facts);
                Some((file, tracer))
            }
            None => None,
        };
        let run = Self {
            view,
            skin,
            mapping,
            recorder,
            summary,
            records,
            trace,
            trace_failed: None,
            safety: SafetyLog::new(),
            frames: 0,
            deform_us: Vec::new(),
        };
        Ok((run, field))
    }

    /// Takes one servo tick's state: the safety log and the trace's row (after a failed trace
    /// write nothing more is written, and [`Self::failed`] says so).
    pub fn observe(&mut self, state: &ServoState) {
        self.safety.observe(state);
        let Some((file, tracer)) = &mut self.trace else {
            return;
        };
        if let Err(e) = file.write(&tracer.row(state)) {
            self.trace = None;
            self.trace_failed.get_or_insert(e);
        }
    }

    /// Whether writing the log or the trace has failed (the run should stop).
    pub fn failed(&self) -> bool {
        self.trace_failed.is_some() || self.recording_failed()
    }

    /// Whether writing the log has failed.
    pub fn recording_failed(&self) -> bool {
        self.recorder.as_ref().is_some_and(Recorder::failed)
    }

    /// Records waiting in the recorder's channel.
    pub fn backlog(&self) -> usize {
        self.records.len()
    }

    /// One frame: the skin deformed for the latest snapshot (timed), which is returned.
    pub fn frame(&mut self) -> Result<Snapshot, SimError> {
        let snapshot = self.view.latest();
        let t = Instant::now();
        self.skin.update(&snapshot)?;
        self.deform_us.push(t.elapsed().as_secs_f64() * 1e6);
        self.frames += 1;
        Ok(snapshot)
    }

    /// Ends the run once the field is dropped: the summary to the recorder, the log and the
    /// trace closed, the result with the servo's `servo` figures.
    pub fn finish(self, servo: ServoStats, realtime_priority: bool) -> Result<RunResult, SimError> {
        let Self {
            mut view,
            mapping,
            recorder,
            summary,
            records,
            trace,
            trace_failed,
            safety,
            frames,
            mut deform_us,
            ..
        } = self;
        // With the field gone, this is the last record sender: the recorder's records end.
        drop(records);
        let metrics = view.latest().metrics;
        let log = match recorder {
            Some(recorder) => {
                let path = recorder.path().to_path_buf();
                // The recorder waits for this after the last record (a failed one has stopped
                // and takes nothing).
                let _ = summary.send(metrics.to_json());
                drop(summary);
                recorder.finish()?;
                Some(path)
            }
            None => None,
        };
        if let Some(e) = trace_failed {
            return Err(e);
        }
        let trace = match trace {
            Some((file, tracer)) => {
                let (path, rows) = file.finish()?;
                Some(TraceSummary {
                    path,
                    rows,
                    missing_facts: tracer.missing_facts(),
                })
            }
            None => None,
        };
        deform_us.sort_by(f64::total_cmp);
        Ok(RunResult {
            metrics,
            servo,
            safety,
            frames,
            deform_p50_us: deform_us.get(deform_us.len() / 2).copied().unwrap_or(0.0),
            dropped_records: view.dropped_records(),
            log,
            trace,
            realtime_priority,
            mapping,
        })
    }
}
