//! One training session: the tool (needle or palpating finger) against the scene, tick by
//! tick, with its metrics. Deterministic: the same sequence of tool states and time steps
//! gives the same forces, events and metrics (which is what replay relies on).

use crate::SimError;
use crate::layers::TissueIndex;
use crate::metrics::{Metrics, Outcome};
use crate::needle::{Needle, NeedleEvent, NeedlePhase, needle_direction};
use crate::palpation::{Palpation, PalpationParams};
use crate::tissue::NeedleModel;
use clem_anatomy::{Scene, TissueRole, scene::landmark};
use clem_geom::DVec3;
use clem_haptics::{AxisConstraintParams, BUTTON_2, SurfaceParams, ToolState};
use clem_model::ContinuumProfile;

/// The parameter sets shipped in `params/default.toml` (fitted to the discrete LEM reference).
const DEFAULT_PARAMS: &str = include_str!("../../../params/default.toml");

/// The skin's foundation stiffness `E / L0`, N/mm³: E ≈ 80 kPa for in-vivo skin over
/// subcutis (indentation studies report tens of kPa) over L0 = 15 mm of soft tissue. Times the
/// continuum model's effective area it gives the indentation stiffness.
pub const SKIN_FOUNDATION_N_PER_MM3: f64 = 0.0053;

/// The skin's mechanics for the tool: the fitted profiles of a needle and of a fingertip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkinMechanics {
    /// The profile a needle tip makes (also what the renderer's Deformer uses while the needle
    /// tents the skin).
    pub needle: ContinuumProfile,
    /// The profile a fingertip makes.
    pub finger: ContinuumProfile,
    /// `E / L0`, N/mm³.
    pub foundation_n_per_mm3: f64,
}

#[derive(serde::Deserialize)]
struct ParamSetText {
    lambda_mm: f64,
    contact_radius_mm: f64,
    radius_mm: f64,
}

#[derive(serde::Deserialize)]
struct ParamsText {
    sets: std::collections::BTreeMap<String, ParamSetText>,
}

impl SkinMechanics {
    /// The shipped parameter sets `needle` and `finger` with [`SKIN_FOUNDATION_N_PER_MM3`].
    pub fn shipped() -> Result<Self, SimError> {
        let file: ParamsText = toml::from_str(DEFAULT_PARAMS)
            .map_err(|e| SimError::Config(format!("params/default.toml: {e}")))?;
        let set = |name: &str| -> Result<ContinuumProfile, SimError> {
            let s = file.sets.get(name).ok_or_else(|| {
                SimError::Config(format!("params/default.toml has no set '{name}'"))
            })?;
            ContinuumProfile::new(s.lambda_mm, s.contact_radius_mm, s.radius_mm)
                .map_err(|e| SimError::Config(format!("params/default.toml set {name}: {e}")))
        };
        Ok(Self {
            needle: set("needle")?,
            finger: set("finger")?,
            foundation_n_per_mm3: SKIN_FOUNDATION_N_PER_MM3,
        })
    }

    /// The skin's stiffness under a needle tip, N/mm.
    pub fn needle_stiffness_n_per_mm(&self) -> f64 {
        self.needle.stiffness_n_per_mm(self.foundation_n_per_mm3)
    }

    /// The skin's stiffness under a fingertip, N/mm.
    pub fn finger_stiffness_n_per_mm(&self) -> f64 {
        self.finger.stiffness_n_per_mm(self.foundation_n_per_mm3)
    }
}

/// Everything a session is configured with.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionConfig {
    /// The skin.
    pub skin: SkinMechanics,
    /// The needle's tissue table.
    pub needle: NeedleModel,
    /// Lateral hold of an inserted needle.
    pub lateral: AxisConstraintParams,
    /// Palpation (its skin stiffness is the finger's, unless set otherwise).
    pub palpation: PalpationParams,
}

