//! How much detail a frame carries: full on a GPU, lighter on a CPU rasteriser.
//!
//! On Mesa's llvmpipe/lavapipe (and WARP, SwiftShader) every fragment is shaded by the CPU:
//! the built-in scene at 1280×720 with 4× MSAA and ~560 k triangles draws 0.7–2 frames per
//! second on a 2-core machine (issue 15), too slow to train with. [`Quality::Light`] draws
//! without MSAA, skips the back faces of opaque meshes, and the caller shows the tissues that
//! do not deform with decimated display meshes ([`Quality::display_triangles`]); the skin,
//! which the trainee presses and sees deform, keeps its full mesh. Physics never sees the
//! display meshes. Measured by `clem bench` (full and light in one run).

use std::fmt;
use std::str::FromStr;

/// What the user asked for (`--quality`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum QualityChoice {
    /// [`Quality::Light`] on a CPU rasteriser, [`Quality::Full`] on a GPU.
    #[default]
    Auto,
    /// Full detail everywhere.
    Full,
    /// The lighter frame everywhere.
    Light,
}

impl FromStr for QualityChoice {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "auto" => Ok(Self::Auto),
            "full" => Ok(Self::Full),
            "light" => Ok(Self::Light),
            other => Err(format!(
                "unknown quality '{other}': expected auto, full or light"
            )),
        }
    }
}

/// The detail a frame is drawn with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quality {
    /// 4× MSAA, both faces of every mesh, every mesh at full detail.
    Full,
    /// No MSAA; back faces of opaque meshes skipped (the meshes clem makes are closed or cut
    /// at the scan's edge and wound outwards, so from the front nothing changes; an open skin
    /// seen from behind shows what lies under it); tissues other than the skin decimated.
    Light,
}

/// At most this many triangles per non-skin tissue in [`Quality::Light`] (chosen, measured:
/// the built-in scene's seven tissues under the skin then draw 56 k triangles instead of
/// 408 k; the decimation stops earlier where [`LIGHT_RELATIVE_ERROR`] would be exceeded).
pub const LIGHT_TISSUE_TRIANGLES: usize = 8_000;

/// The largest shape error a display mesh may have in [`Quality::Light`], relative to the
/// tissue's extent (1 %: about 2 mm on a 200 mm rib cage; a few pixels at 1280×720 on the
/// front view).
pub const LIGHT_RELATIVE_ERROR: f32 = 0.01;

impl Quality {
    /// What `choice` gives on the adapter `info`.
    pub fn resolve(choice: QualityChoice, info: &wgpu::AdapterInfo) -> Self {
        match choice {
            QualityChoice::Full => Self::Full,
            QualityChoice::Light => Self::Light,
            QualityChoice::Auto if is_cpu_adapter(info) => Self::Light,
            QualityChoice::Auto => Self::Full,
        }
    }

    /// The MSAA sample count for [`crate::RendererOptions::msaa_samples`].
    pub fn msaa_samples(self) -> u32 {
        match self {
            Self::Full => 4,
            Self::Light => 1,
        }
    }

    /// Renderer options for this quality, drawing into `target_format`.
    pub fn renderer_options(self, target_format: wgpu::TextureFormat) -> crate::RendererOptions {
        crate::RendererOptions {
            target_format,
            msaa_samples: self.msaa_samples(),
            cull_back_faces: self == Self::Light,
        }
    }

    /// The most triangles a tissue that does not deform is shown with (`None`: its own mesh).
    pub fn display_triangles(self) -> Option<usize> {
        match self {
            Self::Full => None,
            Self::Light => Some(LIGHT_TISSUE_TRIANGLES),
        }
    }

    /// `full` or `light`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Full => "full",
            Self::Light => "light",
        }
    }
}

impl fmt::Display for Quality {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Whether the adapter rasterises on the CPU: wgpu says so, or its name is one of the
/// software rasterisers (some drivers report them as "other").
pub fn is_cpu_adapter(info: &wgpu::AdapterInfo) -> bool {
    let name = info.name.to_ascii_lowercase();
    info.device_type == wgpu::DeviceType::Cpu
        || [
            "llvmpipe",
            "lavapipe",
            "softpipe",
            "swiftshader",
            "warp",
            "basic render",
        ]
        .iter()
        .any(|n| name.contains(n))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn adapter(name: &str, device_type: wgpu::DeviceType) -> wgpu::AdapterInfo {
        wgpu::AdapterInfo {
            name: name.to_owned(),
            ..wgpu::AdapterInfo::new(device_type, wgpu::Backend::Vulkan)
        }
    }

    #[test]
    fn auto_is_light_on_cpu_rasterisers_only() {
        let cpu = adapter("llvmpipe (LLVM 19.1.7, 256 bits)", wgpu::DeviceType::Cpu);
        let named = adapter("Microsoft Basic Render Driver", wgpu::DeviceType::Other);
        let gpu = adapter("NVIDIA H100", wgpu::DeviceType::DiscreteGpu);
        assert_eq!(Quality::resolve(QualityChoice::Auto, &cpu), Quality::Light);
        assert_eq!(
            Quality::resolve(QualityChoice::Auto, &named),
            Quality::Light
        );
        assert_eq!(Quality::resolve(QualityChoice::Auto, &gpu), Quality::Full);
        assert_eq!(Quality::resolve(QualityChoice::Full, &cpu), Quality::Full);
        assert_eq!(Quality::resolve(QualityChoice::Light, &gpu), Quality::Light);
        assert_eq!(Quality::Light.msaa_samples(), 1);
        assert_eq!(Quality::Full.msaa_samples(), 4);
        assert_eq!("full".parse(), Ok(QualityChoice::Full));
        assert!("fast".parse::<QualityChoice>().is_err());
    }
}
