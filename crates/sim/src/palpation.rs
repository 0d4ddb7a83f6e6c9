//! Palpation: the fingertip (the tool in palpation mode) pressing the skin, with the bone
//! under it (the clavicle) felt as a much stiffer layer once the skin is pressed down to it.

use crate::layers::TissueIndex;
use clem_geom::DVec3;
use clem_haptics::{ContactPlane, LayeredSurface, StiffLayer, SurfaceParams};

/// How far from the skin the fingertip looks for it, mm.
const NEAR_MM: f64 = 25.0;
/// How deep under the skin bone is looked for, mm.
const BONE_SEARCH_MM: f64 = 40.0;

/// Palpation parameters. Units: N/mm, N·s/m.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PalpationParams {
    /// The skin under a fingertip: spring, damping and friction of the proxy.
    pub skin: SurfaceParams,
    /// Stiffness added once the skin is pressed down to the bone, N/mm.
    pub bone_stiffness_n_per_mm: f64,
    /// Damping added in the bone layer, N·s/m.
    pub bone_damping_n_s_per_m: f64,
    /// The soft tissue over bone that cannot be compressed further, mm: the stiff layer starts
    /// this much above the bone's surface.
    pub bone_padding_mm: f64,
}

/// What palpation does on one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PalpationOutput {
    /// Force on the tool, N.
    pub force_n: DVec3,
    /// Whether the fingertip presses the skin.
    pub in_contact: bool,
    /// How deep, mm.
    pub depth_mm: f64,
    /// The skin point pressed (the proxy's rest point on the skin), mm.
    pub contact_mm: DVec3,
    /// Depth of the bone layer under that point, mm (infinite when there is none).
    pub bone_depth_mm: f64,
}

/// The palpating fingertip: a god-object proxy on the skin's local tangent plane, which is
/// found each tick as the skin point nearest the proxy, and the bone under it.
#[derive(Debug, Default)]
pub struct Palpation {
    surface: LayeredSurface,
}

impl Palpation {
    /// Not in contact.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets the contact.
    pub fn reset(&mut self) {
        self.surface = LayeredSurface::new();
    }

    /// One tick for a fingertip at `tip_mm` moving at `velocity_mm_s`.
    pub fn tick(
        &mut self,
        index: &TissueIndex,
        params: &PalpationParams,
        tip_mm: DVec3,
        velocity_mm_s: DVec3,
    ) -> PalpationOutput {
        // The plane under the proxy (where the finger rests), or under the tip when free.
        let anchor = if self.surface.proxy.in_contact() {
            self.surface.proxy.proxy_mm()
        } else {
            tip_mm
        };
        let Some(near) = index.skin().nearest_point(anchor, NEAR_MM) else {
            self.reset();
            return PalpationOutput {
                bone_depth_mm: f64::INFINITY,
                ..PalpationOutput::default()
            };
        };
        let normal = near.normal;
        let Some(plane) = ContactPlane::new(near.point, normal) else {
            return PalpationOutput::default();
        };
        let bone_depth_mm =
            layer_depth(index, params.bone_padding_mm, near.point, normal).unwrap_or(f64::INFINITY);
        let layer = bone_depth_mm.is_finite().then_some(StiffLayer {
            depth_mm: bone_depth_mm,
            stiffness_n_per_mm: params.bone_stiffness_n_per_mm,
            damping_n_s_per_m: params.bone_damping_n_s_per_m,
        });
        let out = self
            .surface
            .render(&plane, &params.skin, layer.as_ref(), tip_mm, velocity_mm_s);
        PalpationOutput {
            force_n: out.force_n,
            in_contact: out.in_contact,
            depth_mm: out.depth_mm,
            contact_mm: if out.in_contact {
                out.proxy_mm
            } else {
                near.point
            },
            bone_depth_mm,
        }
    }
}

/// The depth of the stiff layer (the bone less `padding_mm`) under the skin point nearest
/// `point_mm`, mm; `None` when there is no skin within 25 mm (`NEAR_MM`) or no bone within
/// 40 mm (`BONE_SEARCH_MM`) under it.
pub fn bone_layer_depth_mm(index: &TissueIndex, padding_mm: f64, point_mm: DVec3) -> Option<f64> {
    let near = index.skin().nearest_point(point_mm, NEAR_MM)?;
    layer_depth(index, padding_mm, near.point, near.normal)
}

/// The stiff layer's depth under the skin point `skin_mm` of outward normal `normal`, mm.
fn layer_depth(index: &TissueIndex, padding_mm: f64, skin_mm: DVec3, normal: DVec3) -> Option<f64> {
    index
        .bone_distance_mm(skin_mm, -normal, BONE_SEARCH_MM)
        .map(|d| (d - padding_mm).max(0.0))
}
