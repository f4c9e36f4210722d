//! What the appearance pass is lit and shaded with: per-instance materials, shadow-casting key lights,
//! point lights, the procedural sky, and a whole scene's lighting ([`SceneLighting`]). Plain data;
//! scene sampling draws it, the renderer consumes it (`render::gpu` packs it for its shaders).

use crate::render::environment::EnvironmentLighting;
use glam::DVec3;
use std::sync::Arc;

/// Per-instance material: multipliers of the mesh's own colours, roughness and metallic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    pub base_color: [f32; 3],
    pub roughness: f32,
    pub metallic: f32,
}

/// A shadow-casting directional key light: unit direction towards the light (world), radiance scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyLight {
    pub direction: DVec3,
    pub colour: [f32; 3],
    pub intensity: f32,
}

/// A point light: position (world, mm), colour and radiant intensity, so that a surface at distance `d`
/// metres facing it receives `colour * intensity / d^2`; casts shadows through a cube shadow map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointLight {
    pub position: DVec3,
    pub colour: [f32; 3],
    pub intensity: f32,
    /// Emits only downwards, with a Lambertian falloff (a ceiling panel); otherwise in every direction.
    pub downward: bool,
}

/// The procedural sky used for image-based lighting and as what reflections see.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sky {
    pub zenith: [f32; 3],
    pub horizon: [f32; 3],
    pub ground: [f32; 3],
    pub intensity: f32,
}

/// What a scene is lit with.
#[derive(Debug, Clone)]
pub struct SceneLighting {
    /// Shadow-casting directional lights, at most [`crate::render::gpu::uniforms::LIGHTS`].
    pub lights: Vec<KeyLight>,
    /// The procedural sky: image-based lighting and the background unless `environment` is given;
    /// `sky.intensity` scales the image-based lighting in either case.
    pub sky: Sky,
    /// An environment map's lighting (computed once per map), and the map as the background.
    pub environment: Option<Arc<EnvironmentLighting>>,
    /// The environment's yaw about world z (radians): world direction `d` sees the map at `Rz(-yaw) d`.
    pub environment_yaw: f64,
    /// Point lights with cube shadow maps, at most
    /// [`crate::render::gpu::uniforms::POINT_LIGHTS`].
    pub point_lights: Vec<PointLight>,
    /// Centre and radius (mm, world) of what the shadow maps must cover.
    pub centre: DVec3,
    pub radius: f64,
}
