use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use glam::{DQuat, DVec3};

use crate::device::{Capabilities, DeviceError, HapticDevice, ToolState};
use crate::slot::{SlotReader, SlotWriter, slot};

/// Where the Haply Inverse Service is and how to treat its stream.
#[derive(Clone, Debug, PartialEq)]
pub struct HaplyConfig {
    /// The service's HTTP base URL.
    pub http_base: String,
    /// The service's WebSocket URL.
    pub ws_url: String,
    /// No new state for this long makes the device stale.
    pub timeout: Duration,
    /// How long [`HaplyInverse3::connect`] waits for the service and a device.
    pub connect_timeout: Duration,
    /// What the device reports as its capabilities.
    pub capabilities: Capabilities,
}

impl Default for HaplyConfig {
    /// The service's default local address (`localhost:10001`), 50 ms stale timeout.
    ///
    /// Capabilities: [`Capabilities::haply_inverse3`] (deliberately conservative 3 N, 1 N/mm
    /// until measured on a device; a ±200 mm box around the device origin).
    fn default() -> Self {
        Self {
            http_base: "http://localhost:10001".to_string(),
            ws_url: "ws://localhost:10001/".to_string(),
            timeout: Duration::from_millis(50),
            connect_timeout: Duration::from_secs(5),
            capabilities: Capabilities::haply_inverse3(),
        }
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct Sample {
    state: Option<ToolState>,
    received: Option<Instant>,
}

/// A Haply Inverse3.
///
/// The Haply Inverse3 through the Haply Inverse Service (`haply` crate, feature `haply`).
///
/// The `haply` client is asynchronous (tokio, WebSocket) and allocates per command, so it never
/// runs on the servo thread: [`HaplyInverse3::connect`] starts a bridge thread with its own
/// single-threaded tokio runtime that streams the device state and sends forces at about
/// 1 kHz. The servo side ([`HapticDevice`] impl) only reads and writes lock-free slots.
///
/// Units: the service speaks metres and newtons; this module converts positions and velocities
/// to mm and mm/s. The `haply` types (nalgebra 0.27, f32) never leave this module.
pub struct HaplyInverse3 {
    state: SlotReader<Sample>,
    force: SlotWriter<DVec3>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    config: HaplyConfig,
}

impl std::fmt::Debug for HaplyInverse3 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HaplyInverse3")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

fn vec_mm(v: &haply::device_model::Vec3D) -> DVec3 {
    DVec3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z)) * 1e3
}

impl HaplyInverse3 {
    /// Connects to the service and its first Inverse3, starting the bridge thread. Fails with
    /// [`DeviceError::NotFound`] when the service does not answer or lists no device.
    pub fn connect(config: HaplyConfig) -> Result<Self, DeviceError> {
        let (state_w, state_r) = slot(Sample::default());
        let (force_w, force_r) = slot(DVec3::ZERO);
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = crossbeam_channel::bounded::<Result<(), String>>(1);
        let thread_stop = stop.clone();
        let (http, ws) = (config.http_base.clone(), config.ws_url.clone());
        let thread = std::thread::Builder::new()
            .name("clem-haply".to_string())
            .spawn(move || bridge(http, ws, state_w, force_r, thread_stop, ready_tx))
            .map_err(|e| DeviceError::InitFailed(format!("cannot start the Haply thread: {e}")))?;
        let ready = ready_rx.recv_timeout(config.connect_timeout);
        let mut dev = Self {
            state: state_r,
            force: force_w,
            stop,
            thread: Some(thread),
            config,
        };
        match ready {
            Ok(Ok(())) => Ok(dev),
            Ok(Err(message)) => {
                dev.shutdown();
                Err(DeviceError::NotFound(format!("Haply Inverse3: {message}")))
            }
            Err(_) => {
                dev.shutdown();
                Err(DeviceError::NotFound(format!(
                    "Haply Inverse Service at {} did not answer within {:?}",
                    dev.config.http_base, dev.config.connect_timeout
                )))
            }
        }
    }

