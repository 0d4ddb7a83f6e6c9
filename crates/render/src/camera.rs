//! The orbit camera in the patient frame (LPS, mm).
//!
//! The patient frame is LPS: x toward the patient's left, y posterior, z superior. The camera
//! orbits a target point at a distance; with yaw = pitch = 0 it sits anterior of the target
//! (at −y) looking toward +y with z up, so the patient's left appears on the right of the image,
//! as when facing a supine patient from the front.

use glam::{DMat4, DVec3};

/// Highest pitch magnitude, rad: just short of straight up/down so that "up" stays defined.
const MAX_PITCH_RAD: f64 = std::f64::consts::FRAC_PI_2 - 1e-3;

/// The named starting views of `clem render --view` and the app's reset button.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum ViewPreset {
    /// [`Camera::front`]: from anterior, z up.
    #[default]
    Front,
    /// [`Camera::oblique`]: from anterior, the patient's right and superior.
    Oblique,
}

impl ViewPreset {
    /// Parses `front` or `oblique`.
    pub fn parse(s: &str) -> Option<Self> {
        match s.to_ascii_lowercase().as_str() {
            "front" | "anterior" => Some(Self::Front),
            "oblique" => Some(Self::Oblique),
            _ => None,
        }
    }

    /// The command-line spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Front => "front",
            Self::Oblique => "oblique",
        }
    }
}

/// An orbit/pan/zoom camera: it looks at `target_mm` from `distance_mm` away, in the direction
/// given by `yaw_rad` and `pitch_rad`, with the patient's superior axis (+z) up.
///
/// The eye sits at `target + distance · (sin yaw · cos pitch, −cos yaw · cos pitch, sin pitch)`:
/// yaw turns the eye about +z toward the patient's left (+x), pitch raises it toward superior.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// The point looked at, mm (LPS). Stereo places the screen plane here.
    pub target_mm: DVec3,
    /// Distance of the eye from the target, mm (> 0).
    pub distance_mm: f64,
    /// Rotation of the eye about +z, rad (0: anterior, +π/2: patient's left).
    pub yaw_rad: f64,
    /// Elevation of the eye toward +z (superior), rad, within ±(π/2 − 0.001).
    pub pitch_rad: f64,
    /// Vertical field of view, rad, in (0, π). Stereo with a physical rig ignores it.
    pub fov_y_rad: f64,
}

impl Default for Camera {
    fn default() -> Self {
        Self {
            target_mm: DVec3::ZERO,
            distance_mm: 600.0,
            yaw_rad: 0.0,
            pitch_rad: 0.0,
            fov_y_rad: 30f64.to_radians(),
        }
    }
}

impl Camera {
    /// A camera at `eye_mm` looking at `target_mm` with +z up and this vertical field of view.
    /// An eye on the target gives the default distance; an eye straight above or below is
    /// tilted by the pitch limit.
    pub fn look_at(eye_mm: DVec3, target_mm: DVec3, fov_y_rad: f64) -> Self {
        let offset = eye_mm - target_mm;
        let distance_mm = offset.length();
        if !(distance_mm.is_finite() && distance_mm > 0.0) {
            return Self {
                target_mm,
                fov_y_rad,
                ..Self::default()
            };
        }
        let pitch_rad = (offset.z / distance_mm).clamp(-1.0, 1.0).asin();
        let yaw_rad = if offset.x == 0.0 && offset.y == 0.0 {
            0.0
        } else {
            offset.x.atan2(-offset.y)
        };
        Self {
            target_mm,
            distance_mm,
            yaw_rad,
            pitch_rad: pitch_rad.clamp(-MAX_PITCH_RAD, MAX_PITCH_RAD),
            fov_y_rad,
        }
    }

    /// The camera of a preset framing the box `min_mm..max_mm` for an image of this aspect.
    pub fn preset(preset: ViewPreset, min_mm: DVec3, max_mm: DVec3, aspect: f64) -> Self {
        match preset {
            ViewPreset::Front => Self::front(min_mm, max_mm, aspect),
            ViewPreset::Oblique => Self::oblique(min_mm, max_mm, aspect),
        }
    }