impl SessionConfig {
    /// The shipped skin parameters and the default tissue table.
    pub fn shipped() -> Result<Self, SimError> {
        let skin = SkinMechanics::shipped()?;
        let finger_k = skin.finger_stiffness_n_per_mm();
        Ok(Self {
            skin,
            needle: NeedleModel::default(),
            lateral: AxisConstraintParams {
                lateral_stiffness_n_per_mm: 0.6,
                lateral_damping_n_s_per_m: 2.0,
            },
            palpation: PalpationParams {
                skin: SurfaceParams {
                    stiffness_n_per_mm: finger_k,
                    damping_n_s_per_m: 1.0,
                    friction: 0.3,
                },
                bone_stiffness_n_per_mm: (6.0 * finger_k).max(1.0),
                bone_damping_n_s_per_m: 2.0,
                bone_padding_mm: 2.0,
            },
        })
    }
}

/// What the tool is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ToolMode {
    /// An introducer needle.
    #[default]
    Needle,
    /// A fingertip (palpation), selected by holding [`BUTTON_2`].
    Palpate,
}

/// What the frame thread needs from the servo thread each frame (`Copy`, published through a
/// lock-free slot).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Snapshot {
    /// Ticks so far.
    pub tick: u64,
    /// Session time, s.
    pub time_s: f64,
    /// The tool tip, mm.
    pub tip_mm: DVec3,
    /// The tool's axis (needle direction), unit.
    pub direction: DVec3,
    /// Needle or finger.
    pub mode: ToolMode,
    /// The force on the tool, N (before the servo's safety).
    pub force_n: DVec3,
    /// The axial force on the needle, N (negative resists insertion); for the finger, the
    /// normal force.
    pub axial_n: f64,
    /// Depth of the tip past the skin (or of the finger into it), mm.
    pub depth_mm: f64,
    /// The skin's dent to draw: `(rest point, displaced point)`, mm; `None` when not pressed.
    pub skin_contact: Option<(DVec3, DVec3)>,
    /// Which profile the dent uses (the needle's or the finger's).
    pub dent_mode: ToolMode,
    /// Whether the needle is through the skin.
    pub inserted: bool,
    /// The entry point and unit axis of an inserted needle.
    pub needle_axis: Option<(DVec3, DVec3)>,
    /// The tissue at the needle tip.
    pub tip_tissue: Option<TissueRole>,
    /// The metrics so far.
    pub metrics: Metrics,
    /// The number of events so far.
    pub events: u64,
}

/// The session.
#[derive(Debug)]
pub struct Session {
    index: TissueIndex,
    config: SessionConfig,
    needle: Needle,
    palpation: Palpation,
    notch: Option<DVec3>,
    snapshot: Snapshot,
}

/// What one tick gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickOutput {
    /// Force on the tool, N.
    pub force_n: DVec3,
    /// The needle event of this tick, if any.
    pub event: Option<NeedleEvent>,
}

