//! Procedure scripts (TOML) and the tool trajectory they describe.
//!
//! ```toml
//! [[step]]
//! action = "insert"              # "insert" | "withdraw" | "palpate" | "hold" | "probe"
//! entry = "insertion_site"       # a landmark name, or [x, y, z] in mm
//! entry_offset_mm = [0, 0, 0]    # optional
//! aim = "vein_target"            # a landmark name, or [x, y, z]; the needle axis runs entry -> aim
//! aim_offset_mm = [0, 0, 0]      # optional
//! speed_mm_s = 5.0
//! depth_mm = 60.0                # the furthest the tip goes past the skin; an outcome stops it earlier
//! ```
//!
//! - `insert`: the needle comes to [`APPROACH_MM`] outside `entry` on the entry → aim line,
//!   then advances along it at `speed_mm_s` until the tip is `depth_mm` past `entry`.
//! - `withdraw`: the needle goes back along its axis at `speed_mm_s` to [`APPROACH_MM`]
//!   outside the entry of the last insertion (`entry` and `aim` are not needed).
//! - `palpate`: a fingertip comes to [`APPROACH_MM`] above `entry` along the skin's normal
//!   there, presses `depth_mm` (default 8 mm) into the skin at `speed_mm_s`, and lifts back.
//! - `hold`: the tool stays where the previous step left it for `duration_s` (a needle held
//!   in the tissue, to feel it held).
//! - `probe`: the ultrasound probe (the other hand) is put on the skin at `entry`, imaging
//!   `plane` (`"short"`, the default, `"long"` or `"needle"`), pressed `press_mm` (default 0,
//!   at most [`MAX_PROBE_PRESS_MM`]); it stays there until the next `probe` step. It takes no
//!   time and the needle does not move; the session log keeps the placement, so that a replay
//!   shows the images.
//!
//! Moves between steps (to each step's start) go at [`TRAVEL_MM_S`]. Every step ends with a
//! [`DWELL_S`] pause.

use crate::SimError;
use crate::needle::{NEEDLE_AXIS, orientation_for};
use crate::probe::{ProbePlacement, ProbePlane};
use clem_geom::{DVec3, RayCaster};
use clem_haptics::{BUTTON_2, VirtualTarget};
use clem_scene::Scene;
use glam::DQuat;
use serde::Deserialize;

/// How far outside the skin a step starts, mm.
pub const APPROACH_MM: f64 = 15.0;
/// Speed of the moves between steps, mm/s.
pub const TRAVEL_MM_S: f64 = 40.0;
/// Pause at the end of every step, s.
pub const DWELL_S: f64 = 0.2;
/// The slowest a step may go, mm/s.
pub const MIN_SPEED_MM_S: f64 = 0.01;
/// The fastest a step may go, mm/s.
pub const MAX_SPEED_MM_S: f64 = 500.0;
/// The deepest a step may go past the skin, mm.
pub const MAX_DEPTH_MM: f64 = 150.0;
/// The largest coordinate or offset a script may give, mm (1 km).
pub const MAX_COORDINATE_MM: f64 = 1e6;
/// How far from the skin an insertion's or a palpation's entry may be, mm.
pub const MAX_ENTRY_FROM_SKIN_MM: f64 = 50.0;
/// The deepest the probe may be pressed into the skin, mm (chosen: past 20 mm the press no
/// longer stands for a hand-held probe; issue 13's test presses 8 mm).
pub const MAX_PROBE_PRESS_MM: f64 = 20.0;
/// The longest run a plan may last unless the caller allows more
/// ([`Trajectory::check_duration`], `clem sim --max-duration-s`), s.
pub const MAX_DURATION_S: f64 = 3600.0;

/// A point of a script: a landmark name or coordinates in mm.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum ScriptPoint {
    /// A landmark of the scene.
    Landmark(String),
    /// Scene coordinates, mm.
    Coordinates([f64; 3]),
}

