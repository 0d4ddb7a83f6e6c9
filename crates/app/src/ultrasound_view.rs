//! The ultrasound probe tool and the B-mode view docked beside the 3D view (issue 13 item 4).
//!
//! **Probe.** U switches the mouse between the needle (or finger) and the probe. With the
//! probe: left-drag slides it along the skin (it sits on the skin point under the cursor,
//! along the skin's normal), the wheel tilts it (fans the beam about the probe's long face,
//! [`TILT_PER_NOTCH_RAD`] a notch, up to [`MAX_TILT_RAD`] either way), Shift+drag presses it in
//! ([`PRESS_MM_PER_PX`]), L cycles the plane (short axis across the vein, long axis along it,
//! the needle's plane). The needle stays where it was left, so the needle is guided under the
//! image by switching back with U.
//!
//! **Frames.** Each frame the view asks for the image of the probe's pose, its press, the
//! needle of the frame's snapshot (its entry, axis and depth past the skin) and the session
//! time (the artery's pulse); a worker thread renders it with `clem_ultrasound` (about 10 ms
//! for 256 × 256 on this 2-core CPU, so it never stalls the window) and the view shows the
//! newest finished frame. What the probe's press does to the tissue (the vein collapsing under
//! it) is in the image; the 3D skin is not dented by the probe.
//!
//! **In plane.** The needle's tip is in the image plane when it lies within the elevation
//! beam's half width at half maximum ([`IN_PLANE_MM`]) and inside the image: the view says so
//! and rings the tip; otherwise it says how far off the plane the tip is.

use anyhow::{Context, Result};
use clem_scene::Scene;
use clem_sim::{ProbePlacement, ProbePlane, Snapshot};
use clem_ultrasound::ELEVATION_SIGMA_MM;
use clem_ultrasound::{FrameRequest, Imaging, NeedleState, ProbePose, UltrasoundScene};
use crossbeam_channel::{Receiver, Sender};
use eframe::egui;
use glam::{DQuat, DVec3};
use std::time::Instant;

/// The image's size, pixels a side (256: about 10 ms a frame on this CPU, issue 13 item 5).
pub const IMAGE_PX: u32 = 256;

/// The probe's tilt per wheel notch, rad (2°, chosen: a small fan a notch, 15 notches to the
/// limit).
pub const TILT_PER_NOTCH_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;

/// The largest tilt either way, rad (30°, chosen: beyond it a linear probe's face lifts off
/// the skin).
pub const MAX_TILT_RAD: f64 = 30.0 * std::f64::consts::PI / 180.0;

/// Press per pixel of Shift+drag down, mm/px (chosen: 100 px for 5 mm).
pub const PRESS_MM_PER_PX: f64 = 0.05;

/// The deepest press the mouse gives, mm (chosen: 15 mm collapses the vein of the built-in
/// phantom fully; `clem_ultrasound` accepts up to 20).
pub const MAX_PRESS_MM: f64 = 15.0;

/// The needle tip is "in plane" within this distance of the image plane, mm: the elevation
/// beam's half width at half maximum, σ·√(2 ln 2) with `clem_ultrasound`'s σ (slice
/// thickness about 1.4 mm FWHM).
pub const IN_PLANE_MM: f64 = ELEVATION_SIGMA_MM * 1.177_410_022_515_475;

/// The probe as the mouse holds it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Probe {
    /// The skin point it sits on (nearest this), mm.
    pub point_mm: DVec3,
    /// The fan about the face's long axis, rad (positive tips the beam towards the plane's
    /// normal).
    pub tilt_rad: f64,
    /// How far it is pressed into the skin, mm.
    pub press_mm: f64,
    /// Which plane it images.
    pub plane: ProbePlane,
}

impl Probe {
    /// A probe resting on the skin at `point_mm`, short axis.
    pub fn at(point_mm: DVec3) -> Self {
        Self {
            point_mm,
            tilt_rad: 0.0,
            press_mm: 0.0,
            plane: ProbePlane::Short,
        }
    }

    /// Tilts by `notches` wheel notches (within ±[`MAX_TILT_RAD`]).
    pub fn tilt_by(&mut self, notches: f64) {
        if notches.is_finite() {
            self.tilt_rad =
                (self.tilt_rad + notches * TILT_PER_NOTCH_RAD).clamp(-MAX_TILT_RAD, MAX_TILT_RAD);
        }
    }

