use glam::DVec3;

use crate::device::ToolState;
use crate::render::{
    AxisConstraintParams, ContactPlane, LayeredSurface, NeedleAxis, NeedleAxisConstraint,
    StiffLayer, SurfaceForce, SurfaceParams,
};
use crate::slot::{SlotReader, SlotWriter, slot};

/// Computes the force on the tool, once per servo tick.
///
/// Runs on the servo thread: implementations must not allocate, lock a mutex shared with
/// rendering, or do IO. Their inputs from other threads come through lock-free slots
/// ([`crate::slot()`]) they own.
///
/// The [`ForceField`] trait the servo calls every tick, and [`SurfaceField`], a ready-made field
/// that renders the skin (and a stiff layer under it) against a contact published by the frame
/// thread.
pub trait ForceField: Send {
    /// The force on the tool, N, device frame, for the tool state `tool` (its velocity is
    /// always `Some`: measured by the device or estimated by the servo). `dt_s` is the time
    /// since the previous tick, s.
    fn force(&mut self, tool: &ToolState, dt_s: f64) -> DVec3;

    /// Whether the field's own inputs (e.g. the contact published by the frame thread) are
    /// fresh. Called after [`force`](Self::force) on every tick; `false` makes the servo's
    /// watchdog ramp the force to zero.
    fn inputs_fresh(&self) -> bool {
        true
    }

    /// Called by the servo when its safety trips (a fault ramps the force down, or the
    /// emergency stop engages): the field forgets any contact state it keeps from earlier
    /// poses (a stored contact point, a proxy), so that contact is re-acquired from the next
    /// pose it is given. Runs on the servo thread: must not allocate.
    fn restart_contact(&mut self) {}
}

impl<F: FnMut(&ToolState, f64) -> DVec3 + Send> ForceField for F {
    fn force(&mut self, tool: &ToolState, dt_s: f64) -> DVec3 {
        self(tool, dt_s)
    }
}

impl ForceField for Box<dyn ForceField> {
    fn force(&mut self, tool: &ToolState, dt_s: f64) -> DVec3 {
        (**self).force(tool, dt_s)
    }
    fn inputs_fresh(&self) -> bool {
        (**self).inputs_fresh()
    }
    fn restart_contact(&mut self) {
        (**self).restart_contact();
    }
}

/// A field that never pushes.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoForce;

impl ForceField for NoForce {
    fn force(&mut self, _tool: &ToolState, _dt_s: f64) -> DVec3 {
        DVec3::ZERO
    }
}

/// What the frame thread publishes for [`SurfaceField`] at display rate: the local surface
/// under the tool, in the device frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LocalContact {
    /// The local tangent plane of the skin near the tool; `None` when no surface is near
    /// (no force).
    pub plane: Option<ContactPlane>,
    /// A stiffer layer under the skin here (the clavicle), if any.
    pub layer: Option<StiffLayer>,
}

/// Publishes [`LocalContact`]s from the frame thread (lock-free).
#[derive(Debug)]
pub struct ContactPublisher {
    writer: SlotWriter<LocalContact>,
}

impl ContactPublisher {
    /// Publishes the local contact for the servo to render against from its next tick.
    pub fn publish(&mut self, contact: LocalContact) {
        self.writer.write(contact);
    }
}

/// Configuration of a [`SurfaceField`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceFieldConfig {
    /// The skin's contact parameters.
    pub skin: SurfaceParams,
    /// The contact is stale when no new one was published for this long, s (the frame thread
    /// publishes every frame, so a few frames' worth).
    pub stale_after_s: f64,
}

impl Default for SurfaceFieldConfig {
    /// Skin defaults, stale after 100 ms (six frames at 60 Hz).
    fn default() -> Self {
        Self {
            skin: SurfaceParams::default(),
            stale_after_s: 0.1,
        }
    }
}

/// Renders the skin (god-object against the published plane, plus the stiff layer) at servo
/// rate. Stale when no contact was published for `stale_after_s` of servo time.
#[derive(Debug)]
pub struct SurfaceField {
    config: SurfaceFieldConfig,
    reader: SlotReader<LocalContact>,
    surface: LayeredSurface,
    age_s: f64,
    last: SurfaceForce,
}

impl SurfaceField {
    /// A field and the publisher the frame thread uses to feed it. It starts stale until the
    /// first contact is published.
    pub fn new(config: SurfaceFieldConfig) -> (Self, ContactPublisher) {
        let (writer, reader) = slot(LocalContact::default());
        (
            Self {
                config,
                reader,
                surface: LayeredSurface::new(),
                age_s: f64::INFINITY,
                last: SurfaceForce::default(),
            },
            ContactPublisher { writer },
        )
    }

    /// The last tick's rendering result (proxy, depth, force).
    pub fn last(&self) -> &SurfaceForce {
        &self.last
    }
}

