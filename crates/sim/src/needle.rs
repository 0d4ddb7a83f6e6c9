//! The needle: approach → contact (the skin tents, C-LEM) → skin puncture → insertion through
//! the layers along its axis → the vein wall gives way (flashback), or a complication.
//!
//! The needle's tip is the tool tip; its axis is the tool's orientation applied to
//! [`NEEDLE_AXIS`]. Once the skin is punctured the axis is fixed at the entry point: lateral
//! motion is resisted by a spring-damper (`clem_haptics::NeedleAxisConstraint`), and only
//! while the tip is shallower than [`NeedleModel::redirect_depth_mm`] may the needle be
//! re-aimed (a redirection).
//!
//! Along the axis, with `s` the tip's depth past the entry point and `cut` the deepest point
//! the tip has cut to:
//! - tenting before the skin puncture: `F = k_skin · s` (the skin model's stiffness);
//! - at a membrane (fascia, vessel wall, pleura) met at depth `b`: `F = k_b · (s − b)` until it
//!   reaches the tissue's puncture force, when the tip breaks through (`cut = s`); bone never
//!   gives way;
//!   While a membrane tents, the tip is still in the tissue before it: that tissue's cutting
//!   force goes on and the tissue behind the membrane counts only once the membrane has given
//!   way, so the force has no drop before the real pop;
//! - cutting into new tissue: the tip tissue's cutting force, faded in over the last
//!   [`NeedleModel::cutting_band_mm`] before the cutting front;
//! - along the shaft: the friction of every tissue it lies in, per mm (precomputed per mm of
//!   depth when the axis is set);
//! - axial damping [`NeedleModel::axial_damping_n_s_per_m`].
//!
//! Friction and cutting are rendered as an elastoplastic contact (Hayward & Armstrong's
//! presliding spring): the shaft is stuck to the tissue at an anchor and resists with
//! `K_a · (s − anchor)` until that reaches the static limit (`static_friction_ratio` × the
//! kinetic one), then slides with the anchor at the kinetic limit (friction + cutting going
//! in, friction coming out). The force depends on position, not on the sign of a measured
//! velocity, so a needle held still stays held (up to the static limit) and quiet (position
//! noise of 0.01 mm changes it by 0.005 N), with no flip of the force when the velocity
//! estimate crosses zero.

use crate::layers::{Layers, MAX_DEPTH_MM, TissueIndex};
use crate::tissue::NeedleModel;
use clem_geom::DVec3;
use clem_haptics::{AxisConstraintParams, NeedleAxis, NeedleAxisConstraint};
use clem_scene::TissueRole;
use glam::DQuat;

/// The needle's direction in the tool frame: the stylus points along its −z axis.
pub const NEEDLE_AXIS: DVec3 = DVec3::NEG_Z;

/// The needle's outer radius, mm: an 18 G introducer needle is 1.27 mm across (ISO 9626's
/// nominal outer diameter for 18 G). The 3D view draws it at this radius and the ultrasound
/// images a reflector of this radius.
pub const NEEDLE_RADIUS_MM: f64 = 0.635;

/// How far behind the tip the skin is looked for along the axis, mm.
const LOOK_BACK_MM: f64 = 40.0;

/// After the servo's safety tripped, an inserted needle whose tip is farther than this from
/// its axis is taken out (a new pass) instead of being pulled back onto the axis, mm. The
/// axis constraint's 0.6 N/mm reaches the Touch's 3.3 N at 5.5 mm off axis; a needle in
/// tissue cannot move 3 mm sideways during a ~50 ms trip, so a pose that far off is a
/// tracking fault or a re-zeroed device, not the needle.
const REACQUIRE_OFF_AXIS_MM: f64 = 3.0;

/// The needle axis of a tool orientation.
pub fn needle_direction(orientation: DQuat) -> DVec3 {
    (orientation * NEEDLE_AXIS).normalize_or(NEEDLE_AXIS)
}

/// The orientation whose needle axis is `direction` (shortest rotation from [`NEEDLE_AXIS`]).
pub fn orientation_for(direction: DVec3) -> DQuat {
    DQuat::from_rotation_arc(NEEDLE_AXIS, direction.normalize_or(NEEDLE_AXIS))
}