    /// The "front" preset: from anterior (−y) toward +y with z up, framing the box
    /// `min_mm..max_mm` for an image of this width/height `aspect`.
    pub fn front(min_mm: DVec3, max_mm: DVec3, aspect: f64) -> Self {
        let mut camera = Self::default();
        camera.frame_box(min_mm, max_mm, aspect);
        camera
    }

    /// The "oblique" preset: from anterior, 35° toward the patient's right (−x, the usual side
    /// of a subclavian puncture) and 30° toward superior, framing the box.
    pub fn oblique(min_mm: DVec3, max_mm: DVec3, aspect: f64) -> Self {
        let mut camera = Self {
            yaw_rad: (-35f64).to_radians(),
            pitch_rad: 30f64.to_radians(),
            ..Self::default()
        };
        camera.frame_box(min_mm, max_mm, aspect);
        camera
    }

    /// Keeps the viewing direction and field of view, and moves the target to the box centre
    /// and the eye back until the whole box fits the image (with a 10 % margin): the "reset".
    pub fn frame_box(&mut self, min_mm: DVec3, max_mm: DVec3, aspect: f64) {
        let (lo, hi) = (min_mm.min(max_mm), min_mm.max(max_mm));
        if !(lo.is_finite() && hi.is_finite()) {
            return;
        }
        let centre = 0.5 * (lo + hi);
        let (right, up, forward) = (self.right(), self.up(), self.forward());
        let aspect = if aspect.is_finite() && aspect > 0.0 {
            aspect
        } else {
            1.0
        };
        // Each corner must fall inside the frustum shrunk by the margin: at depth
        // `distance + along` it needs |up offset| <= t·depth and |right offset| <= aspect·t·depth.
        let t = (0.5 * self.fov_y_rad).tan().max(1e-6) / 1.1;
        let mut fit = 0.0f64;
        for i in 0..8 {
            let corner = DVec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            ) - centre;
            let need = (corner.dot(up).abs() / t).max(corner.dot(right).abs() / (aspect * t));
            fit = fit.max(need - corner.dot(forward));
        }
        self.target_mm = centre;
        self.distance_mm = fit.max(1.0);
    }

    /// Unit vector from the target toward the eye.
    fn back(&self) -> DVec3 {
        let (sy, cy) = self.yaw_rad.sin_cos();
        let (sp, cp) = self
            .pitch_rad
            .clamp(-MAX_PITCH_RAD, MAX_PITCH_RAD)
            .sin_cos();
        DVec3::new(sy * cp, -cy * cp, sp)
    }

    /// The eye position, mm.
    pub fn eye_mm(&self) -> DVec3 {
        self.target_mm + self.distance_mm * self.back()
    }

    /// Unit viewing direction, from the eye toward the target.
    pub fn forward(&self) -> DVec3 {
        -self.back()
    }

    /// Unit vector pointing right in the image.
    pub fn right(&self) -> DVec3 {
        let (sy, cy) = self.yaw_rad.sin_cos();
        DVec3::new(cy, sy, 0.0)
    }

    /// Unit vector pointing up in the image (z-ward, perpendicular to the view direction).
    pub fn up(&self) -> DVec3 {
        self.right().cross(self.forward())
    }

    /// The view matrix: world (LPS mm) to a right-handed eye frame looking along −z.
    pub fn view_from_world(&self) -> DMat4 {
        look_to(self.eye_mm(), self.forward(), self.up())
    }

    /// Orbits the eye about the target by these angles (rad); pitch stays within its limit.
    pub fn orbit(&mut self, d_yaw_rad: f64, d_pitch_rad: f64) {
        if d_yaw_rad.is_finite() {
            self.yaw_rad = (self.yaw_rad + d_yaw_rad).rem_euclid(std::f64::consts::TAU);
        }
        if d_pitch_rad.is_finite() {
            self.pitch_rad = (self.pitch_rad + d_pitch_rad).clamp(-MAX_PITCH_RAD, MAX_PITCH_RAD);
        }
    }

    /// Moves target and eye together, by `right_mm` along the image's right and `up_mm` along its up.
    pub fn pan(&mut self, right_mm: f64, up_mm: f64) {
        let shift = right_mm * self.right() + up_mm * self.up();
        if shift.is_finite() {
            self.target_mm += shift;
        }
    }

    /// Multiplies the distance by `factor` (< 1 moves in), keeping it at least 1 mm.
    pub fn zoom(&mut self, factor: f64) {
        if factor.is_finite() && factor > 0.0 {
            self.distance_mm = (self.distance_mm * factor).max(1.0);
        }
    }

    /// Checks that the fields are usable (finite, positive distance, field of view in (0, π)).
    pub fn validate(&self) -> Result<(), crate::RenderError> {
        let bad = |name, value, why| Err(crate::RenderError::BadParameter { name, value, why });
        if !self.target_mm.is_finite() {
            return bad("camera target", f64::NAN, "all coordinates must be finite");
        }
        if !(self.distance_mm.is_finite() && self.distance_mm > 0.0) {
            return bad(
                "camera distance_mm",
                self.distance_mm,
                "must be finite and > 0",
            );
        }
        if !(self.yaw_rad.is_finite() && self.pitch_rad.is_finite()) {
            return bad("camera yaw/pitch", f64::NAN, "must be finite");
        }
        if !(self.fov_y_rad > 0.0 && self.fov_y_rad < std::f64::consts::PI) {
            return bad("camera fov_y_rad", self.fov_y_rad, "must lie in (0, pi)");
        }
        Ok(())
    }
}