/// What a step does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Action {
    /// Advance the needle along entry → aim.
    Insert,
    /// Pull the needle back out.
    Withdraw,
    /// Press the skin with a fingertip.
    Palpate,
    /// Keep the tool where it is for `duration_s`.
    Hold,
    /// Put the ultrasound probe on the skin at `entry`.
    Probe,
}

/// One `[[step]]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Step {
    /// What to do.
    pub action: Action,
    /// Where the needle enters (or the finger presses).
    #[serde(default)]
    pub entry: Option<ScriptPoint>,
    /// Added to `entry`, mm.
    #[serde(default)]
    pub entry_offset_mm: Option<[f64; 3]>,
    /// Where the needle aims.
    #[serde(default)]
    pub aim: Option<ScriptPoint>,
    /// Added to `aim`, mm.
    #[serde(default)]
    pub aim_offset_mm: Option<[f64; 3]>,
    /// Speed, mm/s (default 5).
    #[serde(default)]
    pub speed_mm_s: Option<f64>,
    /// Depth past the skin, mm (default 60 for insert, 8 for palpate).
    #[serde(default)]
    pub depth_mm: Option<f64>,
    /// How long a `hold` lasts, s.
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// A `probe`'s image plane: short, long or needle (default short).
    #[serde(default)]
    pub plane: Option<String>,
    /// How far a `probe` is pressed into the skin, mm (default 0).
    #[serde(default)]
    pub press_mm: Option<f64>,
}

impl Step {
    /// Every number of the step finite and in range: the speed within
    /// [`MIN_SPEED_MM_S`]–[`MAX_SPEED_MM_S`], the depth within (0, [`MAX_DEPTH_MM`]], points and
    /// offsets within ±[`MAX_COORDINATE_MM`]. The error names the field and its value.
    fn check_numbers(&self) -> Result<(), String> {
        if let Some(v) = self.speed_mm_s
            && !(MIN_SPEED_MM_S..=MAX_SPEED_MM_S).contains(&v)
        {
            return Err(format!(
                "speed_mm_s {} is outside {}–{} mm/s",
                number(v),
                number(MIN_SPEED_MM_S),
                number(MAX_SPEED_MM_S)
            ));
        }
        if let Some(d) = self.duration_s
            && !(d > 0.0 && d <= MAX_DURATION_S)
        {
            return Err(format!(
                "duration_s {} is outside (0, {}] s",
                number(d),
                number(MAX_DURATION_S)
            ));
        }
        if let Some(d) = self.depth_mm
            && !(d > 0.0 && d <= MAX_DEPTH_MM)
        {
            return Err(format!(
                "depth_mm {} is outside (0, {}] mm",
                number(d),
                number(MAX_DEPTH_MM)
            ));
        }
        let coordinates = |p: &Option<ScriptPoint>| match p {
            Some(ScriptPoint::Coordinates(c)) => Some(*c),
            _ => None,
        };
        for (name, value) in [
            ("entry", coordinates(&self.entry)),
            ("entry_offset_mm", self.entry_offset_mm),
            ("aim", coordinates(&self.aim)),
            ("aim_offset_mm", self.aim_offset_mm),
        ] {
            let Some(v) = value else { continue };
            if !v.iter().all(|x| x.is_finite()) {
                return Err(format!(
                    "{name} {} has a coordinate that is not a finite number",
                    point_text(v)
                ));
            }
            if !v.iter().all(|x| x.abs() <= MAX_COORDINATE_MM) {
                return Err(format!(
                    "{name} {} mm has a coordinate beyond ±{} mm (1 km)",
                    point_text(v),
                    number(MAX_COORDINATE_MM)
                ));
            }
        }
        Ok(())
    }
}

/// A number as a person writes it: `0.5`, `10000`, but `1e-300` and `1e300`, not hundreds of
/// digits.
fn number(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-4..1e9).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// `[x, y, z]` with [`number`]s.
fn point_text(p: [f64; 3]) -> String {
    format!("[{}, {}, {}]", number(p[0]), number(p[1]), number(p[2]))
}

