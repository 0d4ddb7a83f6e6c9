use crate::SimError;
use crate::record::Log;
use clem_geom::DVec3;
use clem_haptics::{Capabilities, DeviceError, HapticDevice, ToolState};

/// The log's tool states as a device.
///
/// A recorded session played back as a haptic device: each servo read returns the next tool
/// state of the log, in order, so a [`LiveSession`](crate::LiveSession) on it runs the recorded
/// procedure again with everything the window shows (the skin, the needle, the force trace,
/// the outcome). On the simulated clock (exact 1 ms ticks, as [`crate::run_simulated`] records)
/// the servo sees the recorded positions at the recorded steps and the session repeats the
/// recorded one exactly; on the real-time clock the steps vary by some µs, so the velocity the
/// servo estimates (and with it friction and damping) differs slightly, as in the real-time
/// runs themselves. [`crate::replay`] stays the exact recomputation of a log's metrics.
///
/// After the last recorded tick the device holds the last state (the tool stays where the
/// procedure ended). The forces commanded are dropped: nobody holds this device.
#[derive(Debug, Clone)]
pub struct PlaybackDevice {
    states: Vec<ToolState>,
    next: usize,
    capabilities: Capabilities,
}

impl PlaybackDevice {
    /// Plays `log`'s ticks, reporting `capabilities` (those of the device the procedure was
    /// recorded on, so the session maps its forces as it did then). A log without ticks is
    /// refused.
    pub fn new(log: &Log, capabilities: Capabilities) -> Result<Self, SimError> {
        if log.ticks.is_empty() {
            return Err(SimError::Config(
                "the session log has no ticks to play back".to_owned(),
            ));
        }
        Ok(Self {
            states: log.ticks.iter().map(|(tool, _)| *tool).collect(),
            next: 0,
            capabilities,
        })
    }

    /// The recorded ticks.
    pub fn ticks(&self) -> usize {
        self.states.len()
    }

    /// How long the recording lasts at the servo's 1 kHz, s.
    pub fn duration_s(&self) -> f64 {
        self.states.len() as f64 * 1e-3
    }
}

impl HapticDevice for PlaybackDevice {
    fn read_state(&mut self) -> Result<ToolState, DeviceError> {
        let i = self.next.min(self.states.len() - 1);
        self.next = self.next.saturating_add(1);
        Ok(self.states[i])
    }

    fn command_force(&mut self, _force_n: DVec3) -> Result<(), DeviceError> {
        Ok(())
    }

    fn capabilities(&self) -> Capabilities {
        self.capabilities.clone()
    }
}
