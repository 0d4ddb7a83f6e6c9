//! The mouse as a virtual stylus, and the camera controls.
//!
//! **Stylus.** Hovering casts the ray from the eye through the cursor onto the skin (at rest);
//! the tool's target is that point, [`HOVER_STANDOFF_MM`] outside along the ray. Pressing
//! (left-drag down, Shift+wheel, or the ↓/↑ keys) moves the target in along the same ray:
//! `target = hover point + depth × ray direction`. While the tool is pressed in (depth above
//! the hover standoff) the hover point and the ray are frozen, so the tool goes straight in
//! and out along one line; in needle mode the stylus points along that ray, so the needle goes
//! in along the view ray. Releasing the mouse lets a palpating finger spring back to the
//! hover standoff; a needle stays where it was left (W or Esc withdraws it). P switches
//! between palpation and needle. The virtual hand follows the pressed depth at
//! [`PRESS_SPEED_MM_S`], moved by its own 500 Hz thread ([`HandDriver`]) so that what is
//! felt does not depend on the frame rate.
//!
//! **Camera.** Right-drag (or the ←/→ keys) orbits, middle-drag pans, the wheel zooms, R
//! resets.

use clem_haptics::{BUTTON_2, SlotReader, SlotWriter, TargetSetter, VirtualTarget, slot};
use clem_sim::ToolMode;
use clem_sim::needle::orientation_for;
use glam::DVec3;

/// How far outside the skin the hovering tool is held, mm.
pub const HOVER_STANDOFF_MM: f64 = 2.0;

/// The deepest the mouse can push the tool past the hover point, mm.
pub const MAX_DEPTH_MM: f64 = 90.0;

/// Depth per pixel of vertical left-drag, mm/px (100 px: 10 mm).
pub const DRAG_MM_PER_PX: f64 = 0.1;

/// Depth per wheel notch with Shift, or per ↓/↑ key press, mm.
pub const STEP_MM: f64 = 1.0;

/// The fastest the hand follows a change of the pressed depth, mm/s: the mouse can jump,
/// a hand does not (a step would ring the lightly damped virtual hand through the skin).
pub const PRESS_SPEED_MM_S: f64 = 15.0;

/// The virtual stylus as the mouse drives it (see the [module docs](self)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stylus {
    /// Needle or palpating finger.
    pub mode: ToolMode,
    /// The skin point under the cursor (or where the press started), mm.
    anchor_mm: DVec3,
    /// The unit ray direction through the cursor (the tool goes in along it).
    dir: DVec3,
    /// Depth of the target past the anchor along `dir`, mm (negative: outside).
    depth_mm: f64,
    /// Whether the left button is down.
    dragging: bool,
    /// The depth when the left button went down, mm.
    drag_base_mm: f64,
    /// The depth the hand is at, following `depth_mm` at [`PRESS_SPEED_MM_S`], mm.
    hand_depth_mm: f64,
    /// Counts the jumps of the hand ([`Stylus::withdraw_now`]), for the [`HandDriver`].
    jumps: u64,
}

impl Stylus {
    /// A stylus hovering over `anchor_mm`, pointing along `dir`.
    pub fn new(anchor_mm: DVec3, dir: DVec3) -> Self {
        Self {
            mode: ToolMode::Needle,
            anchor_mm,
            dir: dir.normalize_or(DVec3::Y),
            depth_mm: -HOVER_STANDOFF_MM,
            dragging: false,
            drag_base_mm: -HOVER_STANDOFF_MM,
            hand_depth_mm: -HOVER_STANDOFF_MM,
            jumps: 0,
        }
    }

    /// Whether the tool is pressed in past the hover standoff (hover point and ray frozen).
    pub fn engaged(&self) -> bool {
        self.depth_mm.max(self.hand_depth_mm) > -HOVER_STANDOFF_MM + 1e-9
    }

    /// Depth of the target past the skin point along the ray, mm (negative: outside).
    #[cfg(test)]
    pub fn depth_mm(&self) -> f64 {
        self.depth_mm
    }

    /// Depth the hand has reached (following [`Self::depth_mm`] at [`PRESS_SPEED_MM_S`]), mm.
    pub fn hand_depth_mm(&self) -> f64 {
        self.hand_depth_mm
    }

