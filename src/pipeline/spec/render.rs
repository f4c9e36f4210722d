//! `render`: how the RGB image is made (issue 30). Absent, a spec keeps its canonical JSON (and so its
//! `spec_sha256` and bytes): the raster mode with the ACES curve. Masks, depth, `scene_gt_info` and
//! labels come from the geometry pass in either mode; only RGB changes.

use serde::{Deserialize, Serialize};

/// The most samples per pixel.
pub const MAX_SAMPLES: u32 = 4096;
/// The most bounces after the camera ray's first hit.
pub const MAX_BOUNCES: u32 = 16;

/// The `render` object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RenderSpec {
    /// `"raster"` (GGX with image-based lighting and shadow maps) or `"path"` (path traced on the
    /// GPU with next-event estimation and multiple importance sampling).
    #[serde(default)]
    pub appearance: Appearance,
    /// Paths per pixel (`path`).
    #[serde(default = "default_samples")]
    #[schemars(range(min = 1, max = MAX_SAMPLES))]
    pub samples: u32,
    /// Bounces after the first hit (`path`; 0: direct light only); BlenderProc's is 3.
    #[serde(default = "default_bounces")]
    #[schemars(range(max = MAX_BOUNCES))]
    pub max_bounces: u32,
    /// The denoiser applied to the path-traced image (the raster mode has no noise and ignores it):
    /// `"none"`, `"atrous"` (an edge-aware à-trous filter guided by albedo, normal and depth) or
    /// `"oidn"` (Open Image Denoise, loaded at run time: refused where the library is not found).
    #[serde(default)]
    pub denoise: Denoise,
    /// `"aces"` (the ACES fit after the renderer's exposure; the default) or `"standard"` (the plain sRGB
    /// transfer of linear radiance, Blender's "Standard" view).
    #[serde(default)]
    pub tone_curve: ToneCurve,
}

#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Appearance {
    #[default]
    Raster,
    Path,
}

#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Denoise {
    #[default]
    None,
    Atrous,
    Oidn,
}

#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum ToneCurve {
    #[default]
    Aces,
    Standard,
}

fn default_samples() -> u32 {
    64
}
fn default_bounces() -> u32 {
    3
}

impl Default for RenderSpec {
    fn default() -> Self {
        RenderSpec {
            appearance: Appearance::Raster,
            samples: default_samples(),
            max_bounces: default_bounces(),
            denoise: Denoise::None,
            tone_curve: ToneCurve::Aces,
        }
    }
}

impl RenderSpec {
    /// Checks the bounds, naming the field.
    pub fn check(&self) -> Result<(), super::SpecError> {
        if !(1..=MAX_SAMPLES).contains(&self.samples) {
            return super::fail(
                "render.samples",
                format!("must be in [1, {MAX_SAMPLES}], got {}", self.samples),
            );
        }
        if self.max_bounces > MAX_BOUNCES {
            return super::fail(
                "render.max_bounces",
                format!("must be at most {MAX_BOUNCES}, got {}", self.max_bounces),
            );
        }
        Ok(())
    }
}
