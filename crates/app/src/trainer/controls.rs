//! The trainer's controls: the keyboard and the mouse over the 3D view turned into the
//! stylus's, the probe's and the camera's motion, and into panel actions.

use super::Trainer;
use crate::input::{ORBIT_KEY_RAD, ORBIT_RAD_PER_PX, STEP_MM, ZOOM_PER_POINT};
use crate::panels::PanelAction;
use crate::view3d::{frame_desc, home_camera, pick_ray};
use clem_render::FrameDesc;
use eframe::egui;

impl Trainer {
    /// The keys (when no widget has the keyboard): P the stylus's mode, W or Escape withdraw,
    /// R and N the camera reset and a new attempt (pushed to `actions`), U the probe, L its
    /// next plane, Down/Up press the stylus in or out by a step, Right/Left orbit the camera.
    pub(super) fn keyboard(&mut self, ui: &egui::Ui, actions: &mut Vec<PanelAction>) {
        if ui.ctx().egui_wants_keyboard_input() {
            return;
        }
        ui.input(|i| {
            if i.key_pressed(egui::Key::P) {
                self.stylus.toggle_mode();
            }
            if i.key_pressed(egui::Key::W) || i.key_pressed(egui::Key::Escape) {
                self.stylus.withdraw();
            }
            if i.key_pressed(egui::Key::R) {
                actions.push(PanelAction::ResetCamera);
            }
            if i.key_pressed(egui::Key::N) {
                actions.push(PanelAction::NewAttempt);
            }
            if i.key_pressed(egui::Key::U) {
                self.ultrasound.toggle();
            }
            if i.key_pressed(egui::Key::L)
                && let Some(probe) = &mut self.ultrasound.probe
            {
                probe.next_plane();
            }
            let presses = |k| i.num_presses(k) as f64;
            let press = presses(egui::Key::ArrowDown) - presses(egui::Key::ArrowUp);
            if press != 0.0 {
                self.stylus.press_by(press * STEP_MM);
            }
            let turn = presses(egui::Key::ArrowRight) - presses(egui::Key::ArrowLeft);
            if let Some(camera) = &mut self.camera
                && turn != 0.0
            {
                camera.orbit(turn * ORBIT_KEY_RAD, 0.0);
            }
        });
    }

    /// The mouse over the 3D view at `rect` (`width` x `height` pixels, `response` its
    /// response this frame): right-drag orbits and middle-drag pans the camera (made at its
    /// home when there is none yet); the wheel zooms, Shift+wheel presses the stylus, and
    /// with the probe the wheel tilts it; the primary button drags the stylus, or the probe,
    /// at the skin point under the pointer. Returns the frame's description for the camera as
    /// it now is.
    pub(super) fn pointer(
        &mut self,
        ui: &egui::Ui,
        response: &egui::Response,
        rect: egui::Rect,
        width: u32,
        height: u32,
    ) -> FrameDesc {
        let ppp = ui.ctx().pixels_per_point();
        let aspect = f64::from(width) / f64::from(height);
        let camera = self.camera.get_or_insert_with(|| {
            home_camera(&self.prepared.scene, self.prepared.start_mm, aspect)
        });
        // Camera controls: right-drag orbits, middle-drag pans (from the pointer's motion
        // since the last frame while the button that went down on the view is held).
        let (pos, secondary, middle) = ui.input(|i| {
            (
                i.pointer.latest_pos(),
                i.pointer.button_down(egui::PointerButton::Secondary),
                i.pointer.button_down(egui::PointerButton::Middle),
            )
        });
        let held = (secondary || middle)
            && (response.is_pointer_button_down_on() || self.camera_drag.is_some());
        let delta = match (held, pos, self.camera_drag) {
            (true, Some(p), Some(last)) => p - last,
            _ => egui::Vec2::ZERO,
        };
        self.camera_drag = if held { pos } else { None };
        if secondary {
            camera.orbit(
                -f64::from(delta.x) * ORBIT_RAD_PER_PX,
                f64::from(delta.y) * ORBIT_RAD_PER_PX,
            );
        } else if middle {
            let d = delta * ppp;
            let desc = frame_desc(width, height, *camera, &self.panel.stereo);
            let mm = desc.target_mm_per_px();
            camera.pan(-f64::from(d.x) * mm, f64::from(d.y) * mm);
        }
        let probe_held = self.ultrasound.active;
        if response.hovered() {
            let (notches, shift, ctrl) =
                ui.input(|i| (wheel_notches(i), i.modifiers.shift, i.modifiers.command));
            if notches != 0.0 {
                if probe_held && !ctrl {
                    // With the probe the wheel tilts it (Ctrl+wheel still zooms).
                    self.ultrasound.mouse(None, false, false, 0.0, notches);
                } else if shift {
                    self.stylus.press_by(-notches * STEP_MM);
                } else {
                    camera.zoom((-notches * 50.0 * ZOOM_PER_POINT).exp());
                }
            }
        }
        let desc = frame_desc(width, height, *camera, &self.panel.stereo);
        // The stylus, or the probe.
        let primary_down = response.is_pointer_button_down_on()
            && ui.input(|i| i.pointer.button_down(egui::PointerButton::Primary));
        let dy = ui.input(
            |i| match (i.pointer.press_origin(), i.pointer.latest_pos()) {
                (Some(a), Some(b)) => f64::from(b.y - a.y),
                _ => 0.0,
            },
        );
        let hit = response.hover_pos().and_then(|pos| {
            let px = (pos - rect.min) * ppp;
            let (origin, dir) = pick_ray(&desc, f64::from(px.x), f64::from(px.y));
            self.prepared
                .caster
                .cast(origin, dir, 1e5)
                .map(|hit| (hit.point, dir))
        });
        if probe_held {
            let shift = ui.input(|i| i.modifiers.shift);
            self.ultrasound
                .mouse(hit.map(|h| h.0), primary_down, shift, dy, 0.0);
        } else {
            self.stylus.set_dragging(primary_down);
            if primary_down {
                self.stylus.drag_to(dy);
            }
            if let Some((point, dir)) = hit {
                self.stylus.hover(point, dir);
            }
        }
        desc
    }
}

/// Wheel notches this frame (positive: wheel turned up / away from the user).
fn wheel_notches(i: &egui::InputState) -> f64 {
    i.events
        .iter()
        .map(|e| match e {
            egui::Event::MouseWheel { unit, delta, .. } => {
                let d = f64::from(delta.x + delta.y);
                match unit {
                    egui::MouseWheelUnit::Point => d / 50.0,
                    egui::MouseWheelUnit::Line => d,
                    egui::MouseWheelUnit::Page => d * 10.0,
                }
            }
            _ => 0.0,
        })
        .sum()
}
