//! The lights of a spec (`lights`): [`LightSpec`], read as [`LightSpecInput`] (whose schema it has),
//! and its defaults.

use super::input_shim::schema_of_input;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Key lights and the environment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, from = "LightSpecInput")]
pub struct LightSpec {
    /// Shadow-casting key lights, `[min, max]`: each 1 or 2 with the procedural sky; with an
    /// environment map, the lights added beside the map's extracted one, each 0 to 2.
    pub key_lights: [u32; 2],
    /// Key light intensity range.
    pub intensity: [f64; 2],
    /// Key light elevation (degrees above the plane).
    pub elevation_deg: [f64; 2],
    /// Scale of the environment's image-based lighting (and of a map's extracted light).
    pub environment: [f64; 2],
    /// Environment maps for image-based lighting, the background and the shadows of their dominant
    /// light, instead of the procedural sky: `"bundled"` (the maps built into the binary), a folder of
    /// `.exr`/`.hdr` maps or one map (equirectangular, top row = zenith, world z up).
    pub environment_map: Option<PathBuf>,
    /// The range of each scene's environment yaw about world z (degrees, in [0, 360]).
    #[serde(skip_serializing_if = "is_default_yaw")]
    pub environment_yaw_deg: [f64; 2],
}

/// [`LightSpec`] as a spec writes it: `key_lights` may be left out, and its default depends on
/// whether an environment map is given.
#[derive(Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
struct LightSpecInput {
    /// Shadow-casting key lights, `[min, max]`: each 1 or 2 with the procedural sky (default
    /// `[1, 2]`); with an environment map, the lights added beside the map's extracted one, each 0
    /// to 2 (default `[0, 0]`).
    #[serde(default)]
    #[schemars(inner(range(min = 0, max = 2)))]
    key_lights: Option<[u32; 2]>,
    /// Key light intensity range.
    #[serde(default = "default_intensity")]
    #[schemars(inner(range(min = 0.0, max = 100.0)))]
    intensity: [f64; 2],
    /// Key light elevation (degrees above the plane).
    #[serde(default = "default_light_elevation")]
    #[schemars(inner(range(min = 5.0, max = 90.0)))]
    elevation_deg: [f64; 2],
    /// Scale of the environment's image-based lighting (and of a map's extracted light). Maps are
    /// first normalised to one mean luminance (0.5).
    #[serde(default = "default_env")]
    #[schemars(inner(range(min = 0.0, max = 10.0)))]
    environment: [f64; 2],
    /// `"bundled"` (the environment maps built into the binary), a folder of `.exr`/`.hdr` maps, or
    /// one map (equirectangular, top row = zenith, world z up); the procedural sky when absent.
    #[serde(default)]
    environment_map: Option<PathBuf>,
    /// The range of each scene's environment yaw about world z (degrees).
    #[serde(default = "default_yaw")]
    #[schemars(inner(range(min = 0.0, max = 360.0)))]
    environment_yaw_deg: [f64; 2],
}

impl From<LightSpecInput> for LightSpec {
    fn from(i: LightSpecInput) -> Self {
        let key_lights = i.key_lights.unwrap_or(match i.environment_map {
            Some(_) => [0, 0],
            None => default_lights(),
        });
        LightSpec {
            key_lights,
            intensity: i.intensity,
            elevation_deg: i.elevation_deg,
            environment: i.environment,
            environment_map: i.environment_map,
            environment_yaw_deg: i.environment_yaw_deg,
        }
    }
}

schema_of_input!(LightSpec, LightSpecInput);

fn default_yaw() -> [f64; 2] {
    [0.0, 360.0]
}
fn is_default_yaw(v: &[f64; 2]) -> bool {
    *v == default_yaw()
}
fn default_lights() -> [u32; 2] {
    [1, 2]
}
fn default_intensity() -> [f64; 2] {
    [2.0, 4.0]
}
fn default_light_elevation() -> [f64; 2] {
    [35.0, 75.0]
}
fn default_env() -> [f64; 2] {
    [0.4, 1.0]
}

impl Default for LightSpec {
    fn default() -> Self {
        LightSpec {
            key_lights: default_lights(),
            intensity: default_intensity(),
            elevation_deg: default_light_elevation(),
            environment: default_env(),
            environment_map: None,
            environment_yaw_deg: default_yaw(),
        }
    }
}