/// Something that happened to the needle on a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NeedleEvent {
    /// The tip touched the skin (tenting starts) at this point.
    SkinContact {
        /// Where, mm.
        point_mm: DVec3,
    },
    /// The skin gave way: a new attempt starts.
    SkinPuncture {
        /// Entry point, mm.
        entry_mm: DVec3,
        /// Unit axis.
        axis: DVec3,
        /// The skin's outward normal at the entry.
        normal: DVec3,
        /// The axial force at the puncture, N.
        force_n: f64,
    },
    /// The tip broke through into a tissue with a membrane.
    Entered {
        /// Which tissue.
        role: TissueRole,
        /// At what depth, mm.
        depth_mm: f64,
        /// The axial force at the puncture, N.
        force_n: f64,
    },
    /// The tip reached bone, which stops it.
    BoneContact {
        /// At what depth, mm.
        depth_mm: f64,
    },
    /// The needle was re-aimed while shallow.
    Redirected {
        /// The entry point (unchanged), mm.
        entry_mm: DVec3,
        /// The new unit axis.
        axis: DVec3,
        /// The skin's outward normal at the entry.
        normal: DVec3,
    },
    /// The needle came out of the skin.
    Withdrawn,
}

/// The needle's phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NeedlePhase {
    /// Not touching the skin.
    Free,
    /// Pressing on the skin, which tents.
    Tenting {
        /// The skin point first touched, mm.
        contact_mm: DVec3,
        /// Its outward normal.
        normal: DVec3,
        /// The axis of the press.
        axis: DVec3,
    },
    /// Through the skin.
    Inserted,
}

/// What the needle does on one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NeedleOutput {
    /// Force on the tool, N.
    pub force_n: DVec3,
    /// The axial part, N (negative: resisting insertion).
    pub axial_n: f64,
    /// Tip depth past the skin (tenting depth before the puncture), mm; 0 when free.
    pub depth_mm: f64,
    /// The tissue at the tip, once inserted.
    pub tip_tissue: Option<TissueRole>,
    /// At most one event per tick.
    pub event: Option<NeedleEvent>,
}

/// The needle's state (see the [module docs](self)). Allocation-free per tick once built.
#[derive(Debug)]
pub struct Needle {
    model: NeedleModel,
    skin_stiffness_n_per_mm: f64,
    lateral: NeedleAxisConstraint,
    phase: NeedlePhase,
    axis: Option<NeedleAxis>,
    normal: DVec3,
    layers: Layers,
    /// Friction of the shaft with the tip at each whole mm of depth along the current axis, N
    /// (a prefix sum of the friction per mm, `MAX_DEPTH_MM + 1` entries).
    friction_to_mm: Vec<f64>,
    cut_mm: f64,
    /// Where the shaft is stuck to the tissue along the axis, mm of depth (the elastoplastic
    /// friction's anchor).
    anchor_mm: f64,
    /// Whether the shaft slides (kinetic limit) rather than sticks (static limit).
    sliding: bool,
    bone_reported: bool,
    /// The next tick checks that the tip is still on the axis (set by a safety trip).
    recheck_axis: bool,
}

impl Needle {
    /// A free needle with the tissue table `model`, the skin's indentation stiffness (N/mm,
    /// from the fitted skin model) and the lateral hold.
    pub fn new(
        model: NeedleModel,
        skin_stiffness_n_per_mm: f64,
        lateral: AxisConstraintParams,
    ) -> Self {
        Self {
            model,
            skin_stiffness_n_per_mm,
            lateral: NeedleAxisConstraint::new(lateral),
            phase: NeedlePhase::Free,
            axis: None,
            normal: DVec3::Z,
            layers: Layers::with_capacity(),
            friction_to_mm: Vec::with_capacity(MAX_DEPTH_MM as usize + 2),
            cut_mm: 0.0,
            anchor_mm: 0.0,
            sliding: false,
            bone_reported: false,
            recheck_axis: false,
        }
    }

    /// The phase.
    pub fn phase(&self) -> NeedlePhase {
        self.phase
    }

    /// The insertion axis, once the skin is punctured.
    pub fn axis(&self) -> Option<NeedleAxis> {
        self.axis
    }

    /// The layers along the current axis.
    pub fn layers(&self) -> &Layers {
        &self.layers
    }

    /// The tissue table.
    pub fn model(&self) -> &NeedleModel {
        &self.model
    }

    /// Forgets any contact (e.g. when the tool switches to palpation).
    pub fn reset(&mut self) {
        self.phase = NeedlePhase::Free;
        self.axis = None;
        self.recheck_axis = false;
    }

    /// Drops the contact held from earlier poses (the servo's safety tripped): a tenting
    /// needle lets go of its contact point and, on the next tick, touches the skin again from
    /// where the tip is then; an inserted needle stays in only if the next pose is within
    /// 3 mm (`REACQUIRE_OFF_AXIS_MM`) of its axis, else it is withdrawn.
    pub fn restart_contact(&mut self) {
        match self.phase {
            NeedlePhase::Tenting { .. } => self.phase = NeedlePhase::Free,
            NeedlePhase::Inserted => self.recheck_axis = true,
            NeedlePhase::Free => {}
        }
    }