    fn shutdown(&mut self) {
        self.force.write(DVec3::ZERO);
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for HaplyInverse3 {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// The bridge thread: a current-thread tokio runtime running the haply client.
fn bridge(
    http: String,
    ws: String,
    mut state: SlotWriter<Sample>,
    mut force: SlotReader<DVec3>,
    stop: Arc<AtomicBool>,
    ready: crossbeam_channel::Sender<Result<(), String>>,
) {
    let runtime = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(r) => r,
        Err(e) => {
            let _ = ready.send(Err(format!("cannot start tokio: {e}")));
            return;
        }
    };
    runtime.block_on(async move {
        let mut device = match haply::HaplyDevice::new(&http, &ws).await {
            Ok(d) => d,
            Err(e) => {
                let _ = ready.send(Err(format!("cannot reach the service at {http}: {e}")));
                return;
            }
        };
        let id = match device.list_devices().await {
            Ok(list) if !list.is_empty() => list[0].id().to_string(),
            Ok(_) => {
                let _ = ready.send(Err("the service lists no device".to_string()));
                let _ = device.shutdown().await;
                return;
            }
            Err(e) => {
                let _ = ready.send(Err(format!("cannot list devices: {e}")));
                let _ = device.shutdown().await;
                return;
            }
        };
        let _ = ready.send(Ok(()));
        let epoch = Instant::now();
        while !stop.load(Ordering::Acquire) {
            if let Ok(data) = device.read_state().await
                && let Some(inv) = data.inverse3.iter().find(|d| d.device_id == id)
                && let Some(p) = inv.state.cursor_position.as_ref()
            {
                let tool = ToolState {
                    position_mm: vec_mm(p),
                    orientation: DQuat::IDENTITY,
                    velocity_mm_s: inv.state.cursor_velocity.as_ref().map(vec_mm),
                    buttons: 0,
                    timestamp_s: epoch.elapsed().as_secs_f64(),
                };
                state.write(Sample {
                    state: Some(tool),
                    received: Some(Instant::now()),
                });
            }
            let f = *force.read();
            let input = haply::device_model::ForceInput {
                device_id: id.clone(),
                forces: haply::device_model::Vec3D {
                    x: f.x as f32,
                    y: f.y as f32,
                    z: f.z as f32,
                },
            };
            let _ = device
                .update_force(vec![input], Some(true), Some(true))
                .await;
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        let zero = haply::device_model::ForceInput {
            device_id: id.clone(),
            forces: haply::device_model::Vec3D::default(),
        };
        let _ = device
            .update_force(vec![zero], Some(true), Some(true))
            .await;
        let _ = device.shutdown().await;
    });
}

impl HapticDevice for HaplyInverse3 {
    fn read_state(&mut self) -> Result<ToolState, DeviceError> {
        let sample = *self.state.read();
        if self.thread.as_ref().is_none_or(|t| t.is_finished()) {
            return Err(DeviceError::Lost("the Haply bridge thread ended"));
        }
        match (sample.state, sample.received) {
            (Some(s), Some(t)) if t.elapsed() <= self.config.timeout => Ok(s),
            (_, t) => Err(DeviceError::Stale {
                age_ms: t.map_or(f64::INFINITY, |t| t.elapsed().as_secs_f64() * 1e3),
            }),
        }
    }

    fn command_force(&mut self, force_n: DVec3) -> Result<(), DeviceError> {
        self.force.write(if force_n.is_finite() {
            force_n
        } else {
            DVec3::ZERO
        });
        Ok(())
    }

    fn capabilities(&self) -> Capabilities {
        self.config.capabilities.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_service_is_a_clean_not_found() {
        let config = HaplyConfig {
            // A port nothing listens on.
            http_base: "http://127.0.0.1:9".to_string(),
            ws_url: "ws://127.0.0.1:9/".to_string(),
            connect_timeout: Duration::from_secs(3),
            ..HaplyConfig::default()
        };
        let e = HaplyInverse3::connect(config).unwrap_err();
        assert!(matches!(e, DeviceError::NotFound(_)), "{e}");
        assert!(!e.to_string().contains('\n'), "{e}");
    }
}