    /// Sets the press from a Shift+drag `dy_px` below where it started at `base_mm`.
    pub fn press_from(&mut self, base_mm: f64, dy_px: f64) {
        if dy_px.is_finite() {
            self.press_mm = (base_mm + dy_px * PRESS_MM_PER_PX).clamp(0.0, MAX_PRESS_MM);
        }
    }

    /// The next plane: short → long → needle → short.
    pub fn next_plane(&mut self) {
        self.plane = match self.plane {
            ProbePlane::Short => ProbePlane::Long,
            ProbePlane::Long => ProbePlane::Needle,
            ProbePlane::Needle => ProbePlane::Short,
        };
    }
}

impl Probe {
    /// The probe as the session log keeps it, placed at session time `t_s`.
    pub fn placement(&self, t_s: f64) -> ProbePlacement {
        ProbePlacement {
            t_s,
            at_mm: self.point_mm,
            plane: self.plane,
            press_mm: self.press_mm,
            tilt_rad: self.tilt_rad,
        }
    }

    /// The probe a logged placement describes (a replay's).
    pub fn from_placement(p: &ProbePlacement) -> Self {
        Self {
            point_mm: p.at_mm,
            tilt_rad: p.tilt_rad.clamp(-MAX_TILT_RAD, MAX_TILT_RAD),
            press_mm: p.press_mm.clamp(0.0, MAX_PRESS_MM),
            plane: p.plane,
        }
    }

    /// Whether `other` images differently enough to be logged as a new placement (moved 0.5 mm
    /// or more, pressed 0.2 mm or more, tilted 1° or more, another plane).
    pub fn differs_from(&self, other: &Self) -> bool {
        self.plane != other.plane
            || self.point_mm.distance(other.point_mm) >= 0.5
            || (self.press_mm - other.press_mm).abs() >= 0.2
            || (self.tilt_rad - other.tilt_rad).abs() >= 1f64.to_radians()
    }
}

/// The needle of a snapshot as the ultrasound images it (`None` unless it is through the
/// skin).
pub fn needle_of(s: &Snapshot) -> Option<NeedleState> {
    let (entry_mm, direction) = s.needle_axis.filter(|_| s.inserted)?;
    Some(NeedleState {
        entry_mm,
        direction,
        depth_mm: s.depth_mm.max(0.0),
    })
}

/// The pose of `probe` on `us`: placed for its plane (the needle's plane only with a needle;
/// short axis without one), then tilted about its lateral axis.
pub fn probe_pose(
    us: &UltrasoundScene,
    probe: &Probe,
    needle: Option<&NeedleState>,
) -> Result<ProbePose> {
    let plane = match (probe.plane, needle) {
        (ProbePlane::Needle, None) => ProbePlane::Short,
        (p, _) => p,
    };
    let pose = us.place_probe(probe.point_mm, plane, needle)?;
    let turn = DQuat::from_axis_angle(pose.lateral, probe.tilt_rad);
    Ok(ProbePose::new(
        pose.origin_mm,
        turn * pose.axial,
        pose.lateral,
    )?)
}

/// One request to the worker.
#[derive(Debug, Clone, Copy)]
struct Ask {
    probe: Probe,
    needle: Option<NeedleState>,
    time_s: f64,
}

/// What the view shows of the newest frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Shown {
    /// The probe it was made for.
    pub probe: Probe,
    /// The pose it was imaged from.
    pub pose: ProbePose,
    /// The image's millimetres per pixel.
    pub mm_per_px: f64,
    /// The needle tip's pixel when it is inside the image.
    pub tip_px: Option<[f64; 2]>,
    /// The needle tip's distance from the image plane, mm.
    pub tip_off_plane_mm: Option<f64>,
    /// The probe's force on the skin, N.
    pub force_n: f64,
    /// How long the frame took, ms.
    pub frame_ms: f64,
}

impl Shown {
    /// Whether the needle's tip is in the image plane (and inside the image).
    pub fn tip_in_plane(&self) -> bool {
        self.tip_px.is_some() && self.tip_off_plane_mm.is_some_and(|e| e <= IN_PLANE_MM)
    }
}

type Made = Result<(clem_ultrasound::Frame, ProbePose, f64), String>;