    /// One tick with the tip at `tip_mm` moving at `velocity_mm_s`, pointing along the unit
    /// `direction`.
    pub fn tick(
        &mut self,
        index: &TissueIndex,
        tip_mm: DVec3,
        direction: DVec3,
        velocity_mm_s: DVec3,
    ) -> NeedleOutput {
        match self.phase {
            NeedlePhase::Free => self.free(index, tip_mm, direction),
            NeedlePhase::Tenting {
                contact_mm,
                normal,
                axis,
            } => self.tenting(index, contact_mm, normal, axis, tip_mm, velocity_mm_s),
            NeedlePhase::Inserted => self.inserted(index, tip_mm, direction, velocity_mm_s),
        }
    }

    fn free(&mut self, index: &TissueIndex, tip_mm: DVec3, direction: DVec3) -> NeedleOutput {
        let back = tip_mm - direction * LOOK_BACK_MM;
        let Some(hit) = index.skin_crossing(back, tip_mm) else {
            return NeedleOutput::default();
        };
        let normal = hit.normal;
        // Only a needle going into the skin (against its outward normal) touches it.
        if normal.dot(direction) >= 0.0 {
            return NeedleOutput::default();
        }
        self.phase = NeedlePhase::Tenting {
            contact_mm: hit.point,
            normal,
            axis: direction,
        };
        NeedleOutput {
            event: Some(NeedleEvent::SkinContact {
                point_mm: hit.point,
            }),
            ..NeedleOutput::default()
        }
    }

    fn tenting(
        &mut self,
        index: &TissueIndex,
        contact_mm: DVec3,
        normal: DVec3,
        axis: DVec3,
        tip_mm: DVec3,
        velocity_mm_s: DVec3,
    ) -> NeedleOutput {
        let Some(press) = NeedleAxis::new(contact_mm, axis) else {
            self.phase = NeedlePhase::Free;
            return NeedleOutput::default();
        };
        let depth = press.depth_mm(tip_mm);
        if depth <= 0.0 {
            self.phase = NeedlePhase::Free;
            return NeedleOutput::default();
        }
        let resist = self.skin_stiffness_n_per_mm * depth;
        let skin = *self.model.tissue(TissueRole::Skin);
        if resist >= skin.puncture_n {
            self.puncture(index, contact_mm, axis, normal);
            self.cut_mm = depth;
            // Through the skin and sliding in: the contact starts at the kinetic limit.
            self.anchor_mm = depth - skin.cutting_n / self.presliding_stiffness();
            self.sliding = true;
            return NeedleOutput {
                axial_n: -resist,
                force_n: -resist * axis,
                depth_mm: depth,
                tip_tissue: self.layers.role_at(depth, &self.model),
                event: Some(NeedleEvent::SkinPuncture {
                    entry_mm: contact_mm,
                    axis,
                    normal,
                    force_n: resist,
                }),
            };
        }
        let f = self.lateral.force(&press, tip_mm, velocity_mm_s, -resist);
        NeedleOutput {
            force_n: f.force_n,
            axial_n: -resist,
            depth_mm: depth,
            tip_tissue: None,
            event: None,
        }
    }

    /// Sets the axis at `entry_mm` and precomputes its layers and friction.
    fn puncture(&mut self, index: &TissueIndex, entry_mm: DVec3, axis: DVec3, normal: DVec3) {
        self.phase = NeedlePhase::Inserted;
        self.normal = normal;
        self.set_axis(index, entry_mm, axis);
    }

    fn set_axis(&mut self, index: &TissueIndex, entry_mm: DVec3, axis: DVec3) {
        self.axis = NeedleAxis::new(entry_mm, axis);
        index.layers_along(entry_mm, axis, &mut self.layers);
        self.friction_to_mm.clear();
        let mut total = 0.0;
        self.friction_to_mm.push(total);
        for k in 0..MAX_DEPTH_MM as usize {
            total += self
                .layers
                .role_at(k as f64 + 0.5, &self.model)
                .map_or(0.0, |r| self.model.tissue(r).friction_n_per_mm);
            self.friction_to_mm.push(total);
        }
        self.bone_reported = false;
    }

    /// Friction along the shaft with the tip at depth `s`, N (before the velocity scaling).
    fn shaft_friction_n(&self, s: f64) -> f64 {
        let s = s.clamp(0.0, MAX_DEPTH_MM - 1e-9);
        let whole = s.floor() as usize;
        let (below, above) = (self.friction_to_mm[whole], self.friction_to_mm[whole + 1]);
        below + (above - below) * (s - whole as f64)
    }