    /// Lets `dt_s` seconds pass: the hand moves toward the pressed depth at
    /// [`PRESS_SPEED_MM_S`] at most (withdrawing is as fast as pressing).
    pub fn advance(&mut self, dt_s: f64) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        let step = PRESS_SPEED_MM_S * dt_s.min(0.25);
        let d = self.depth_mm - self.hand_depth_mm;
        self.hand_depth_mm += d.clamp(-step, step);
    }

    /// The skin point the tool aims at, mm.
    #[cfg(test)]
    pub fn anchor_mm(&self) -> DVec3 {
        self.anchor_mm
    }

    /// The cursor is over the skin at `point_mm` on a ray along `dir`: the tool follows
    /// unless it is pressed in.
    pub fn hover(&mut self, point_mm: DVec3, dir: DVec3) {
        if !self.engaged() && point_mm.is_finite() && dir.is_finite() {
            self.anchor_mm = point_mm;
            self.dir = dir.normalize_or(self.dir);
        }
    }

    /// Moves the target in (positive) or out along the ray, mm.
    pub fn press_by(&mut self, d_mm: f64) {
        if d_mm.is_finite() {
            self.depth_mm = (self.depth_mm + d_mm).clamp(-HOVER_STANDOFF_MM, MAX_DEPTH_MM);
        }
    }

    /// The left button went down or up.
    pub fn set_dragging(&mut self, down: bool) {
        if !self.dragging && down {
            self.drag_base_mm = self.depth_mm;
        }
        if self.dragging && !down && self.mode == ToolMode::Palpate {
            self.withdraw();
        }
        self.dragging = down;
    }

    /// While the left button is down: the pointer is `dy_px` below where it went down, so
    /// the target is [`DRAG_MM_PER_PX`] × that deeper than it was then (from the total drag,
    /// so slow frames lose nothing).
    pub fn drag_to(&mut self, dy_px: f64) {
        if self.dragging && dy_px.is_finite() {
            self.depth_mm = (self.drag_base_mm + dy_px * DRAG_MM_PER_PX)
                .clamp(-HOVER_STANDOFF_MM, MAX_DEPTH_MM);
        }
    }

    /// Back to the hover standoff (the hand follows at [`PRESS_SPEED_MM_S`]).
    pub fn withdraw(&mut self) {
        self.depth_mm = -HOVER_STANDOFF_MM;
    }

    /// Back to the hover standoff at once (the hand jumps there).
    pub fn withdraw_now(&mut self) {
        self.withdraw();
        self.hand_depth_mm = self.depth_mm;
        self.jumps += 1;
    }

    /// Takes the hand's depth from the [`HandDriver`] that moves it.
    pub fn set_hand_depth_mm(&mut self, depth_mm: f64) {
        if depth_mm.is_finite() {
            self.hand_depth_mm = depth_mm;
        }
    }

    /// Switches needle ↔ palpation (the tool is taken out of the skin at once first).
    pub fn toggle_mode(&mut self) {
        self.withdraw_now();
        self.mode = match self.mode {
            ToolMode::Needle => ToolMode::Palpate,
            ToolMode::Palpate => ToolMode::Needle,
        };
    }

    /// Where the hand holds the tool now, mm.
    pub fn target_mm(&self) -> DVec3 {
        self.anchor_mm + self.hand_depth_mm * self.dir
    }

    /// The target for the virtual device: position, the stylus pointing along the ray, and
    /// [`BUTTON_2`] held for palpation.
    pub fn target(&self) -> VirtualTarget {
        VirtualTarget {
            position_mm: self.target_mm(),
            orientation: orientation_for(self.dir),
            buttons: match self.mode {
                ToolMode::Palpate => BUTTON_2,
                ToolMode::Needle => 0,
            },
        }
    }
}

/// How often the [`HandDriver`] moves the virtual hand, s (500 Hz).
pub const HAND_PERIOD_S: f64 = 0.002;

/// The fastest the [`HandDriver`] moves the hand's target, mm/s. The mouse can jump the hover
/// point across the view in one frame; a hand moves a stylus at up to about 1–2 m/s in quick
/// reaching motions, and the servo's pose guard refuses anything above 5 m/s as a tracking
/// fault (`clem_haptics::SafetyConfig::max_speed_mm_s`). 1 m/s keeps the lightly damped
/// handle's overshoot well below that.
pub const HAND_SPEED_MM_S: f64 = 1000.0;

/// `from` moved toward `to` by at most `max_step_mm`.
fn step_toward(from: DVec3, to: DVec3, max_step_mm: f64) -> DVec3 {
    from + (to - from).clamp_length_max(max_step_mm.max(0.0))
}

