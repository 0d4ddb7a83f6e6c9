use glam::DVec3;

/// The local tangent plane of a surface: a point on it and its unit normal pointing *out* of
/// the tissue (toward where the tool comes from).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactPlane {
    /// A point on the surface, mm.
    pub point_mm: DVec3,
    /// Unit outward normal.
    pub normal: DVec3,
}

impl ContactPlane {
    /// A plane through `point_mm` with normal `normal` (normalised here). `None` when the normal
    /// is zero or anything is not finite.
    pub fn new(point_mm: DVec3, normal: DVec3) -> Option<Self> {
        let n = normal.try_normalize()?;
        point_mm.is_finite().then_some(Self {
            point_mm,
            normal: n,
        })
    }

    /// Signed distance of `p_mm` from the plane, mm: positive outside, negative under the
    /// surface.
    pub fn signed_distance_mm(&self, p_mm: DVec3) -> f64 {
        (p_mm - self.point_mm).dot(self.normal)
    }

    /// The closest point of the plane to `p_mm`.
    pub fn project(&self, p_mm: DVec3) -> DVec3 {
        p_mm - self.signed_distance_mm(p_mm) * self.normal
    }
}

/// Contact parameters of a surface. Units: N/mm, N·s/m.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct SurfaceParams {
    /// Spring stiffness between proxy and tip, N/mm (for skin: the continuum model's force per
    /// indentation, or configured).
    pub stiffness_n_per_mm: f64,
    /// Damping on the normal velocity, N·s/m.
    pub damping_n_s_per_m: f64,
    /// Static friction coefficient of the proxy on the surface (0: frictionless; the proxy then
    /// sits at the tip's projection).
    pub friction: f64,
}

impl Default for SurfaceParams {
    /// Skin-like: 0.2 N/mm, 1 N·s/m, friction 0.3.
    fn default() -> Self {
        Self {
            stiffness_n_per_mm: 0.2,
            damping_n_s_per_m: 1.0,
            friction: 0.3,
        }
    }
}

/// The result of rendering one tick against a surface.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SurfaceForce {
    /// Force on the tool, N.
    pub force_n: DVec3,
    /// Whether the tip is under the surface.
    pub in_contact: bool,
    /// Depth of the tip under the surface, mm (0 when not in contact).
    pub depth_mm: f64,
    /// The proxy's position, mm (the tip itself when not in contact).
    pub proxy_mm: DVec3,
}

/// A god-object (proxy) on a locally planar surface: it follows the tip while the tip is
/// outside, and stays on the surface when the tip goes under it (sliding only when the
/// tangential spring force exceeds friction × normal force). Force
/// `F = k (proxy − tip) − b v_n n`, only while the tip is under the surface, with its normal
/// component never pulling the tool into the surface.
///
/// Force-rendering building blocks for the 1 kHz servo, allocation-free, f64:
///
/// - [`ContactPlane`] and [`GodObject`]: a proxy (god-object) spring-damper against a locally
///   planar surface. The frame thread publishes the local tangent plane of the skin under the
///   tool at display rate and the servo renders against it at 1 kHz: the *intermediate
///   representation* of Mark et al. 1996 (W. R. Mark, S. C. Randolph, M. Finch,
///   J. M. Van Verth, R. M. Taylor II, "Adding force feedback to graphics systems: issues and
///   solutions", SIGGRAPH 96, pp. 447–452). The proxy is the god-object of Zilles & Salisbury
///   1995 ("A constraint-based god-object method for haptic display", IROS 95): it stays on the
///   surface while the tip goes under it.
/// - [`LayeredSurface`]: the skin plus a stiffer layer at a depth under it (the clavicle felt on
///   palpation), so that the force–depth curve has a knee.
/// - [`NeedleAxisConstraint`]: an inserted needle's tip held on its insertion axis by a lateral
///   spring-damper, with an axial force supplied by the caller.
///
/// Units: positions in mm, velocities in mm/s, forces in N, stiffness in N/mm, damping in
/// N·s/m (the damping force is `b · v_mm_s / 1000` N).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GodObject {
    proxy_mm: DVec3,
    in_contact: bool,
}