    /// The presliding stiffness, N/mm (positive).
    fn presliding_stiffness(&self) -> f64 {
        let k = self.model.presliding_stiffness_n_per_mm;
        if k.is_finite() && k > 0.0 { k } else { 1.0 }
    }

    /// The elastoplastic friction contact at depth `s` with kinetic limits `forward_n` (going
    /// in) and `backward_n` (coming out), N ≥ 0; returns the resisting force along the axis, N
    /// (positive resists insertion). Moves the anchor when the contact slides.
    fn elastoplastic(&mut self, s: f64, forward_n: f64, backward_n: f64) -> f64 {
        let k = self.presliding_stiffness();
        let stick = if self.sliding {
            1.0
        } else {
            self.model.static_friction_ratio.max(1.0)
        };
        let spring = k * (s - self.anchor_mm);
        let (hi, lo) = (forward_n * stick, -backward_n * stick);
        if spring > hi || spring < lo {
            let limit = if spring > hi { forward_n } else { -backward_n };
            self.anchor_mm = s - limit / k;
            self.sliding = true;
            limit
        } else {
            if self.sliding && spring < forward_n && spring > -backward_n {
                // The tip stopped or turned: the shaft sticks again.
                self.sliding = false;
            }
            spring
        }
    }

    fn inserted(
        &mut self,
        index: &TissueIndex,
        tip_mm: DVec3,
        direction: DVec3,
        velocity_mm_s: DVec3,
    ) -> NeedleOutput {
        let Some(axis) = self.axis else {
            self.phase = NeedlePhase::Free;
            return NeedleOutput::default();
        };
        let s = axis.depth_mm(tip_mm);
        let off_axis = std::mem::take(&mut self.recheck_axis)
            && axis.lateral_offset_mm(tip_mm).length() > REACQUIRE_OFF_AXIS_MM;
        if s < 0.0 || off_axis {
            self.reset();
            return NeedleOutput {
                event: Some(NeedleEvent::Withdrawn),
                ..NeedleOutput::default()
            };
        }
        let mut event = None;
        let angle = axis.direction.angle_between(direction).to_degrees();
        if s < self.model.redirect_depth_mm && angle > self.model.redirect_angle_deg {
            self.set_axis(index, axis.entry_mm, direction);
            self.cut_mm = s;
            event = Some(NeedleEvent::Redirected {
                entry_mm: axis.entry_mm,
                axis: direction,
                normal: self.normal,
            });
        }
        let Some(axis) = self.axis else {
            return NeedleOutput::default();
        };
        let v_axial = velocity_mm_s.dot(axis.direction);
        // The membrane (or bone) the tip presses on, if any, and its tenting force.
        let mut tent_n = 0.0;
        let mut pressing = None;
        if s > self.cut_mm {
            match self
                .layers
                .next_membrane(self.cut_mm - 1e-9, s, &self.model)
            {
                Some((boundary, role)) => {
                    let tissue = *self.model.tissue(role);
                    let tent = tissue.boundary_stiffness_n_per_mm * (s - boundary);
                    if tent >= tissue.puncture_n {
                        self.cut_mm = s;
                        event = event.or(Some(NeedleEvent::Entered {
                            role,
                            depth_mm: s,
                            force_n: tent,
                        }));
                    } else {
                        self.cut_mm = boundary;
                        pressing = Some(boundary);
                        tent_n = tent.max(0.0);
                        if role == TissueRole::Bone && !self.bone_reported {
                            self.bone_reported = true;
                            event = event.or(Some(NeedleEvent::BoneContact { depth_mm: s }));
                        }
                    }
                }
                None => self.cut_mm = s,
            }
        }
        // While a membrane tents, the tip is still in the tissue before it.
        let tip_tissue = self
            .layers
            .role_at(pressing.map_or(s, |b| b - 1e-6), &self.model);
        let tip_depth = pressing.unwrap_or(s);
        let band = self.model.cutting_band_mm.max(1e-6);
        let at_front = ((tip_depth - (self.cut_mm - band)) / band).clamp(0.0, 1.0);
        let cutting_n = tip_tissue.map_or(0.0, |r| self.model.tissue(r).cutting_n) * at_front;
        let friction_n = self.shaft_friction_n(s.min(self.cut_mm));
        let contact_n = self.elastoplastic(s, friction_n + cutting_n, friction_n);
        let damping_n = self.model.axial_damping_n_s_per_m.max(0.0) * v_axial * 1e-3;
        let resist = contact_n + tent_n + damping_n;
        let f = self.lateral.force(&axis, tip_mm, velocity_mm_s, -resist);
        NeedleOutput {
            force_n: f.force_n,
            axial_n: -resist,
            depth_mm: s,
            tip_tissue,
            event,
        }
    }
}
