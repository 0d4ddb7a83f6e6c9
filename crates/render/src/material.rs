//! Surface appearance of a tissue mesh.

/// How a mesh looks: base colour, opacity and visibility.
///
/// Meshes with `opacity < 1` are drawn in the order-independent transparent pass
/// (weighted blended order-independent transparency); `opacity <= 0` or `visible == false` draws nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Base (diffuse) colour as sRGB-encoded components in `[0, 1]`, as a colour picker shows it.
    pub colour_srgb: [f32; 3],
    /// Opacity in `[0, 1]`: 1 is opaque, 0.3 lets 70 % of what lies behind show through.
    pub opacity: f32,
    /// Whether the mesh is drawn at all.
    pub visible: bool,
}

impl Default for Material {
    fn default() -> Self {
        Self {
            colour_srgb: [0.8, 0.8, 0.8],
            opacity: 1.0,
            visible: true,
        }
    }
}

impl Material {
    /// An opaque, visible material of this sRGB colour.
    pub fn opaque(colour_srgb: [f32; 3]) -> Self {
        Self {
            colour_srgb,
            opacity: 1.0,
            visible: true,
        }
    }

    /// The same material with another opacity (clamped to `[0, 1]`; NaN counts as 0).
    #[must_use]
    pub fn with_opacity(mut self, opacity: f32) -> Self {
        self.opacity = clamp_unit(opacity);
        self
    }

    /// True when the mesh goes to the transparent (OIT) pass.
    pub fn is_transparent(&self) -> bool {
        self.opacity < 1.0
    }

    /// True when the mesh draws anything.
    pub fn is_drawn(&self) -> bool {
        self.visible && self.opacity > 0.0
    }

    /// The base colour in linear light, as the shaders use it.
    pub fn colour_linear(&self) -> [f32; 3] {
        self.colour_srgb.map(|c| srgb_to_linear(clamp_unit(c)))
    }

    /// A copy with every component clamped into range (NaN to 0).
    pub(crate) fn sanitised(mut self) -> Self {
        self.colour_srgb = self.colour_srgb.map(clamp_unit);
        self.opacity = clamp_unit(self.opacity);
        self
    }
}

/// The instruments' colours (sRGB). Tissue colours are not here: they are the scene's, one
/// palette in `clem_scene::TissueRole::default_colour`, written into each `scene.toml`.
pub mod palette {
    /// The needle: steel.
    pub const NEEDLE: [f32; 3] = [0.8, 0.82, 0.86];
    /// The stylus tip marker.
    pub const STYLUS_TIP: [f32; 3] = [0.2, 0.85, 0.35];
}

fn clamp_unit(x: f32) -> f32 {
    if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) }
}

/// sRGB transfer function, encoded → linear (IEC 61966-2-1).
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// sRGB transfer function, linear → encoded (IEC 61966-2-1).
pub fn linear_to_srgb(c: f32) -> f32 {
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_round_trip_and_sanitising() {
        for c in [0.0f32, 0.02, 0.2, 0.5, 0.9, 1.0] {
            assert!((linear_to_srgb(srgb_to_linear(c)) - c).abs() < 1e-5);
        }
        let m = Material {
            colour_srgb: [f32::NAN, 2.0, -1.0],
            opacity: 1.5,
            visible: true,
        }
        .sanitised();
        assert_eq!(m.colour_srgb, [0.0, 1.0, 0.0]);
        assert_eq!(m.opacity, 1.0);
        assert!(!m.is_transparent());
        assert!(Material::default().with_opacity(0.3).is_transparent());
        assert!(!Material::default().with_opacity(0.0).is_drawn());
    }
}