impl GodObject {
    /// A proxy not in contact.
    pub fn new() -> Self {
        Self::default()
    }

    /// The proxy position, mm.
    pub fn proxy_mm(&self) -> DVec3 {
        self.proxy_mm
    }

    /// Whether the proxy was in contact on the last update.
    pub fn in_contact(&self) -> bool {
        self.in_contact
    }

    /// Forgets the contact (e.g. when the surface under the tool changes identity).
    pub fn reset(&mut self) {
        self.in_contact = false;
    }

    /// Moves the proxy for a tip at `tip_mm` against `plane`, and returns the spring-damper
    /// force with `params`. `velocity_mm_s` is the tip velocity.
    pub fn render(
        &mut self,
        plane: &ContactPlane,
        params: &SurfaceParams,
        tip_mm: DVec3,
        velocity_mm_s: DVec3,
    ) -> SurfaceForce {
        let d = plane.signed_distance_mm(tip_mm);
        if d.is_nan() || d >= 0.0 {
            // Outside (or NaN): the proxy follows the tip freely.
            self.proxy_mm = tip_mm;
            self.in_contact = false;
            return SurfaceForce {
                proxy_mm: tip_mm,
                ..SurfaceForce::default()
            };
        }
        let depth_mm = -d;
        let goal = plane.project(tip_mm);
        let friction = if params.friction.is_finite() {
            params.friction.max(0.0)
        } else {
            0.0
        };
        let proxy = if self.in_contact && friction > 0.0 {
            // Keep the old contact point (re-projected onto the current plane) inside the
            // friction cone: |k·offset| ≤ μ·k·depth.
            let held = plane.project(self.proxy_mm);
            let offset = held - goal;
            let max_offset = friction * depth_mm;
            let len = offset.length();
            if len > max_offset && len > 0.0 {
                goal + offset * (max_offset / len)
            } else {
                held
            }
        } else {
            goal
        };
        self.proxy_mm = proxy;
        self.in_contact = true;

        let k = params.stiffness_n_per_mm.max(0.0);
        let n = plane.normal;
        let v_n = velocity_mm_s.dot(n);
        let damping_n = -params.damping_n_s_per_m.max(0.0) * v_n * 1e-3;
        let mut force_n = k * (proxy - tip_mm) + damping_n * n;
        let normal_part = force_n.dot(n);
        if normal_part < 0.0 {
            // Never pull the tool into the surface (damping while withdrawing fast).
            force_n -= normal_part * n;
        }
        SurfaceForce {
            force_n,
            in_contact: true,
            depth_mm,
            proxy_mm: proxy,
        }
    }
}

/// A stiffer layer under the surface (e.g. the clavicle under the skin).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StiffLayer {
    /// Depth of the layer's top under the surface, mm (5–15 mm for the clavicle).
    pub depth_mm: f64,
    /// Stiffness added once the tip is past the layer's top, N/mm (several times the skin's).
    pub stiffness_n_per_mm: f64,
    /// Extra damping on the normal velocity while in the layer, N·s/m.
    pub damping_n_s_per_m: f64,
}

/// The skin with, optionally, a stiffer layer under it: the force–depth curve has slope
/// `k_skin` down to the layer and `k_skin + k_layer` past it (a knee at the layer's depth).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LayeredSurface {
    /// The skin's contact.
    pub proxy: GodObject,
}

impl LayeredSurface {
    /// A surface not in contact.
    pub fn new() -> Self {
        Self::default()
    }

    /// Renders one tick: the skin's god-object force plus, past `layer.depth_mm`, the layer's
    /// spring-damper along the normal.
    pub fn render(
        &mut self,
        plane: &ContactPlane,
        skin: &SurfaceParams,
        layer: Option<&StiffLayer>,
        tip_mm: DVec3,
        velocity_mm_s: DVec3,
    ) -> SurfaceForce {
        let mut out = self.proxy.render(plane, skin, tip_mm, velocity_mm_s);
        if let Some(layer) = layer
            && out.in_contact
            && layer.depth_mm.is_finite()
        {
            let past_mm = out.depth_mm - layer.depth_mm.max(0.0);
            if past_mm > 0.0 {
                let n = plane.normal;
                let spring = layer.stiffness_n_per_mm.max(0.0) * past_mm;
                let damping = -layer.damping_n_s_per_m.max(0.0) * velocity_mm_s.dot(n) * 1e-3;
                let normal_total = out.force_n.dot(n) + spring + damping;
                let tangential = out.force_n - out.force_n.dot(n) * n;
                out.force_n = tangential + normal_total.max(0.0) * n;
            }
        }
        out
    }
}