/// A script: its steps.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Script {
    /// The steps, in order.
    #[serde(rename = "step", default)]
    pub steps: Vec<Step>,
}

impl Script {
    /// Parses script text (checked for shape here; landmarks are checked by [`Self::plan`]).
    pub fn parse(text: &str) -> Result<Script, SimError> {
        let script: Script = toml::from_str(text).map_err(|e| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            let message = e
                .message()
                .replace(
                    "data did not match any variant of untagged enum ScriptPoint",
                    "a point must be a landmark name or [x, y, z] in mm",
                )
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" ");
            SimError::Script(match line {
                Some(l) => format!("line {l}: {message}"),
                None => message,
            })
        })?;
        if script.steps.is_empty() {
            return Err(SimError::Script("the script has no [[step]]".to_owned()));
        }
        for (i, s) in script.steps.iter().enumerate() {
            let n = i + 1;
            s.check_numbers()
                .map_err(|e| SimError::Script(format!("step {n}: {e}")))?;
            let needs_entry = matches!(s.action, Action::Insert | Action::Palpate | Action::Probe);
            if needs_entry && s.entry.is_none() {
                return Err(SimError::Script(format!(
                    "step {n}: {:?} needs an entry",
                    s.action
                )));
            }
            if let Some(plane) = &s.plane
                && ProbePlane::parse(plane).is_none()
            {
                return Err(SimError::Script(format!(
                    "step {n}: plane '{plane}' is not short, long or needle"
                )));
            }
            if let Some(d) = s.press_mm
                && !(0.0..=MAX_PROBE_PRESS_MM).contains(&d)
            {
                return Err(SimError::Script(format!(
                    "step {n}: press_mm {} is outside 0–{} mm",
                    number(d),
                    number(MAX_PROBE_PRESS_MM)
                )));
            }
            if s.action != Action::Probe && (s.plane.is_some() || s.press_mm.is_some()) {
                return Err(SimError::Script(format!(
                    "step {n}: plane and press_mm belong to a probe step"
                )));
            }
            if s.action == Action::Insert && s.aim.is_none() {
                return Err(SimError::Script(format!("step {n}: insert needs an aim")));
            }
            if s.action == Action::Hold {
                if s.duration_s.is_none() {
                    return Err(SimError::Script(format!(
                        "step {n}: hold needs duration_s (seconds)"
                    )));
                }
                if n == 1 {
                    return Err(SimError::Script(
                        "step 1: hold before any move (the tool has nowhere to stay)".to_owned(),
                    ));
                }
            }
        }
        Ok(script)
    }

    /// The trajectory of the script on `scene` (landmarks resolved; the palpation normal found
    /// on the skin), starting from rest at the first step's start.
    pub fn plan(&self, scene: &Scene) -> Result<Trajectory, SimError> {
        let skin = RayCaster::new(&scene.skin()?.mesh)?;
        let point = |p: &Option<ScriptPoint>, offset: &Option<[f64; 3]>, n: usize, what: &str| {
            let base = match p {
                Some(ScriptPoint::Landmark(name)) => scene.landmark(name).ok_or_else(|| {
                    let known: Vec<&str> =
                        scene.landmarks.iter().map(|(n, _)| n.as_str()).collect();
                    SimError::Script(format!(
                        "step {n}: {what} names the unknown landmark '{name}' (the scene has: {})",
                        known.join(", ")
                    ))
                })?,
                Some(ScriptPoint::Coordinates(c)) => DVec3::from_array(*c),
                None => return Err(SimError::Script(format!("step {n}: no {what}"))),
            };
            let p = base + offset.map_or(DVec3::ZERO, DVec3::from_array);
            if p.is_finite() {
                Ok(p)
            } else {
                Err(SimError::Script(format!(
                    "step {n}: {what} is not a finite point ({p})"
                )))
            }
        };
        let near_skin = |entry: DVec3, n: usize| {
            skin.nearest_point(entry, MAX_ENTRY_FROM_SKIN_MM)
                .ok_or_else(|| {
                    SimError::Script(format!(
                        "step {n}: entry [{:.1}, {:.1}, {:.1}] mm is not within {} mm of the skin",
                        entry.x,
                        entry.y,
                        entry.z,
                        number(MAX_ENTRY_FROM_SKIN_MM)
                    ))
                })
        };
        let mut plan = Trajectory::default();
        let mut last_insert: Option<(DVec3, DVec3)> = None;
        for (i, step) in self.steps.iter().enumerate() {
            let n = i + 1;
            let speed = step.speed_mm_s.unwrap_or(5.0);
            match step.action {
                Action::Insert => {
                    let entry = point(&step.entry, &step.entry_offset_mm, n, "entry")?;
                    near_skin(entry, n)?;
                    let aim = point(&step.aim, &step.aim_offset_mm, n, "aim")?;
                    let axis = (aim - entry).try_normalize().ok_or_else(|| {
                        SimError::Script(format!("step {n}: entry and aim are the same point"))
                    })?;
                    let q = orientation_for(axis);
                    let start = entry - axis * APPROACH_MM;
                    plan.travel_to(start, q, 0);
                    let depth = step.depth_mm.unwrap_or(60.0);
                    plan.move_to(entry + axis * depth, q, 0, speed);
                    plan.dwell();
                    last_insert = Some((entry, axis));
                }
                Action::Withdraw => {
                    let Some((entry, axis)) = last_insert else {
                        return Err(SimError::Script(format!(
                            "step {n}: withdraw before any insert"
                        )));
                    };
                    plan.move_to(entry - axis * APPROACH_MM, orientation_for(axis), 0, speed);
                    plan.dwell();
                }
                // `duration_s` is there: checked when the script was read.
                Action::Hold => plan.hold(step.duration_s.unwrap_or(0.0)),
                Action::Probe => {
                    let entry = point(&step.entry, &step.entry_offset_mm, n, "entry")?;
                    near_skin(entry, n)?;
                    plan.probes.push(ProbePlacement {
                        t_s: plan.duration_s(),
                        at_mm: entry,
                        // Checked when the script was read.
                        plane: step
                            .plane
                            .as_deref()
                            .and_then(ProbePlane::parse)
                            .unwrap_or_default(),
                        press_mm: step.press_mm.unwrap_or(0.0),
                        tilt_rad: 0.0,
                    });
                }
                Action::Palpate => {
                    let entry = point(&step.entry, &step.entry_offset_mm, n, "entry")?;
                    let near = near_skin(entry, n)?;
                    let normal = near.normal.try_normalize().unwrap_or(-NEEDLE_AXIS);
                    let q = orientation_for(-normal);
                    let above = near.point + normal * APPROACH_MM;
                    plan.travel_to(above, q, BUTTON_2);
                    let depth = step.depth_mm.unwrap_or(8.0);
                    plan.move_to(near.point - normal * depth, q, BUTTON_2, speed);
                    plan.dwell();
                    plan.move_to(above, q, BUTTON_2, speed);
                }
            }
        }
        Ok(plan)
    }
}

