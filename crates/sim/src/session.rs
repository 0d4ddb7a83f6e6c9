use crate::SimError;
use crate::layers::TissueIndex;
use crate::mapping::HapticMapping;
use crate::metrics::{Metrics, NEAR_MISS_RANGE_MM, Outcome};
use crate::needle::{Needle, NeedleEvent, NeedlePhase, needle_direction};
use crate::palpation::{Palpation, PalpationParams, bone_layer_depth_mm};
use crate::tissue::NeedleModel;
use clem_geom::DVec3;
use clem_haptics::{AxisConstraintParams, BUTTON_2, Capabilities, SurfaceParams, ToolState};
use clem_model::{AnyProfile, ContinuumProfile};
use clem_scene::{Scene, TissueRole, landmark};
use std::sync::Arc;

/// One tool's skin, from one parameter set: the dent's shape and the force per depth of the
/// same material.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ToolMaterial {
    /// The set's name (`needle`, `finger`, or the user's).
    pub set: String,
    /// Where it came from: the file (or "shipped") and the set's source text (not part of
    /// the serialised configuration a log's header keeps: a replay of the same numbers read
    /// from a copied file matches).
    #[serde(skip)]
    pub source: String,
    /// The dent's shape (either model).
    pub profile: AnyProfile,
    /// The skin's indentation stiffness under this tool, N/mm.
    pub stiffness_n_per_mm: f64,
}

impl ToolMaterial {
    /// Checks that the stiffness is a positive number.
    pub fn new(
        set: impl Into<String>,
        source: impl Into<String>,
        profile: AnyProfile,
        stiffness_n_per_mm: f64,
    ) -> Result<Self, SimError> {
        let set = set.into();
        if !(stiffness_n_per_mm.is_finite() && stiffness_n_per_mm > 0.0) {
            return Err(SimError::Config(format!(
                "parameter set '{set}': the stiffness must be a positive number of N/mm, not {stiffness_n_per_mm}"
            )));
        }
        Ok(Self {
            set,
            source: source.into(),
            profile,
            stiffness_n_per_mm,
        })
    }

    /// The model's name as parameter files write it: `"clem"` or `"continuum"`.
    pub fn model_name(&self) -> &'static str {
        match self.profile {
            AnyProfile::Clem(_) => "clem",
            AnyProfile::Continuum(_) => "continuum",
        }
    }
}

/// The skin's mechanics for the tools: the needle's and the fingertip's parameter sets.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SkinMechanics {
    /// Under a needle tip (also the dent drawn while the needle tents the skin).
    pub needle: ToolMaterial,
    /// Under a fingertip.
    pub finger: ToolMaterial,
}

/// The shipped sets of `params/default.toml` (docs/default-parameters.md: one LEM material,
/// E 20 kPa, L0 10 mm, k 0.085 N/mm; an 18 G needle and a 5 mm fingertip). The test
/// `crates/cli/tests/defaults.rs` checks that these equal the file's sets.
pub mod shipped {
    /// The needle set: continuum λ (mm), contact radius (mm), cut-off R (mm), stiffness (N/mm).
    pub const NEEDLE: (f64, f64, f64, f64) = (
        6.515811000327741,
        0.5467938416552307,
        15.0,
        0.20490760263258812,
    );
    /// The finger set, as [`NEEDLE`].
    pub const FINGER: (f64, f64, f64, f64) = (
        6.518943277729683,
        4.915581717149328,
        20.0,
        0.7769703467190836,
    );
    /// The sets' sources.
    pub const SOURCE: &str =
        "shipped params/default.toml (discrete LEM reference, docs/default-parameters.md)";
}

impl SkinMechanics {
    /// The shipped sets `needle` and `finger` (those of `params/default.toml`).
    pub fn shipped() -> Result<Self, SimError> {
        let set = |name: &str, (lambda, a, r, k): (f64, f64, f64, f64)| {
            let profile = ContinuumProfile::new(lambda, a, r)
                .map_err(|e| SimError::Config(format!("shipped set {name}: {e}")))?;
            ToolMaterial::new(name, shipped::SOURCE, profile.into(), k)
        };
        Ok(Self {
            needle: set("needle", shipped::NEEDLE)?,
            finger: set("finger", shipped::FINGER)?,
        })
    }
}

/// Everything a session is configured with.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SessionConfig {
    /// The skin.
    pub skin: SkinMechanics,
    /// The needle's tissue table.
    pub needle: NeedleModel,
    /// Lateral hold of an inserted needle.
    pub lateral: AxisConstraintParams,
    /// Palpation: the skin's damping and friction, and the bone's own stiffness and damping
    /// (the skin's stiffness is the finger set's; the haptic mapping may lower the bone's
    /// stiffness and raise its damping for the device).
    pub palpation: PalpationParams,
    /// The device the forces are rendered on: its limits decide the [`HapticMapping`].
    pub device: Capabilities,
}

