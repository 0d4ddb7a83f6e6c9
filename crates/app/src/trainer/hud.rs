//! What the trainer shows of the frame's snapshot besides the panels' widgets: the readout
//! (the device status written to stderr when it changes), and over the 3D view the outcome
//! banner, the device badge, the probe's image plane and the HUD text.

use super::Trainer;
use crate::input::HOVER_STANDOFF_MM;
use crate::panels::{self, PanelAction, Readout};
use crate::status::DeviceStatus;
use clem_render::FrameDesc;
use clem_sim::Snapshot;
use eframe::egui;
use std::time::{Duration, Instant};

impl Trainer {
    /// Takes the servo's states since the last frame into the device monitor; writes the
    /// device status to stderr when it changes (at most one line a second).
    fn watch_device(&mut self) -> DeviceStatus {
        let (monitor, plot) = (&mut self.device_monitor, &mut self.panel.plot);
        self.live.drain_ticks(|state, row| {
            monitor.observe(state);
            plot.push(row);
        });
        self.device_monitor.observe(&self.live.state());
        let status = self.device_monitor.status();
        let now = Instant::now();
        let changed = self
            .reported_status
            .is_none_or(|(last, at)| last.kind() != status.kind() && now - at >= STATUS_LINE_EVERY);
        if changed && status != DeviceStatus::Starting {
            eprintln!("clem trainer: device {}: {status}", self.device_label);
            self.reported_status = Some((status, now));
        }
        status
    }

    /// What the panel and the HUD show of the snapshot `s`: its procedure state, the force
    /// the device renders, the servo's and the device's status, the frame's cost.
    pub(super) fn readout(&mut self, s: &Snapshot) -> Readout {
        let device_status = self.watch_device();
        let servo = self.live.servo_stats();
        let estop = self.live.emergency_stop_engaged();
        // What the device renders (after the mapping and the safety), not the field's force.
        let commanded = self.live.state().force_n;
        let (force_n, axial_n, tissue_force_n) =
            panels::shown_forces(commanded, self.panel.plot.latest());
        Readout {
            mode: s.mode,
            depth_mm: s.depth_mm,
            force_n,
            axial_n,
            tissue_force_n,
            inserted: s.inserted,
            in_contact: s.skin_contact.is_some(),
            tip_tissue: s.tip_tissue,
            metrics: s.metrics,
            servo,
            emergency_stop: estop,
            device: self.device_label.clone(),
            device_status,
            frame_ms: self.frame_ms,
            uploaded_vertices: self.panel.readout.uploaded_vertices,
        }
    }

    /// Over the 3D view at `rect`: the outcome banner (its New attempt pushed to `actions`),
    /// the device badge, the probe's image plane and the HUD text.
    pub(super) fn overlay(
        &self,
        ui: &mut egui::Ui,
        rect: egui::Rect,
        s: &Snapshot,
        desc: &FrameDesc,
        actions: &mut Vec<PanelAction>,
    ) {
        let banner = egui::Rect::from_min_size(
            rect.min + egui::vec2(12.0, 12.0),
            egui::vec2(rect.width() - 24.0, 60.0),
        );
        let shown = if s.metrics.finished() {
            &s.metrics
        } else {
            self.last_outcome.as_ref().unwrap_or(&s.metrics)
        };
        ui.scope_builder(egui::UiBuilder::new().max_rect(banner), |ui| {
            if panels::outcome_banner(ui, shown) {
                actions.push(PanelAction::NewAttempt);
            }
        });
        // The device status, above the two lines of the HUD text.
        let badge = egui::Rect::from_min_size(
            rect.left_bottom() + egui::vec2(12.0, -90.0),
            egui::vec2((rect.width() - 24.0).max(0.0), 32.0),
        );
        ui.scope_builder(egui::UiBuilder::new().max_rect(badge), |ui| {
            panels::device_badge(ui, &self.panel.readout.device_status);
        });
        self.probe_overlay(ui, rect, desc);
        let press = self.stylus.hand_depth_mm() + HOVER_STANDOFF_MM;
        let shown = format!("{} · {} detail", desc.stereo.name(), self.quality);
        let text = panels::hud_text(&self.panel.readout, press, &shown, self.fps);
        ui.painter().text(
            rect.left_bottom() + egui::vec2(12.0, -12.0),
            egui::Align2::LEFT_BOTTOM,
            text,
            egui::FontId::proportional(14.0),
            egui::Color32::from_gray(235),
        );
    }

    /// The probe's image plane in the 3D view (mono only): its face on the skin and the
    /// plane down to the image's depth, translucent.
    fn probe_overlay(&self, ui: &egui::Ui, rect: egui::Rect, desc: &FrameDesc) {
        let Some(Ok(shown)) = &self.ultrasound.shown else {
            return;
        };
        if desc.stereo != clem_render::StereoMode::Mono {
            return;
        }
        let ppp = ui.ctx().pixels_per_point();
        let (ew, eh) = desc.eye_size();
        let eye = desc.eye_view(clem_render::Eye::Centre);
        let pose = &shown.pose;
        let half = 0.5 * f64::from(crate::ultrasound_view::IMAGE_PX) * shown.mm_per_px;
        let depth = f64::from(crate::ultrasound_view::IMAGE_PX) * shown.mm_per_px;
        let corners = [
            pose.point(-half, 0.0, 0.0),
            pose.point(half, 0.0, 0.0),
            pose.point(half, depth, 0.0),
            pose.point(-half, depth, 0.0),
        ];
        let on_screen: Option<Vec<egui::Pos2>> = corners
            .iter()
            .map(|p| {
                eye.project_px(*p, ew, eh)
                    .map(|q| rect.min + egui::vec2(q.x as f32, q.y as f32) / ppp)
            })
            .collect();
        let Some(points) = on_screen else {
            return;
        };
        let colour = if self.ultrasound.active {
            egui::Color32::from_rgb(90, 200, 255)
        } else {
            egui::Color32::from_rgb(150, 170, 190)
        };
        ui.painter().add(egui::Shape::convex_polygon(
            points.clone(),
            colour.gamma_multiply(0.18),
            egui::Stroke::new(1.0, colour.gamma_multiply(0.6)),
        ));
        ui.painter()
            .line_segment([points[0], points[1]], egui::Stroke::new(4.0, colour));
    }
}

/// The shortest interval between two device status lines on stderr.
const STATUS_LINE_EVERY: Duration = Duration::from_secs(1);