/// The insertion axis of a needle: where it entered and the unit direction it goes in along.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeedleAxis {
    /// The entry point (skin puncture), mm.
    pub entry_mm: DVec3,
    /// Unit direction of insertion (into the tissue).
    pub direction: DVec3,
}

impl NeedleAxis {
    /// An axis from `entry_mm` along `direction` (normalised here); `None` when degenerate.
    pub fn new(entry_mm: DVec3, direction: DVec3) -> Option<Self> {
        let d = direction.try_normalize()?;
        entry_mm.is_finite().then_some(Self {
            entry_mm,
            direction: d,
        })
    }

    /// Depth of `tip_mm` along the axis past the entry point, mm (negative: outside).
    pub fn depth_mm(&self, tip_mm: DVec3) -> f64 {
        (tip_mm - self.entry_mm).dot(self.direction)
    }

    /// The component of `tip_mm − entry` perpendicular to the axis, mm.
    pub fn lateral_offset_mm(&self, tip_mm: DVec3) -> DVec3 {
        let r = tip_mm - self.entry_mm;
        r - r.dot(self.direction) * self.direction
    }
}

/// Parameters of the lateral hold on an inserted needle. Units: N/mm, N·s/m.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct AxisConstraintParams {
    /// Lateral spring pulling the tip back to the axis, N/mm.
    pub lateral_stiffness_n_per_mm: f64,
    /// Lateral damping, N·s/m.
    pub lateral_damping_n_s_per_m: f64,
}

impl Default for AxisConstraintParams {
    /// 0.6 N/mm, 2 N·s/m (both chosen; the one default, which the procedure's session uses
    /// too). 0.6 N/mm is under the Geomagic Touch's renderable stiffness (1.02 N/mm on its
    /// softest axis, [`crate::Capabilities::geomagic_touch`]) with room for the skin's spring
    /// beside it, and reaches the Touch's 3.3 N peak at 5.5 mm off the axis, so a needle in
    /// tissue is felt held on its line without the device saturating for small deviations.
    fn default() -> Self {
        Self {
            lateral_stiffness_n_per_mm: 0.6,
            lateral_damping_n_s_per_m: 2.0,
        }
    }
}

/// The result of the axis constraint on one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AxisForce {
    /// Total force on the tool, N.
    pub force_n: DVec3,
    /// The lateral part alone, N.
    pub lateral_force_n: DVec3,
    /// Tip depth along the axis, mm.
    pub depth_mm: f64,
    /// Lateral offset of the tip from the axis, mm.
    pub lateral_offset_mm: DVec3,
}

/// An inserted needle held on its axis: lateral spring-damper `−k r⊥ − b v⊥` plus an axial force
/// along the axis supplied by the caller (friction, cutting: the sim's needle model).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NeedleAxisConstraint {
    /// The lateral parameters.
    pub params: AxisConstraintParams,
}

impl NeedleAxisConstraint {
    /// A constraint with `params`.
    pub fn new(params: AxisConstraintParams) -> Self {
        Self { params }
    }