/// Moves the virtual device's hand on its own thread at 500 Hz: the frame thread hands it the
/// stylus as the mouse left it, and the hand follows the pressed depth at
/// [`PRESS_SPEED_MM_S`] whatever the frame rate (on a software rasteriser a frame can take
/// half a second; stepping the hand once a frame would jolt the lightly damped virtual hand).
#[derive(Debug)]
pub struct HandDriver {
    goal: SlotWriter<Stylus>,
    hand: SlotReader<f64>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    join: Option<std::thread::JoinHandle<()>>,
}

impl HandDriver {
    /// Starts moving the device behind `setter` from `stylus`.
    pub fn spawn(mut setter: TargetSetter, stylus: Stylus) -> std::io::Result<Self> {
        use std::sync::atomic::Ordering;
        let (goal, mut goal_reader) = slot(stylus);
        let (mut hand_writer, hand) = slot(stylus.hand_depth_mm);
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let stopped = std::sync::Arc::clone(&stop);
        let join = std::thread::Builder::new()
            .name("clem virtual hand".to_owned())
            .spawn(move || {
                let mut local = stylus;
                let mut last = std::time::Instant::now();
                let mut position = stylus.target_mm();
                while !stopped.load(Ordering::Relaxed) {
                    let g = *goal_reader.read();
                    let hand_depth = local.hand_depth_mm;
                    let jumped = g.jumps != local.jumps;
                    local = g;
                    if !jumped {
                        local.hand_depth_mm = hand_depth;
                    }
                    let now = std::time::Instant::now();
                    let dt_s = now.duration_since(last).as_secs_f64();
                    local.advance(dt_s);
                    last = now;
                    // The hover point may jump with the cursor: the hand follows at a hand's
                    // speed (a jump would trip the servo's pose guard).
                    let goal = local.target();
                    position = step_toward(position, goal.position_mm, HAND_SPEED_MM_S * dt_s);
                    setter.set(VirtualTarget {
                        position_mm: position,
                        ..goal
                    });
                    hand_writer.write(local.hand_depth_mm);
                    std::thread::sleep(std::time::Duration::from_secs_f64(HAND_PERIOD_S));
                }
            })?;
        Ok(Self {
            goal,
            hand,
            stop,
            join: Some(join),
        })
    }

    /// The stylus as the mouse left it this frame.
    pub fn set(&mut self, stylus: &Stylus) {
        self.goal.write(*stylus);
    }

    /// Where the hand is now (depth past the skin point along the ray), mm.
    pub fn hand_depth_mm(&mut self) -> f64 {
        *self.hand.read()
    }
}

impl Drop for HandDriver {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(j) = self.join.take() {
            let _ = j.join();
        }
    }
}

/// Radians of orbit per pixel of right-drag.
pub const ORBIT_RAD_PER_PX: f64 = 0.006;

/// Radians of orbit per ← / → key press (5°).
pub const ORBIT_KEY_RAD: f64 = std::f64::consts::PI / 36.0;

/// Zoom factor per point of wheel scroll (without Shift): `exp(−scroll × this)`.
pub const ZOOM_PER_POINT: f64 = 0.002;

#[cfg(test)]
mod tests {
    use super::*;
    use clem_sim::needle::needle_direction;

    #[test]
    fn hover_follows_the_cursor_until_pressed() {
        let mut s = Stylus::new(DVec3::ZERO, DVec3::Y);
        assert!(!s.engaged());
        assert!((s.target_mm() - DVec3::new(0.0, -HOVER_STANDOFF_MM, 0.0)).length() < 1e-12);
        s.hover(DVec3::new(5.0, 0.0, 1.0), DVec3::new(0.0, 2.0, 0.0));
        assert_eq!(s.anchor_mm(), DVec3::new(5.0, 0.0, 1.0));
        s.set_dragging(true);
        s.drag_to(70.0);
        assert!((s.depth_mm() - (7.0 - HOVER_STANDOFF_MM)).abs() < 1e-12);
        assert!(s.engaged());
        // Frozen while pressed.
        s.hover(DVec3::new(50.0, 0.0, 0.0), DVec3::X);
        assert_eq!(s.anchor_mm(), DVec3::new(5.0, 0.0, 1.0));
        let depth = 7.0 - HOVER_STANDOFF_MM;
        // The hand follows at the press speed.
        assert!((s.target_mm() - DVec3::new(5.0, -HOVER_STANDOFF_MM, 1.0)).length() < 1e-12);
        s.advance(0.1);
        let moved = -HOVER_STANDOFF_MM + 0.1 * PRESS_SPEED_MM_S;
        assert!((s.hand_depth_mm() - moved).abs() < 1e-12);
        for _ in 0..20 {
            s.advance(0.1);
        }
        assert!((s.target_mm() - DVec3::new(5.0, depth, 1.0)).length() < 1e-12);
        // The needle points along the ray.
        let t = s.target();
        assert!((needle_direction(t.orientation) - DVec3::Y).length() < 1e-12);
        assert_eq!(t.buttons, 0);
        // A needle stays in when the button is released.
        s.set_dragging(false);
        assert!(s.engaged());
        s.withdraw();
        assert!(s.engaged(), "frozen until the hand is out");
        settle(&mut s);
        assert!(!s.engaged());
        s.press_by(1e9);
        assert_eq!(s.depth_mm(), MAX_DEPTH_MM);
        s.press_by(f64::NAN);
        assert_eq!(s.depth_mm(), MAX_DEPTH_MM);
    }