/// The ultrasound view: the probe, the worker that renders its frames, the newest image.
pub struct UltrasoundView {
    /// The probe, once placed on the skin.
    pub probe: Option<Probe>,
    /// Whether the mouse holds the probe (else the needle or finger).
    pub active: bool,
    /// The press when Shift+drag started, mm.
    press_base_mm: Option<f64>,
    asks: Sender<Ask>,
    made: Receiver<(Ask, Made)>,
    in_flight: bool,
    texture: Option<egui::TextureHandle>,
    /// The newest frame's facts, or why the probe cannot image there.
    pub shown: Option<Result<Shown, String>>,
}

impl std::fmt::Debug for UltrasoundView {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UltrasoundView")
            .field("probe", &self.probe)
            .field("active", &self.active)
            .field("shown", &self.shown)
            .finish_non_exhaustive()
    }
}

impl UltrasoundView {
    /// The view of `scene`; its worker thread indexes the scene for the ultrasound first.
    /// `repaint` is called when a frame is ready.
    pub fn start(scene: &Scene, repaint: impl Fn() + Send + 'static) -> Result<Self> {
        let (asks, asked) = crossbeam_channel::bounded::<Ask>(1);
        let (done, made) = crossbeam_channel::bounded(1);
        let scene = scene.clone();
        std::thread::Builder::new()
            .name("clem-ultrasound".to_owned())
            .spawn(move || {
                let us = UltrasoundScene::new(&scene).map_err(|e| format!("{e}"));
                drop(scene);
                for ask in asked {
                    let frame = match &us {
                        Ok(us) => render(us, &ask),
                        Err(e) => Err(format!("no ultrasound of this scene: {e}")),
                    };
                    if done.send((ask, frame)).is_err() {
                        return;
                    }
                    repaint();
                }
            })
            .context("cannot start the ultrasound thread")?;
        Ok(Self {
            probe: None,
            active: false,
            press_base_mm: None,
            asks,
            made,
            in_flight: false,
            texture: None,
            shown: None,
        })
    }

    /// U: the mouse takes the probe (or gives it back).
    pub fn toggle(&mut self) {
        self.active = !self.active;
    }

    /// The probe's mouse input on the 3D view: `skin_point` under the cursor (if any), the
    /// left button held (`drag`, and `shift`), the drag's `dy_px` from where it started,
    /// wheel `notches`.
    pub fn mouse(
        &mut self,
        skin_point: Option<DVec3>,
        drag: bool,
        shift: bool,
        dy_px: f64,
        notches: f64,
    ) {
        if !self.active {
            return;
        }
        if self.probe.is_none()
            && let Some(p) = skin_point
        {
            self.probe = Some(Probe::at(p));
        }
        let Some(probe) = &mut self.probe else {
            return;
        };
        if drag && shift {
            let base = *self.press_base_mm.get_or_insert(probe.press_mm);
            probe.press_from(base, dy_px);
        } else {
            self.press_base_mm = None;
            if drag && let Some(p) = skin_point {
                probe.point_mm = p;
            }
        }
        if notches != 0.0 {
            probe.tilt_by(notches);
        }
    }

    /// Takes the newest finished frame into the texture, and asks for the next one for
    /// `snapshot` when the worker is free.
    pub fn update(&mut self, ctx: &egui::Context, snapshot: &Snapshot) {
        if let Ok((ask, made)) = self.made.try_recv() {
            self.in_flight = false;
            self.shown = Some(made.map(|(frame, pose, frame_ms)| {
                let image = egui::ColorImage::from_gray(
                    [frame.width as usize, frame.height as usize],
                    &frame.pixels,
                );
                match &mut self.texture {
                    Some(t) => t.set(image, egui::TextureOptions::LINEAR),
                    None => {
                        self.texture = Some(ctx.load_texture(
                            "ultrasound",
                            image,
                            egui::TextureOptions::LINEAR,
                        ));
                    }
                }
                Shown {
                    probe: ask.probe,
                    pose,
                    mm_per_px: frame.mm_per_px,
                    tip_px: frame.needle_tip_px,
                    tip_off_plane_mm: frame.needle_tip_elevation_mm,
                    force_n: frame.probe_force_n,
                    frame_ms,
                }
            }));
        }
        if let Some(probe) = self.probe
            && !self.in_flight
        {
            let ask = Ask {
                probe,
                needle: needle_of(snapshot),
                time_s: snapshot.time_s,
            };
            self.in_flight = self.asks.try_send(ask).is_ok();
        }
    }