impl Session {
    /// A session on `scene` (which needs a skin) with `config`.
    pub fn new(scene: &Scene, config: SessionConfig) -> Result<Self, SimError> {
        let index = TissueIndex::new(scene)?;
        let needle = Needle::new(
            config.needle.clone(),
            config.skin.needle_stiffness_n_per_mm(),
            config.lateral,
        );
        Ok(Self {
            index,
            needle,
            palpation: Palpation::new(),
            notch: scene.landmark(landmark::STERNAL_NOTCH),
            config,
            snapshot: Snapshot::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SessionConfig {
        &self.config
    }

    /// The scene's tissues as indexed for ray casts.
    pub fn index(&self) -> &TissueIndex {
        &self.index
    }

    /// The state after the last tick.
    pub fn snapshot(&self) -> &Snapshot {
        &self.snapshot
    }

    /// The metrics so far.
    pub fn metrics(&self) -> &Metrics {
        &self.snapshot.metrics
    }

    /// Drops the contact the tool held from earlier poses, because the servo's safety tripped
    /// (see [`Needle::restart_contact`]; the fingertip's proxy is placed anew from the next
    /// pose). Replays call it at the same tick.
    pub fn restart_contact(&mut self) {
        self.needle.restart_contact();
        self.palpation.reset();
    }

    /// Marks the session as stopped by the user or the safety layer.
    pub fn abort(&mut self) {
        self.snapshot.metrics.aborted = true;
    }

    /// One servo tick: the tool state `tool` (velocity filled in), `dt_s` since the last.
    /// Allocation-free.
    pub fn tick(&mut self, tool: &ToolState, dt_s: f64) -> TickOutput {
        let s = &mut self.snapshot;
        s.tick += 1;
        if dt_s.is_finite() && dt_s > 0.0 {
            s.time_s += dt_s;
        }
        s.metrics.time_s = s.time_s;
        let tip = tool.position_mm;
        let velocity = tool.velocity_mm_s.unwrap_or(DVec3::ZERO);
        let direction = needle_direction(tool.orientation);
        let mode = if tool.buttons & BUTTON_2 != 0 {
            ToolMode::Palpate
        } else {
            ToolMode::Needle
        };
        if mode != s.mode {
            self.needle.reset();
            self.palpation.reset();
        }
        s.mode = mode;
        s.tip_mm = tip;
        s.direction = direction;
        let mut event = None;
        match mode {
            ToolMode::Palpate => {
                let out = self
                    .palpation
                    .tick(&self.index, &self.config.palpation, tip, velocity);
                s.force_n = out.force_n;
                s.axial_n = out.force_n.length();
                s.depth_mm = out.depth_mm;
                s.skin_contact = out.in_contact.then_some((out.contact_mm, tip));
                s.dent_mode = ToolMode::Palpate;
                s.inserted = false;
                s.needle_axis = None;
                s.tip_tissue = None;
            }
            ToolMode::Needle => {
                let out = self.needle.tick(&self.index, tip, direction, velocity);
                s.force_n = out.force_n;
                s.axial_n = out.axial_n;
                s.depth_mm = out.depth_mm;
                s.tip_tissue = out.tip_tissue;
                s.dent_mode = ToolMode::Needle;
                s.skin_contact = match self.needle.phase() {
                    NeedlePhase::Tenting { contact_mm, .. } => Some((contact_mm, tip)),
                    _ => None,
                };
                s.inserted = self.needle.phase() == NeedlePhase::Inserted;
                s.needle_axis = self
                    .needle
                    .axis()
                    .filter(|_| s.inserted)
                    .map(|a| (a.entry_mm, a.direction));
                if s.inserted {
                    s.metrics.max_depth_mm = s.metrics.max_depth_mm.max(out.depth_mm);
                }
                event = out.event;
                if let Some(e) = event {
                    s.events += 1;
                    record_event(&mut s.metrics, &e, s.time_s, self.notch);
                }
            }
        }
        TickOutput {
            force_n: s.force_n,
            event,
        }
    }
}

/// Updates the metrics for one needle event at session time `t`.
fn record_event(m: &mut Metrics, e: &NeedleEvent, t: f64, notch: Option<DVec3>) {
    match *e {
        NeedleEvent::SkinContact { .. } => {
            m.first_contact_s.get_or_insert(t);
        }
        NeedleEvent::SkinPuncture {
            entry_mm,
            axis,
            normal,
            ..
        } => {
            m.attempts += 1;
            set_angles(m, entry_mm, axis, normal, notch);
        }
        NeedleEvent::Redirected {
            entry_mm,
            axis,
            normal,
        } => {
            m.redirections += 1;
            set_angles(m, entry_mm, axis, normal, notch);
        }
        NeedleEvent::Entered { role, .. } => match role {
            TissueRole::Vein => {
                m.flashback_s.get_or_insert(t);
            }
            TissueRole::Artery => {
                m.arterial_puncture = true;
                m.first_complication
                    .get_or_insert(Outcome::ArterialPuncture);
            }
            TissueRole::Lung => {
                m.pneumothorax = true;
                m.first_complication.get_or_insert(Outcome::Pneumothorax);
            }
            _ => {}
        },
        NeedleEvent::BoneContact { .. } => m.bone_contacts += 1,
        NeedleEvent::Withdrawn => {}
    }
}

/// Angle between the needle and the skin surface, and to the notch, at a puncture or a
/// redirection.
fn set_angles(m: &mut Metrics, entry: DVec3, axis: DVec3, normal: DVec3, notch: Option<DVec3>) {
    // The angle to the surface is 90° minus the angle to the (inward) normal.
    let to_normal = axis.angle_between(-normal).to_degrees();
    m.angle_to_skin_deg = Some(90.0 - to_normal);
    m.angle_to_notch_deg = notch
        .and_then(|n| (n - entry).try_normalize())
        .map(|d| axis.angle_between(d).to_degrees());
}