    /// The force for a tip at `tip_mm` moving at `velocity_mm_s` on `axis`. `axial_force_n`
    /// is the force on the tool along `axis.direction`, N: negative values resist insertion
    /// (push the needle back out), positive ones pull it in.
    pub fn force(
        &self,
        axis: &NeedleAxis,
        tip_mm: DVec3,
        velocity_mm_s: DVec3,
        axial_force_n: f64,
    ) -> AxisForce {
        let dir = axis.direction;
        let offset = axis.lateral_offset_mm(tip_mm);
        let v_lat = velocity_mm_s - velocity_mm_s.dot(dir) * dir;
        let lateral_force_n = -self.params.lateral_stiffness_n_per_mm.max(0.0) * offset
            - self.params.lateral_damping_n_s_per_m.max(0.0) * v_lat * 1e-3;
        let axial = if axial_force_n.is_finite() {
            axial_force_n
        } else {
            0.0
        };
        AxisForce {
            force_n: lateral_force_n + axial * dir,
            lateral_force_n,
            depth_mm: axis.depth_mm(tip_mm),
            lateral_offset_mm: offset,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn floor() -> ContactPlane {
        ContactPlane::new(DVec3::ZERO, DVec3::Z).unwrap()
    }

    fn frictionless() -> SurfaceParams {
        SurfaceParams {
            stiffness_n_per_mm: 0.5,
            damping_n_s_per_m: 0.0,
            friction: 0.0,
        }
    }

    #[test]
    fn degenerate_planes_and_axes_are_refused() {
        assert!(ContactPlane::new(DVec3::ZERO, DVec3::ZERO).is_none());
        assert!(ContactPlane::new(DVec3::splat(f64::NAN), DVec3::Z).is_none());
        assert!(NeedleAxis::new(DVec3::ZERO, DVec3::ZERO).is_none());
        let p = ContactPlane::new(DVec3::ZERO, DVec3::new(0.0, 0.0, 2.0)).unwrap();
        assert_eq!(p.normal, DVec3::Z);
    }

    #[test]
    fn no_force_outside_and_hookean_inside() {
        let mut g = GodObject::new();
        let out = g.render(
            &floor(),
            &frictionless(),
            DVec3::new(1.0, 2.0, 3.0),
            DVec3::ZERO,
        );
        assert!(!out.in_contact);
        assert_eq!(out.force_n, DVec3::ZERO);
        assert_eq!(out.proxy_mm, DVec3::new(1.0, 2.0, 3.0));
        let out = g.render(
            &floor(),
            &frictionless(),
            DVec3::new(1.0, 2.0, -4.0),
            DVec3::ZERO,
        );
        assert!(out.in_contact);
        assert_eq!(out.depth_mm, 4.0);
        assert!((out.force_n - DVec3::new(0.0, 0.0, 2.0)).length() < 1e-12);
    }

    #[test]
    fn proxy_stays_on_the_plane() {
        // A tilted plane, a wandering tip, friction on: the proxy is always on the plane.
        let plane =
            ContactPlane::new(DVec3::new(3.0, -2.0, 1.0), DVec3::new(0.3, -0.4, 1.0)).unwrap();
        let params = SurfaceParams::default();
        let mut g = GodObject::new();
        for k in 0..2000 {
            let t = k as f64 * 1e-3;
            let tip = plane.point_mm
                + DVec3::new(20.0 * (3.0 * t).sin(), 15.0 * (2.0 * t).cos(), 0.0)
                - plane.normal * (5.0 * (7.0 * t).sin());
            let out = g.render(&plane, &params, tip, DVec3::ZERO);
            if out.in_contact {
                assert!(plane.signed_distance_mm(out.proxy_mm).abs() < 1e-9, "{k}");
                // Inside the friction cone.
                let lateral = out.proxy_mm - plane.project(tip);
                assert!(lateral.length() <= params.friction * out.depth_mm + 1e-9);
                // Never pulls into the surface.
                assert!(out.force_n.dot(plane.normal) >= -1e-12);
            }
        }
    }

    #[test]
    fn friction_holds_then_slides() {
        let params = SurfaceParams {
            friction: 0.5,
            ..frictionless()
        };
        let mut g = GodObject::new();
        g.render(&floor(), &params, DVec3::new(0.0, 0.0, -2.0), DVec3::ZERO);
        // Small lateral move (1 mm < 0.5 * 2 mm): the proxy holds, lateral force resists.
        let out = g.render(&floor(), &params, DVec3::new(1.0, 0.0, -2.0), DVec3::ZERO);
        assert!((out.proxy_mm - DVec3::ZERO).length() < 1e-12);
        assert!((out.force_n.x + 0.5).abs() < 1e-12);
        // Large move: slides, staying 1 mm behind on the cone's edge.
        let out = g.render(&floor(), &params, DVec3::new(5.0, 0.0, -2.0), DVec3::ZERO);
        assert!((out.proxy_mm - DVec3::new(4.0, 0.0, 0.0)).length() < 1e-12);
    }

    #[test]
    fn damping_resists_normal_velocity_only_in_contact() {
        let params = SurfaceParams {
            damping_n_s_per_m: 2.0,
            ..frictionless()
        };
        let mut g = GodObject::new();
        // Pressing in at 100 mm/s: damping 2 N·s/m × 0.1 m/s = 0.2 N outward on top of 0.5 N.
        let out = g.render(
            &floor(),
            &params,
            DVec3::new(0.0, 0.0, -1.0),
            DVec3::new(0.0, 0.0, -100.0),
        );
        assert!((out.force_n.z - 0.7).abs() < 1e-12);
        // Withdrawing very fast: never pulls in.
        let out = g.render(
            &floor(),
            &params,
            DVec3::new(0.0, 0.0, -1.0),
            DVec3::new(0.0, 0.0, 1000.0),
        );
        assert_eq!(out.force_n.z, 0.0);
    }

    #[test]
    fn knee_at_the_bone_layer() {
        let skin = frictionless();
        let bone = StiffLayer {
            depth_mm: 8.0,
            stiffness_n_per_mm: 2.0,
            damping_n_s_per_m: 0.0,
        };
        let mut s = LayeredSurface::new();
        let f = |s: &mut LayeredSurface, d: f64| {
            s.render(
                &floor(),
                &skin,
                Some(&bone),
                DVec3::new(0.0, 0.0, -d),
                DVec3::ZERO,
            )
            .force_n
            .z
        };
        // Slope k_skin above the layer, k_skin + k_bone below: a knee at 8 mm.
        let slope_above = (f(&mut s, 6.0) - f(&mut s, 4.0)) / 2.0;
        let slope_below = (f(&mut s, 12.0) - f(&mut s, 10.0)) / 2.0;
        assert!((slope_above - 0.5).abs() < 1e-12);
        assert!((slope_below - 2.5).abs() < 1e-12);
        assert!((f(&mut s, 8.0) - 4.0).abs() < 1e-12);
        // Continuous at the knee.
        assert!((f(&mut s, 8.0 + 1e-9) - f(&mut s, 8.0)).abs() < 1e-8);
        // Without the layer: straight line.
        let no_layer = s
            .render(
                &floor(),
                &skin,
                None,
                DVec3::new(0.0, 0.0, -12.0),
                DVec3::ZERO,
            )
            .force_n
            .z;
        assert!((no_layer - 6.0).abs() < 1e-12);
    }

    #[test]
    fn axis_constraint_resists_lateral_motion_and_passes_axial_force() {
        let axis = NeedleAxis::new(DVec3::ZERO, DVec3::new(0.0, 0.0, -1.0)).unwrap();
        let c = NeedleAxisConstraint::new(AxisConstraintParams {
            lateral_stiffness_n_per_mm: 0.5,
            lateral_damping_n_s_per_m: 1.0,
        });
        let out = c.force(
            &axis,
            DVec3::new(2.0, 0.0, -10.0),
            DVec3::new(50.0, 0.0, -5.0),
            -1.5,
        );
        assert!((out.depth_mm - 10.0).abs() < 1e-12);
        assert!((out.lateral_offset_mm - DVec3::new(2.0, 0.0, 0.0)).length() < 1e-12);
        // Lateral: −0.5 × 2 − 1 × 0.05 = −1.05 N in x; axial −1.5 N along −z = +1.5 N in z.
        assert!((out.force_n - DVec3::new(-1.05, 0.0, 1.5)).length() < 1e-12);
        assert!(out.lateral_force_n.z.abs() < 1e-15);
        let nan = c.force(&axis, DVec3::ZERO, DVec3::ZERO, f64::NAN);
        assert!(nan.force_n.is_finite());
    }
}