/// One straight move of the hand target.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment {
    t0_s: f64,
    t1_s: f64,
    from_mm: DVec3,
    to_mm: DVec3,
    orientation: DQuat,
    buttons: u32,
}

/// A piecewise-linear hand target over time, for [`clem_haptics::VirtualDevice`], and where
/// the ultrasound probe is put.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    segments: Vec<Segment>,
    probes: Vec<ProbePlacement>,
}

impl Trajectory {
    fn end(&self) -> (f64, DVec3, DQuat, u32) {
        self.segments
            .last()
            .map_or((0.0, DVec3::ZERO, DQuat::IDENTITY, 0), |s| {
                (s.t1_s, s.to_mm, s.orientation, s.buttons)
            })
    }

    fn push(&mut self, to_mm: DVec3, orientation: DQuat, buttons: u32, duration_s: f64) {
        let (t0, from, _, _) = self.end();
        let from = if self.segments.is_empty() {
            to_mm
        } else {
            from
        };
        self.segments.push(Segment {
            t0_s: t0,
            t1_s: t0 + duration_s.max(0.0),
            from_mm: from,
            to_mm,
            orientation,
            buttons,
        });
    }

    /// A fast move to a step's start (the orientation is set at once).
    fn travel_to(&mut self, to_mm: DVec3, orientation: DQuat, buttons: u32) {
        let (_, from, _, _) = self.end();
        let d = if self.segments.is_empty() {
            0.0
        } else {
            from.distance(to_mm)
        };
        self.push(to_mm, orientation, buttons, d / TRAVEL_MM_S);
        self.dwell();
    }