impl ForceField for SurfaceField {
    fn force(&mut self, tool: &ToolState, dt_s: f64) -> DVec3 {
        let (contact, new) = self.reader.read_new();
        let contact = *contact;
        if new {
            self.age_s = 0.0;
        } else if dt_s.is_finite() && dt_s > 0.0 {
            self.age_s += dt_s;
        }
        self.last = match contact.plane {
            Some(plane) => self.surface.render(
                &plane,
                &self.config.skin,
                contact.layer.as_ref(),
                tool.position_mm,
                tool.velocity_mm_s.unwrap_or(DVec3::ZERO),
            ),
            None => {
                self.surface.proxy.reset();
                SurfaceForce {
                    proxy_mm: tool.position_mm,
                    ..SurfaceForce::default()
                }
            }
        };
        self.last.force_n
    }

    fn inputs_fresh(&self) -> bool {
        self.age_s <= self.config.stale_after_s
    }

    fn restart_contact(&mut self) {
        // The proxy's friction hold is dropped: it is placed anew from the next pose.
        self.surface.proxy.reset();
    }
}

/// A representative servo load without a scene: the skin god-object on a fixed plane with the
/// clavicle layer under it, plus an inserted needle held on its axis with a depth-dependent
/// axial force — the pieces the procedure composes on every tick. Used by the servo benchmark
/// and by `clem bench` to measure tick compute time.
#[derive(Clone, Debug)]
pub struct ReferenceField {
    plane: ContactPlane,
    skin: SurfaceParams,
    layer: StiffLayer,
    surface: LayeredSurface,
    axis: NeedleAxis,
    needle: NeedleAxisConstraint,
}

impl Default for ReferenceField {
    fn default() -> Self {
        Self::new()
    }
}

impl ReferenceField {
    /// Skin z = 0 (normal +z) at 0.2 N/mm, a layer 8 mm down at +1.0 N/mm, a needle entered at
    /// the origin along −z.
    pub fn new() -> Self {
        Self {
            plane: ContactPlane {
                point_mm: DVec3::ZERO,
                normal: DVec3::Z,
            },
            skin: SurfaceParams::default(),
            layer: StiffLayer {
                depth_mm: 8.0,
                stiffness_n_per_mm: 1.0,
                damping_n_s_per_m: 0.5,
            },
            surface: LayeredSurface::new(),
            axis: NeedleAxis {
                entry_mm: DVec3::ZERO,
                direction: -DVec3::Z,
            },
            needle: NeedleAxisConstraint::new(AxisConstraintParams::default()),
        }
    }
}

impl ForceField for ReferenceField {
    fn force(&mut self, tool: &ToolState, _dt_s: f64) -> DVec3 {
        let v = tool.velocity_mm_s.unwrap_or(DVec3::ZERO);
        // Contact on a point 5 mm beside the needle (the other hand palpating, as it were).
        let palpation_tip = tool.position_mm + DVec3::new(5.0, 0.0, 0.0);
        let skin =
            self.surface
                .render(&self.plane, &self.skin, Some(&self.layer), palpation_tip, v);
        let depth = self.axis.depth_mm(tool.position_mm);
        // Friction along the inserted length plus a cutting force, resisting insertion.
        let axial = if depth > 0.0 {
            -(0.02 * depth + 0.3) * v.dot(self.axis.direction).signum()
        } else {
            0.0
        };
        let needle = self.needle.force(&self.axis, tool.position_mm, v, axial);
        skin.force_n + needle.force_n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closures_are_fields() {
        let mut f = |t: &ToolState, _dt: f64| -t.position_mm;
        let tool = ToolState {
            position_mm: DVec3::X,
            ..ToolState::default()
        };
        assert_eq!(ForceField::force(&mut f, &tool, 1e-3), -DVec3::X);
        assert!(f.inputs_fresh());
        assert_eq!(NoForce.force(&tool, 1e-3), DVec3::ZERO);
    }

    #[test]
    fn surface_field_goes_stale_without_publications() {
        let (mut field, mut publisher) = SurfaceField::new(SurfaceFieldConfig::default());
        let tool = ToolState {
            position_mm: DVec3::new(0.0, 0.0, -2.0),
            velocity_mm_s: Some(DVec3::ZERO),
            ..ToolState::default()
        };
        field.force(&tool, 1e-3);
        assert!(!field.inputs_fresh(), "stale before the first contact");
        publisher.publish(LocalContact {
            plane: ContactPlane::new(DVec3::ZERO, DVec3::Z),
            layer: None,
        });
        let f = field.force(&tool, 1e-3);
        assert!(field.inputs_fresh());
        assert!((f.z - 0.4).abs() < 1e-12, "{f}");
        for _ in 0..99 {
            field.force(&tool, 1e-3);
        }
        assert!(field.inputs_fresh());
        field.force(&tool, 1e-3);
        field.force(&tool, 1e-3);
        assert!(
            !field.inputs_fresh(),
            "stale after 100 ms without a new contact"
        );
        publisher.publish(LocalContact::default());
        assert_eq!(field.force(&tool, 1e-3), DVec3::ZERO);
        assert!(field.inputs_fresh());
    }
}
