//! What the appearance pass is lit and shaded with: per-instance materials, shadow-casting key lights,
//! point lights and the procedural sky. Plain data; scene sampling draws it, the renderer consumes it.

use glam::DVec3;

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