/// A right-handed view matrix: eye at `eye_mm` looking along `forward` (unit) with `up` (unit,
/// perpendicular to `forward`); the eye frame looks along −z with y up.
pub(crate) fn look_to(eye_mm: DVec3, forward: DVec3, up: DVec3) -> DMat4 {
    let f = forward;
    let s = f.cross(up).normalize();
    let u = s.cross(f);
    DMat4::from_cols(
        glam::DVec4::new(s.x, u.x, -f.x, 0.0),
        glam::DVec4::new(s.y, u.y, -f.y, 0.0),
        glam::DVec4::new(s.z, u.z, -f.z, 0.0),
        glam::DVec4::new(-s.dot(eye_mm), -u.dot(eye_mm), f.dot(eye_mm), 1.0),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: DVec3, b: DVec3) -> bool {
        (a - b).length() < 1e-9
    }

    #[test]
    fn front_looks_posterior_with_z_up_and_left_on_the_right() {
        let c = Camera::front(DVec3::splat(-100.0), DVec3::splat(100.0), 16.0 / 9.0);
        assert!(close(c.forward(), DVec3::Y));
        assert!(close(c.up(), DVec3::Z));
        assert!(close(c.right(), DVec3::X));
        assert!(c.eye_mm().y < -100.0);
        // The box fits vertically: half height 100 at distance minus the half depth.
        let tan_half = (0.5 * c.fov_y_rad).tan();
        assert!((c.distance_mm - 100.0) * tan_half >= 100.0);
    }

    #[test]
    fn look_at_round_trips_and_orbit_clamps() {
        let eye = DVec3::new(120.0, -300.0, 80.0);
        let target = DVec3::new(10.0, 20.0, 30.0);
        let c = Camera::look_at(eye, target, 0.5);
        assert!(close(c.eye_mm(), eye));
        assert_eq!(ViewPreset::parse("Oblique"), Some(ViewPreset::Oblique));
        assert_eq!(
            ViewPreset::parse(ViewPreset::Front.name()),
            Some(ViewPreset::Front)
        );
        let mut o = Camera::preset(ViewPreset::Oblique, DVec3::ZERO, DVec3::ONE, 1.0);
        assert!(o.eye_mm().x < 0.5 && o.eye_mm().z > 0.5 && o.eye_mm().y < 0.0);
        o.orbit(0.0, 10.0);
        assert!(o.pitch_rad < std::f64::consts::FRAC_PI_2);
        assert!(o.up().is_finite() && (o.up().length() - 1.0).abs() < 1e-9);
        let before = o.target_mm;
        o.pan(3.0, 4.0);
        assert!(((o.target_mm - before).length() - 5.0).abs() < 1e-9);
        o.zoom(0.0);
        o.zoom(f64::NAN);
        assert!(o.distance_mm > 0.0);
    }
}