impl Default for SessionConfig {
    /// The shipped numbers: [`Self::shipped`].
    fn default() -> Self {
        match Self::shipped() {
            Ok(config) => config,
            // The shipped constants are valid: `the_shipped_configuration_is_the_default` tests it.
            Err(e) => unreachable!("the shipped session configuration is invalid: {e}"),
        }
    }
}

impl SessionConfig {
    /// The shipped skin parameters and the default tissue table, on a Geomagic Touch.
    pub fn shipped() -> Result<Self, SimError> {
        Ok(Self::with_skin(SkinMechanics::shipped()?))
    }

    /// The default tissue table and palpation with the skin `skin`, on a Geomagic Touch.
    pub fn with_skin(skin: SkinMechanics) -> Self {
        Self {
            palpation: PalpationParams {
                skin: SurfaceParams {
                    stiffness_n_per_mm: skin.finger.stiffness_n_per_mm,
                    damping_n_s_per_m: 1.0,
                    friction: 0.3,
                },
                // Bone under 2 mm of incompressible soft tissue: six times the skin's
                // stiffness (chosen; the mapping bounds it by the device's).
                bone_stiffness_n_per_mm: 6.0 * skin.finger.stiffness_n_per_mm,
                bone_damping_n_s_per_m: 2.0,
                bone_padding_mm: 2.0,
            },
            skin,
            needle: NeedleModel::default(),
            lateral: AxisConstraintParams::default(),
            device: Capabilities::geomagic_touch(),
        }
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
    /// The tissue's force on the tool, N (before the haptic mapping and the servo's safety).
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
///
/// One training session: the tool (needle or palpating finger) against the scene, tick by
/// tick, with its metrics. Deterministic: the same sequence of tool states and time steps
/// gives the same forces, events and metrics (which is what replay relies on).
#[derive(Debug)]
pub struct Session {
    index: Arc<TissueIndex>,
    config: SessionConfig,
    mapping: HapticMapping,
    palpation_params: PalpationParams,
    needle: Needle,
    palpation: Palpation,
    notch: Option<DVec3>,
    snapshot: Snapshot,
}

/// What one tick gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickOutput {
    /// Force to render on the device, N: the tissue's force ([`Snapshot::force_n`]) through
    /// the [`HapticMapping`], before the servo's safety.
    pub force_n: DVec3,
    /// The needle event of this tick, if any.
    pub event: Option<NeedleEvent>,
}

impl Session {
    /// A session on `scene` (which needs a skin) with `config`. The [`HapticMapping`] for
    /// `config.device` is derived here, the one place the rendered stiffnesses are set: the
    /// finger's knee from the stiff layer under the scene's `clavicle_point` (else under the
    /// `insertion_site`, else [`crate::mapping::DEFAULT_KNEE_DEPTH_MM`]).
    pub fn new(scene: &Scene, config: SessionConfig) -> Result<Self, SimError> {
        Self::with_index(scene, Arc::new(TissueIndex::new(scene)?), config)
    }

    /// As [`Self::new`], with `scene`'s tissues already indexed (`index`, shared by the
    /// attempts of a [`crate::LiveSession`]).
    pub fn with_index(
        scene: &Scene,
        index: Arc<TissueIndex>,
        config: SessionConfig,
    ) -> Result<Self, SimError> {
        let padding = config.palpation.bone_padding_mm;
        let knee_depth_mm = [landmark::CLAVICLE_POINT, landmark::INSERTION_SITE]
            .into_iter()
            .filter_map(|name| scene.landmark(name))
            .find_map(|point| bone_layer_depth_mm(&index, padding, point))
            .unwrap_or(crate::mapping::DEFAULT_KNEE_DEPTH_MM);
        let mapping = HapticMapping::derive(
            &config.device,
            &config.skin,
            &config.needle,
            &config.palpation,
            knee_depth_mm,
        );
        let mut needle_model = config.needle.clone();
        needle_model.axial_damping_n_s_per_m = mapping.needle_axial_damping_n_s_per_m;
        needle_model.tissues[crate::tissue::role_index(TissueRole::Bone)]
            .boundary_stiffness_n_per_mm = mapping.needle_bone_stiffness_n_per_mm;
        let palpation_params = PalpationParams {
            skin: SurfaceParams {
                stiffness_n_per_mm: config.skin.finger.stiffness_n_per_mm,
                ..config.palpation.skin
            },
            bone_stiffness_n_per_mm: mapping.finger_bone_stiffness_n_per_mm,
            bone_damping_n_s_per_m: mapping.finger_bone_damping_n_s_per_m,
            ..config.palpation
        };
        let needle = Needle::new(
            needle_model,
            config.skin.needle.stiffness_n_per_mm,
            config.lateral,
        );
        Ok(Self {
            index,
            needle,
            palpation: Palpation::new(),
            notch: scene.landmark(landmark::STERNAL_NOTCH),
            mapping,
            palpation_params,
            config,
            snapshot: Snapshot::default(),
        })
    }

