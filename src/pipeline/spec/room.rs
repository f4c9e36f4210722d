//! `scene.room`: the room's size and lights in BlenderProc's terms (its BOP-challenge scripts build
//! a 4 m room lit by an emissive ceiling plane and a point light). Read by `placement: "room"`,
//! `"drop"` and `"upright"`; when absent, rooms are sized from the scene's cameras and lit from
//! `lights.intensity` as before, so specs without it keep their bytes.
//!
//! Blender's units are converted once, here: a point light of `energy` P watts and colour c has the
//! radiant intensity `I = P c / (4 pi)` W/sr (Cycles' convention), an emission shader of strength S
//! the radiance `L = S c`; both are multiplied by [`BLENDER_EXPOSURE`] into this renderer's linear
//! units (docs/job-spec.md, "Blender's light units").

use serde::{Deserialize, Serialize};

/// The factor from Blender's radiometric units to this renderer's linear units: Blender's Filmic view
/// compresses about two stops of highlights that this renderer's plain sRGB output would clip, so
/// BlenderProc's 200 W point light at 1.2 m (11 W/m^2) lands at 2.75, inside `lights.intensity`'s
/// default range [2, 4].
pub const BLENDER_EXPOSURE: f64 = 0.25;

/// The room of a scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RoomSpec {
    /// Side of the square floor and height of the walls (mm); BlenderProc: 4 m.
    #[serde(default = "default_size")]
    #[schemars(range(min = 500.0, max = 20_000.0))]
    pub size_mm: f64,
    #[serde(default)]
    pub ceiling: CeilingSpec,
    #[serde(default)]
    pub point_light: PointLightSpec,
}

/// The emissive ceiling plane (BlenderProc: 6 m x 6 m at 10 m, `make_emissive`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CeilingSpec {
    /// Emission strength range (Blender's), drawn per scene.
    #[serde(default = "default_strength")]
    #[schemars(inner(range(min = 0.0, max = 100.0)))]
    pub strength: [f64; 2],
    /// Range of each colour channel, drawn independently per scene.
    #[serde(default = "default_colour")]
    #[schemars(inner(range(min = 0.0, max = 1.0)))]
    pub colour: [f64; 2],
}

/// The point light (BlenderProc: `bproc.types.Light()`, on a shell about the floor's centre at
/// elevations 5-89 degrees).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PointLightSpec {
    /// Power range (W, Blender's `energy`), drawn per scene.
    #[serde(default = "default_energy")]
    #[schemars(inner(range(min = 0.0, max = 10_000.0)))]
    pub energy: [f64; 2],
    /// Range of each colour channel, drawn independently per scene.
    #[serde(default = "default_colour")]
    #[schemars(inner(range(min = 0.0, max = 1.0)))]
    pub colour: [f64; 2],
    /// Range of the light's distance from the floor's centre (mm).
    #[serde(default = "default_shell")]
    #[schemars(inner(range(min = 0.0, max = 20_000.0)))]
    pub shell_mm: [f64; 2],
    /// The light's radius (mm; Blender's `shadow_soft_size`, 250 by default as a new Blender light's):
    /// the path-traced mode's sphere light, whose shadows soften with it. The raster mode's shadow maps
    /// are hard. Absent from the canonical spec when not given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(range(min = 0.0, max = MAX_RADIUS_MM))]
    pub radius_mm: Option<f64>,
}

/// Blender's default point-light radius (`shadow_soft_size`, 0.25 m).
pub const DEFAULT_RADIUS_MM: f64 = 250.0;
/// The largest point-light radius.
pub const MAX_RADIUS_MM: f64 = 5000.0;

fn default_size() -> f64 {
    4000.0
}
fn default_strength() -> [f64; 2] {
    [3.0, 6.0]
}
fn default_colour() -> [f64; 2] {
    [0.5, 1.0]
}
fn default_energy() -> [f64; 2] {
    [200.0, 200.0]
}
fn default_shell() -> [f64; 2] {
    [1000.0, 1500.0]
}

impl Default for CeilingSpec {
    fn default() -> Self {
        CeilingSpec {
            strength: default_strength(),
            colour: default_colour(),
        }
    }
}

impl Default for PointLightSpec {
    fn default() -> Self {
        PointLightSpec {
            energy: default_energy(),
            colour: default_colour(),
            shell_mm: default_shell(),
            radius_mm: None,
        }
    }
}

impl Default for RoomSpec {
    fn default() -> Self {
        RoomSpec {
            size_mm: default_size(),
            ceiling: CeilingSpec::default(),
            point_light: PointLightSpec::default(),
        }
    }
}

impl RoomSpec {
    /// The scene sampler's ranges.
    pub fn lighting(&self) -> crate::scene::room::RoomLighting {
        crate::scene::room::RoomLighting {
            half_size: self.size_mm / 2.0,
            ceiling_strength: self.ceiling.strength,
            ceiling_colour: self.ceiling.colour,
            point_energy: self.point_light.energy,
            point_colour: self.point_light.colour,
            point_shell_mm: self.point_light.shell_mm,
            exposure: BLENDER_EXPOSURE,
        }
    }
}