    /// The docked view: the image (the needle's tip ringed when in plane), the in-plane /
    /// out-of-plane indicator, the probe's plane, tilt, press and force.
    pub fn show(&mut self, ui: &mut egui::Ui) {
        ui.heading("Ultrasound");
        if self.probe.is_none() {
            ui.label("Press U and drag on the skin to place the probe.");
            return;
        }
        let tool = if self.active {
            "probe (U: needle)"
        } else {
            "needle (U: probe)"
        };
        ui.label(format!("mouse: {tool}"));
        let side = ui.available_width().min(420.0);
        match &self.shown {
            Some(Ok(s)) => {
                if let Some(t) = &self.texture {
                    let response = ui.add(egui::Image::new((t.id(), egui::vec2(side, side))));
                    if s.tip_in_plane()
                        && let Some([x, y]) = s.tip_px
                    {
                        let r = response.rect;
                        let at = r.min
                            + egui::vec2(
                                (x as f32 / IMAGE_PX as f32) * r.width(),
                                (y as f32 / IMAGE_PX as f32) * r.height(),
                            );
                        ui.painter().circle_stroke(
                            at,
                            7.0,
                            egui::Stroke::new(2.0, egui::Color32::from_rgb(255, 210, 60)),
                        );
                    }
                }
                in_plane_indicator(ui, s);
                ui.label(format!(
                    "{} axis plane · tilt {:+.0}° · press {:.1} mm ({:.1} N) · {:.0} ms",
                    s.probe.plane.name(),
                    s.probe.tilt_rad.to_degrees(),
                    s.probe.press_mm,
                    s.force_n,
                    s.frame_ms
                ));
            }
            Some(Err(e)) => {
                ui.colored_label(egui::Color32::from_rgb(230, 80, 60), e);
            }
            None => {
                ui.add(egui::Spinner::new());
            }
        }
        ui.label(
            egui::RichText::new(
                "drag: slide · wheel: tilt · Shift+drag: press · L: plane · U: needle/probe",
            )
            .weak(),
        );
    }
}

/// "In plane" (green) or how far out of plane the needle tip is (amber); nothing without a
/// needle in the skin.
fn in_plane_indicator(ui: &mut egui::Ui, s: &Shown) {
    let Some(off) = s.tip_off_plane_mm else {
        ui.label("no needle in the skin");
        return;
    };
    if s.tip_in_plane() {
        ui.colored_label(
            egui::Color32::from_rgb(110, 200, 120),
            format!("IN PLANE: the needle tip is in the image ({off:.1} mm)"),
        );
    } else if s.tip_px.is_none() && off <= IN_PLANE_MM {
        ui.colored_label(
            egui::Color32::from_rgb(240, 180, 60),
            "in plane, but the tip is outside the image",
        );
    } else {
        ui.colored_label(
            egui::Color32::from_rgb(240, 180, 60),
            format!("OUT OF PLANE: the needle tip is {off:.1} mm off the image plane"),
        );
    }
}

/// The worker's frame for one request: the pose, the image, the time it took (ms).
fn render(us: &UltrasoundScene, ask: &Ask) -> Made {
    let t = Instant::now();
    let pose = probe_pose(us, &ask.probe, ask.needle.as_ref()).map_err(|e| format!("{e:#}"))?;
    let frame = us
        .render(&FrameRequest {
            pose,
            press_mm: ask.probe.press_mm,
            needle: ask.needle,
            time_s: ask.time_s,
            imaging: Imaging {
                width_px: IMAGE_PX,
                height_px: IMAGE_PX,
                ..Imaging::default()
            },
        })
        .map_err(|e| format!("{e}"))?;
    Ok((frame, pose, t.elapsed().as_secs_f64() * 1e3))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_probe_survives_the_session_log_and_small_moves_are_not_logged() {
        let mut probe = Probe::at(DVec3::new(-60.0, -20.0, 5.0));
        probe.next_plane();
        probe.press_from(0.0, 40.0);
        probe.tilt_by(2.0);
        let back = Probe::from_placement(&probe.placement(3.5));
        assert_eq!(back, probe);
        assert_eq!(probe.placement(3.5).plane, ProbePlane::Long);
        let mut nudged = probe;
        nudged.point_mm.x += 0.2;
        assert!(!nudged.differs_from(&probe));
        nudged.point_mm.x += 0.4;
        assert!(nudged.differs_from(&probe));
        let mut replaned = probe;
        replaned.next_plane();
        assert!(replaned.differs_from(&probe));
    }
}