    #[test]
    fn a_palpating_finger_springs_back_and_holds_button_2() {
        let mut s = Stylus::new(DVec3::ZERO, DVec3::Y);
        s.press_by(3.0);
        settle(&mut s);
        s.toggle_mode();
        assert_eq!(s.mode, ToolMode::Palpate);
        assert!(!s.engaged(), "switching withdraws");
        s.set_dragging(true);
        s.press_by(4.0);
        assert_eq!(s.target().buttons, BUTTON_2);
        s.set_dragging(false);
        settle(&mut s);
        assert!(!s.engaged());
    }

    #[test]
    fn the_hand_driver_ramps_the_device_target_in_real_time() {
        use clem_haptics::{HapticDevice, VirtualDevice, VirtualDeviceConfig};
        let mut s = Stylus::new(DVec3::ZERO, DVec3::Y);
        let (mut device, setter) = VirtualDevice::shared(VirtualDeviceConfig::default());
        let mut driver = HandDriver::spawn(setter, s).unwrap();
        s.press_by(6.0);
        driver.set(&s);
        std::thread::sleep(std::time::Duration::from_millis(100));
        let partway = driver.hand_depth_mm();
        // 0.1 s at 15 mm/s: about 1.5 mm of the 6 (generous bounds for a loaded machine).
        assert!(partway > -HOVER_STANDOFF_MM + 0.3, "{partway}");
        assert!(partway < 4.0 - 0.5, "{partway}");
        std::thread::sleep(std::time::Duration::from_millis(600));
        assert!((driver.hand_depth_mm() - 4.0).abs() < 1e-9);
        // A jump takes the hand out at once.
        s.withdraw_now();
        driver.set(&s);
        std::thread::sleep(std::time::Duration::from_millis(50));
        assert_eq!(driver.hand_depth_mm(), -HOVER_STANDOFF_MM);
        drop(driver);
        assert!(device.read_state().is_ok());
    }

    #[test]
    fn a_jump_of_the_hover_point_moves_the_hand_at_a_hands_speed() {
        use clem_haptics::{HapticDevice, VirtualDevice, VirtualDeviceConfig};
        assert_eq!(
            step_toward(DVec3::ZERO, DVec3::new(30.0, 40.0, 0.0), 5.0),
            DVec3::new(3.0, 4.0, 0.0)
        );
        assert_eq!(step_toward(DVec3::ZERO, DVec3::X, 5.0), DVec3::X);
        // The cursor jumps 200 mm across the view: the device's handle follows below the
        // servo's 5 m/s pose limit, and gets there.
        let mut s = Stylus::new(DVec3::ZERO, DVec3::Y);
        let (mut device, setter) = VirtualDevice::shared(VirtualDeviceConfig {
            initial_position_mm: s.target_mm(),
            ..VirtualDeviceConfig::default()
        });
        let mut driver = HandDriver::spawn(setter, s).unwrap();
        let goal = DVec3::new(200.0, 0.0, 0.0);
        s.hover(goal, DVec3::Y);
        driver.set(&s);
        let start = std::time::Instant::now();
        let mut last = device.read_state().unwrap();
        let mut fastest: f64 = 0.0;
        while start.elapsed() < std::time::Duration::from_millis(800) {
            std::thread::sleep(std::time::Duration::from_millis(5));
            let now = device.read_state().unwrap();
            let dt = now.timestamp_s - last.timestamp_s;
            if dt > 1e-3 {
                fastest = fastest.max((now.position_mm - last.position_mm).length() / dt);
                last = now;
            }
        }
        assert!(fastest < 2500.0, "the handle moved at {fastest} mm/s");
        let end = s.target_mm();
        assert!(
            (last.position_mm - end).length() < 5.0,
            "{} mm from the new hover point",
            (last.position_mm - end).length()
        );
        drop(driver);
    }

    fn settle(s: &mut Stylus) {
        for _ in 0..100 {
            s.advance(0.25);
        }
    }
}