    /// How the forces are rendered on the configured device.
    pub fn mapping(&self) -> &HapticMapping {
        &self.mapping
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
                    .tick(&self.index, &self.palpation_params, tip, velocity);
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
                    let m = &mut s.metrics;
                    for (role, closest) in [
                        (TissueRole::Artery, &mut m.closest_artery_mm),
                        (TissueRole::Lung, &mut m.closest_pleura_mm),
                    ] {
                        let within = closest.unwrap_or(NEAR_MISS_RANGE_MM);
                        if let Some(d) = self.index.nearest_distance_mm(role, tip, within) {
                            *closest = Some(d.min(within));
                        }
                    }
                }
                event = out.event;
                if let Some(e) = event {
                    s.events += 1;
                    record_event(&mut s.metrics, &e, s.time_s, self.notch);
                }
            }
        }
        let scale = match mode {
            ToolMode::Needle => self.mapping.needle_scale,
            ToolMode::Palpate => self.mapping.finger_scale,
        };
        TickOutput {
            force_n: s.force_n * scale,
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
                m.closest_artery_mm = Some(0.0);
                m.first_complication
                    .get_or_insert(Outcome::ArterialPuncture);
            }
            TissueRole::Lung => {
                m.pneumothorax = true;
                m.closest_pleura_mm = Some(0.0);
                m.first_complication.get_or_insert(Outcome::Pneumothorax);
            }
            _ => {}
        },
        NeedleEvent::BoneContact { .. } => m.bone_contacts += 1,
        NeedleEvent::Withdrawn => {}
    }
}

/// Angle between the needle and the skin surface, and its heading off the notch along the
/// skin (both projected onto the tangent plane at the entry; `None` for a needle along the
/// normal), at a puncture or a redirection.
fn set_angles(m: &mut Metrics, entry: DVec3, axis: DVec3, normal: DVec3, notch: Option<DVec3>) {
    // The angle to the surface is 90° minus the angle to the (inward) normal.
    let to_normal = axis.angle_between(-normal).to_degrees();
    m.angle_to_skin_deg = Some(90.0 - to_normal);
    let along_skin = |d: DVec3| (d - normal * d.dot(normal)).try_normalize();
    m.angle_to_notch_deg = notch
        .and_then(|n| along_skin(n - entry))
        .zip(along_skin(axis))
        .map(|(to_notch, heading)| heading.angle_between(to_notch).to_degrees());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_notch_angle_is_the_heading_along_the_skin() {
        // Skin facing -y (outward normal), the notch 100 mm along +x in the skin's plane.
        let (entry, normal, notch) = (DVec3::ZERO, -DVec3::Y, DVec3::new(100.0, 0.0, 0.0));
        let mut m = Metrics::default();
        let at = |m: &mut Metrics, axis: DVec3| {
            set_angles(m, entry, axis.normalize(), normal, Some(notch));
            (m.angle_to_skin_deg.unwrap(), m.angle_to_notch_deg)
        };
        // 40° into the body, heading straight at the notch: 40° to the skin, 0° off the notch
        // (the 3D angle would be 40°).
        let (skin, heading) = at(
            &mut m,
            DVec3::new(40f64.to_radians().cos(), 40f64.to_radians().sin(), 0.0),
        );
        assert!(
            (skin - 40.0).abs() < 1e-9 && heading.unwrap() < 1e-6,
            "{skin} {heading:?}"
        );
        // Heading 25° off the notch along the skin, whatever the descent.
        let along = DVec3::new(25f64.to_radians().cos(), 0.0, 25f64.to_radians().sin());
        let (_, heading) = at(&mut m, along + DVec3::Y * 0.8);
        assert!((heading.unwrap() - 25.0).abs() < 1e-9, "{heading:?}");
        // Straight in along the normal: no heading.
        assert_eq!(at(&mut m, DVec3::Y).1, None);
    }

    #[test]
    fn the_shipped_configuration_is_the_default() {
        assert_eq!(
            Some(SessionConfig::default()),
            SessionConfig::shipped().ok()
        );
    }
}