    fn move_to(&mut self, to_mm: DVec3, orientation: DQuat, buttons: u32, speed_mm_s: f64) {
        let (_, from, _, _) = self.end();
        self.push(
            to_mm,
            orientation,
            buttons,
            from.distance(to_mm) / speed_mm_s,
        );
    }

    fn dwell(&mut self) {
        self.hold(DWELL_S);
    }

    /// Stays where the last move ended for `duration_s`.
    fn hold(&mut self, duration_s: f64) {
        let (_, at, q, b) = self.end();
        self.push(at, q, b, duration_s);
    }

    /// The total duration, s.
    pub fn duration_s(&self) -> f64 {
        self.end().0
    }

    /// Refuses a trajectory that lasts longer than `max_duration_s` (a run of it would take
    /// that long in real time): the error names the planned duration and
    /// `--max-duration-s`, the option of `clem sim` that raises the limit
    /// ([`MAX_DURATION_S`] by default).
    pub fn check_duration(&self, max_duration_s: f64) -> Result<(), SimError> {
        let d = self.duration_s();
        if d <= max_duration_s {
            return Ok(());
        }
        Err(SimError::Script(format!(
            "the planned run lasts {d:.1} s ({:.2} h), longer than the {} s allowed; \
             pass --max-duration-s {} (or more) to run it",
            d / 3600.0,
            number(max_duration_s),
            d.ceil()
        )))
    }

    /// The probe's placements, in time order.
    pub fn probes(&self) -> &[ProbePlacement] {
        &self.probes
    }

    /// Where the trajectory starts, mm.
    pub fn start_mm(&self) -> DVec3 {
        self.segments.first().map_or(DVec3::ZERO, |s| s.from_mm)
    }

