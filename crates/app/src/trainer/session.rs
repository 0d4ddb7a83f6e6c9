//! The trainer's glue to clem-sim's `LiveSession`: the panel's actions, a procedure ended
//! and the next started (recorded), the device opened again, the model applied, a recorded
//! procedure replayed.

use super::Trainer;
use crate::device::{DeviceChoice, open_device};
use crate::input::HandDriver;
use crate::panels::PanelAction;
use crate::replay::{REPLAY_SKIN_OPACITY, Replay, read_replay_log};
use anyhow::{Context, Result};
use clem_haptics::HapticDevice;
use clem_sim::{Log, PlaybackDevice};

impl Trainer {
    /// Plays `log` back in place of the device (see [`crate::replay`]): the procedure in
    /// progress ends (and is recorded), the skin turns see-through, the mouse only moves the
    /// camera. New attempt (N) returns to training.
    pub(super) fn start_replay(&mut self, log: &Log, label: String) -> Result<()> {
        let device = PlaybackDevice::new(log, self.device_model.capabilities())?;
        let metrics = self.live.snapshot().metrics;
        self.hand = None;
        self.stylus.withdraw_now();
        self.live
            .restart(&self.prepared.scene, Some(Box::new(device)))
            .context("cannot start the replay")?;
        self.records.ended(&metrics, &mut self.panel.history);
        let saved = self
            .replay
            .take()
            .map_or(self.panel.skin_opacity, |r| r.saved_opacity);
        self.panel.skin_opacity = REPLAY_SKIN_OPACITY;
        self.panel.history.message = Some((
            format!(
                "replaying {label}: the skin see-through, the needle's path in yellow; New \
                 attempt (N) returns to training"
            ),
            false,
        ));
        self.replay = Some(Replay::new(label, saved, log.probes.clone()));
        self.last_outcome = None;
        self.after_restart();
        Ok(())
    }
    /// Ends the replay: the skin as it was, the path hidden, a new procedure on the chosen
    /// device (opened again: the replay had taken its place).
    fn leave_replay(&mut self) -> Result<()> {
        let Some(replay) = self.replay.take() else {
            return Ok(());
        };
        self.panel.skin_opacity = replay.saved_opacity;
        self.panel.history.message = None;
        self.path_markers.show(&mut self.renderer, &[])?;
        let log = self.records.next_log();
        self.live.log_next_attempt(log);
        self.stylus.withdraw_now();
        let device = self.open_device()?;
        self.live.restart(&self.prepared.scene, Some(device))?;
        self.after_restart();
        Ok(())
    }
    /// Keeps the probe's placement in the session log when it changed (not in a replay).
    pub(super) fn log_probe(&mut self, t_s: f64) {
        let Some(probe) = self.ultrasound.probe else {
            return;
        };
        if self.replay.is_some() || self.logged_probe.is_some_and(|p| !probe.differs_from(&p)) {
            return;
        }
        if self.live.log_probe(probe.placement(t_s)) {
            self.logged_probe = Some(probe);
        }
    }
    /// Replays the recorded procedure `id` whose session log the records thread sent.
    pub(super) fn replay_recorded(&mut self, id: i64, jsonl: &[u8]) -> Result<()> {
        let path = std::env::temp_dir().join(format!(
            "clem-window-replay-{}-{id}.jsonl",
            std::process::id()
        ));
        std::fs::write(&path, jsonl).with_context(|| format!("cannot write {}", path.display()))?;
        let log = read_replay_log(&path, self.live.config());
        let _ = std::fs::remove_file(&path);
        self.start_replay(&log?, format!("procedure {id}"))
    }
    /// Ends the current procedure and starts the next (`start` restarts the live session, with
    /// the next log named): the ended one is recorded, or its log removed.
    fn next_procedure(&mut self, start: impl FnOnce(&mut Self) -> Result<()>) -> Result<()> {
        let metrics = self.live.snapshot().metrics;
        let log = self.records.next_log();
        self.live.log_next_attempt(log);
        start(self)?;
        self.last_outcome = metrics.finished().then_some(metrics);
        self.records.ended(&metrics, &mut self.panel.history);
        Ok(())
    }
    /// Stops the servo and starts it again with a new session. The virtual handle starts
    /// afresh at the hover point, out of the skin; a real device is kept (the trainee should
    /// take the stylus out of the skin first: a new session starts where it is), or opened
    /// again when its servo ended in an error.
    fn restart(&mut self) -> Result<()> {
        if self.replay.is_some() {
            return self.leave_replay();
        }
        self.next_procedure(Self::restart_session)
    }
    fn restart_session(&mut self) -> Result<()> {
        self.stylus.withdraw_now();
        let device = self.fresh_virtual_device()?;
        if let Err(e) = self.live.restart(&self.prepared.scene, device) {
            eprintln!("clem trainer: {e}; opening the device again");
            let device = self.open_device()?;
            self.live.restart(&self.prepared.scene, Some(device))?;
        }
        self.after_restart();
        Ok(())
    }
    /// A new virtual device (with its hand at the hover point) when the device is virtual.
    fn fresh_virtual_device(&mut self) -> Result<Option<Box<dyn HapticDevice>>> {
        if self.device_choice != DeviceChoice::Virtual {
            return Ok(None);
        }
        self.open_device().map(Some)
    }
    /// Opens the chosen device at the stylus (and the virtual hand for it).
    fn open_device(&mut self) -> Result<Box<dyn HapticDevice>> {
        let opened = open_device(
            &self.device_choice,
            self.device_model,
            self.stylus.target_mm(),
            self.prepared.start_mm,
        )?;
        self.hand = opened
            .setter
            .map(|s| HandDriver::spawn(s, self.stylus))
            .transpose()
            .context("cannot start the virtual hand")?;
        Ok(opened.device)
    }
    /// The panel and the monitor after the live session started a new attempt.
    fn after_restart(&mut self) {
        // The new attempt's log starts without the probe: it is kept again at the next frame.
        self.logged_probe = None;
        let mapping = self.live.mapping().describe();
        self.panel.model.mapping = mapping.clone();
        self.panel.applied.mapping = mapping;
        self.device_monitor.reset();
        self.panel.plot.clear();
    }
    fn apply_model(&mut self) -> Result<()> {
        let mechanics = self.panel.model.to_mechanics()?;
        self.next_procedure(|t| {
            t.stylus.withdraw_now();
            let device = t.fresh_virtual_device()?;
            t.live
                .apply(&t.prepared.scene, mechanics, device)
                .context("cannot apply the parameter sets")?;
            t.panel.applied = t.panel.model.clone();
            t.after_restart();
            Ok(())
        })
    }
    pub(super) fn handle(&mut self, action: PanelAction) {
        let result = match action {
            PanelAction::ApplyModel => self.leave_replay().and_then(|()| self.apply_model()),
            PanelAction::NewAttempt => self.restart(),
            PanelAction::ResetCamera => {
                self.camera = None;
                Ok(())
            }
            PanelAction::EmergencyStop(engage) => {
                self.live.set_emergency_stop(engage);
                Ok(())
            }
            PanelAction::TraineeChanged => {
                self.records.trainee_changed(&mut self.panel.history);
                Ok(())
            }
            PanelAction::Replay(id) => {
                self.records.ask_log(id);
                Ok(())
            }
        };
        if let Err(e) = &result {
            eprintln!("clem trainer: {action:?} failed: {e:#}");
        }
        match (action, result) {
            (PanelAction::ApplyModel, Err(e)) => self.panel.model_error = Some(format!("{e:#}")),
            (PanelAction::ApplyModel, Ok(())) => self.panel.model_error = None,
            (_, Err(e)) => self.error = Some(format!("{e:#}")),
            (_, Ok(())) => {}
        }
    }
}