    /// The hand target at time `t_s` (held at the last point after the end). Allocation-free.
    pub fn at(&self, t_s: f64) -> VirtualTarget {
        let i = self.segments.partition_point(|s| s.t1_s < t_s);
        let Some(seg) = self.segments.get(i).or(self.segments.last()) else {
            return VirtualTarget::default();
        };
        let span = seg.t1_s - seg.t0_s;
        let u = if span > 0.0 {
            ((t_s - seg.t0_s) / span).clamp(0.0, 1.0)
        } else {
            1.0
        };
        VirtualTarget {
            position_mm: seg.from_mm.lerp(seg.to_mm, u),
            orientation: seg.orientation,
            buttons: seg.buttons,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_documented_format() {
        let s = Script::parse(
            r#"
            [[step]]
            action = "insert"
            entry = "insertion_site"
            entry_offset_mm = [0, 0, 0]
            aim = [1.0, 2.0, 3.0]
            speed_mm_s = 5.0
            depth_mm = 60.0
            [[step]]
            action = "withdraw"
            "#,
        )
        .unwrap();
        assert_eq!(s.steps.len(), 2);
        assert_eq!(
            s.steps[0].entry,
            Some(ScriptPoint::Landmark("insertion_site".into()))
        );
        assert_eq!(
            s.steps[0].aim,
            Some(ScriptPoint::Coordinates([1.0, 2.0, 3.0]))
        );
    }

    #[test]
    fn malformed_scripts_are_one_line() {
        for (text, needle) in [
            ("", "no [[step]]"),
            ("[[step]]\naction = 'jump'", "jump"),
            ("[[step]]\naction = 'probe'", "needs an entry"),
            (
                "[[step]]\naction = 'probe'\nentry = 'x'\nplane = 'oblique'",
                "plane 'oblique' is not short, long or needle",
            ),
            (
                "[[step]]\naction = 'probe'\nentry = 'x'\npress_mm = 30",
                "press_mm 30 is outside",
            ),
            (
                "[[step]]\naction = 'palpate'\nentry = 'x'\nplane = 'short'",
                "belong to a probe step",
            ),
            ("[[step]]\naction = 'insert'\naim = 'x'", "needs an entry"),
            ("[[step]]\naction = 'insert'\nentry = 'x'", "needs an aim"),
            (
                "[[step]]\naction = 'insert'\nentry = 'x'\naim = 'y'\nspeed_mm_s = -1",
                "speed",
            ),
            ("[[step]]\naction = 'withdraw'\ncolour = 1", "unknown field"),
            (
                "[[step]]\naction = 'insert'\nentry = [1, 2]\naim = 'y'",
                "line 3: a point",
            ),
        ] {
            let e = Script::parse(text).unwrap_err().to_string();
            assert!(e.contains(needle), "{text:?}: {e}");
            assert!(!e.contains('\n'), "{e}");
        }
    }

    /// A closed box of skin, 100 mm a side, with an entry on its y = 0 face and a target
    /// inside.
    fn box_scene() -> Scene {
        Scene {
            name: "box".to_owned(),
            tissues: vec![clem_scene::Tissue::new(
                "skin",
                clem_scene::TissueRole::Skin,
                clem_geom::TriMesh::closed_box(DVec3::ZERO, DVec3::splat(100.0)).unwrap(),
            )],
            landmarks: vec![
                ("insertion_site".to_owned(), DVec3::new(50.0, 0.0, 50.0)),
                ("vein_target".to_owned(), DVec3::new(50.0, 30.0, 50.0)),
            ],
        }
    }

    fn insert(fields: &str) -> String {
        format!(
            "[[step]]\naction = 'insert'\nentry = 'insertion_site'\naim = 'vein_target'\n{fields}\n"
        )
    }

    #[test]
    fn numbers_out_of_range_are_refused_naming_the_step_and_field() {
        let two_steps = |fields: &str| format!("{}{}", insert(""), insert(fields));
        for (text, expected) in [
            (
                two_steps("speed_mm_s = 1e-300"),
                "script: step 2: speed_mm_s 1e-300 is outside 0.01–500 mm/s",
            ),
            (
                insert("speed_mm_s = 1e4"),
                "script: step 1: speed_mm_s 10000 is outside 0.01–500 mm/s",
            ),
            (
                insert("speed_mm_s = nan"),
                "script: step 1: speed_mm_s NaN is outside 0.01–500 mm/s",
            ),
            (
                insert("depth_mm = inf"),
                "script: step 1: depth_mm inf is outside (0, 150] mm",
            ),
            (
                "[[step]]\naction = 'insert'\nentry = 'insertion_site'\naim = [nan, 0, 0]\n"
                    .to_owned(),
                "script: step 1: aim [NaN, 0, 0] has a coordinate that is not a finite number",
            ),
            (
                insert("entry_offset_mm = [0, -inf, 0]"),
                "script: step 1: entry_offset_mm [0, -inf, 0] has a coordinate that is not a \
                 finite number",
            ),
            (
                insert("aim_offset_mm = [0, 0, 1e300]"),
                "script: step 1: aim_offset_mm [0, 0, 1e300] mm has a coordinate beyond \
                 ±1000000 mm (1 km)",
            ),
            (
                "[[step]]\naction = 'palpate'\nentry = [nan, 1, 2]\n".to_owned(),
                "script: step 1: entry [NaN, 1, 2] has a coordinate that is not a finite number",
            ),
        ] {
            let e = Script::parse(&text).unwrap_err().to_string();
            assert_eq!(e, expected, "{text}");
        }
        for speed in ["0.01", "500"] {
            assert!(Script::parse(&insert(&format!("speed_mm_s = {speed}"))).is_ok());
        }
    }

    #[test]
    fn an_entry_far_from_the_skin_is_refused_when_planned() {
        let scene = box_scene();
        for (text, expected) in [
            (
                "[[step]]\naction = 'insert'\nentry = [1000000, 0, 0]\naim = 'vein_target'\n",
                "script: step 1: entry [1000000.0, 0.0, 0.0] mm is not within 50 mm of the skin",
            ),
            (
                &*format!(
                    "{}[[step]]\naction = 'palpate'\nentry = 'insertion_site'\n\
                     entry_offset_mm = [0, -60, 0]\n",
                    insert("")
                ),
                "script: step 2: entry [50.0, -60.0, 50.0] mm is not within 50 mm of the skin",
            ),
        ] {
            let script = Script::parse(text).unwrap();
            assert_eq!(script.plan(&scene).unwrap_err().to_string(), expected);
        }
        let near = insert("entry_offset_mm = [0, -40, 0]");
        assert!(Script::parse(&near).unwrap().plan(&scene).is_ok());
    }

    #[test]
    fn a_plan_longer_than_allowed_is_refused_with_its_duration() {
        // 15 mm of approach and 57 mm of depth at 0.01 mm/s: two hours and the dwells.
        let slow = Script::parse(&insert("speed_mm_s = 0.01\ndepth_mm = 57"))
            .unwrap()
            .plan(&box_scene())
            .unwrap();
        let d = slow.duration_s();
        assert!((d - (7200.0 + 2.0 * DWELL_S)).abs() < 1e-6, "{d}");
        assert_eq!(
            slow.check_duration(MAX_DURATION_S).unwrap_err().to_string(),
            "script: the planned run lasts 7200.4 s (2.00 h), longer than the 3600 s allowed; \
             pass --max-duration-s 7201 (or more) to run it"
        );
        assert!(slow.check_duration(7201.0).is_ok());
    }

    #[test]
    fn hold_keeps_the_tool_where_the_last_step_left_it() {
        let scene = box_scene();
        let plain = Script::parse(&insert("depth_mm = 20"))
            .unwrap()
            .plan(&scene)
            .unwrap();
        let held = Script::parse(&format!(
            "{}[[step]]\naction = 'hold'\nduration_s = 1.5\n",
            insert("depth_mm = 20")
        ))
        .unwrap()
        .plan(&scene)
        .unwrap();
        let end = plain.duration_s();
        assert!((held.duration_s() - end - 1.5).abs() < 1e-9);
        let there = plain.at(end);
        for dt in [0.0, 0.5, 1.0, 1.5, 2.0] {
            assert_eq!(held.at(end + dt), there, "{dt} s into the hold");
        }
        for (text, expected) in [
            (
                format!("{}[[step]]\naction = 'hold'\n", insert("")),
                "script: step 2: hold needs duration_s (seconds)",
            ),
            (
                "[[step]]\naction = 'hold'\nduration_s = 1\n".to_owned(),
                "script: step 1: hold before any move (the tool has nowhere to stay)",
            ),
            (
                format!("{}[[step]]\naction = 'hold'\nduration_s = -1\n", insert("")),
                "script: step 2: duration_s -1 is outside (0, 3600] s",
            ),
        ] {
            assert_eq!(Script::parse(&text).unwrap_err().to_string(), expected);
        }
    }

    #[test]
    fn trajectory_is_piecewise_linear_in_time() {
        let mut t = Trajectory::default();
        t.travel_to(DVec3::ZERO, DQuat::IDENTITY, 0);
        t.move_to(DVec3::new(10.0, 0.0, 0.0), DQuat::IDENTITY, 0, 5.0);
        let d = t.duration_s();
        assert!((d - (DWELL_S + 2.0)).abs() < 1e-12, "{d}");
        let mid = t.at(DWELL_S + 1.0).position_mm;
        assert!((mid.x - 5.0).abs() < 1e-9, "{mid}");
        assert_eq!(t.at(100.0).position_mm, DVec3::new(10.0, 0.0, 0.0));
    }
}
