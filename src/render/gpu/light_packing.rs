//! The scene's lights packed for the GPU: the directional lights' shadow projections, directions and
//! colours, and the point lights' positions, colours and cube-map ranges, as the frame uniform of
//! `shaders/pbr.wgsl` holds them. What the lights are is [`crate::render::lighting`]'s.

use super::uniforms::{LIGHTS, POINT_LIGHTS};
use crate::geometry::Pose;
use crate::render::lighting::SceneLighting;
use glam::{DMat4, DVec3, DVec4, Mat4};

/// The directional lights' shadow projections (orthographic over `rho` mm around the scene's centre),
/// directions and colours, as the frame uniform holds them.
pub(super) fn directional_lights(
    lighting: &SceneLighting,
    rho: f64,
) -> ([Mat4; LIGHTS], [[f32; 4]; LIGHTS], [[f32; 4]; LIGHTS]) {
    let mut light_clip = [Mat4::IDENTITY; LIGHTS];
    let mut light_dir = [[0f32; 4]; LIGHTS];
    let mut light_colour = [[0f32; 4]; LIGHTS];
    for (k, l) in lighting.lights.iter().enumerate() {
        let d = l.direction.normalize();
        let eye = lighting.centre + d * (2.0 * rho);
        let up = if d.z.abs() > 0.99 { DVec3::X } else { DVec3::Z };
        let view = Pose::look_at(eye, lighting.centre, up).to_mat4();
        // Orthographic: x, y in [-rho, rho] -> ndc (y up), depth = distance / (4 rho).
        let ortho = DMat4::from_cols(
            DVec4::new(1.0 / rho, 0.0, 0.0, 0.0),
            DVec4::new(0.0, -1.0 / rho, 0.0, 0.0),
            DVec4::new(0.0, 0.0, 1.0 / (4.0 * rho), 0.0),
            DVec4::new(0.0, 0.0, 0.0, 1.0),
        );
        light_clip[k] = (ortho * view).as_mat4();
        light_dir[k] = [d.x as f32, d.y as f32, d.z as f32, 1.0];
        light_colour[k] = [
            l.colour[0] * l.intensity,
            l.colour[1] * l.intensity,
            l.colour[2] * l.intensity,
            0.0,
        ];
    }
    (light_clip, light_dir, light_colour)
}

/// The point lights as the frame uniform holds them, and each light's (position, range) for its cube map.
pub(super) struct PointLightSet {
    pub(super) pos: [[f32; 4]; POINT_LIGHTS],
    /// Colour x intensity per mm^2; w: 1 = downward.
    pub(super) colour: [[f32; 4]; POINT_LIGHTS],
    pub(super) far: [f32; 4],
    pub(super) ranges: Vec<(DVec3, f64)>,
}

/// The point lights of `lighting`, with shadow ranges that reach every caster within `rho` mm of the
/// scene's centre.
pub(super) fn point_lights(lighting: &SceneLighting, rho: f64) -> PointLightSet {
    let mut point_pos = [[0f32; 4]; POINT_LIGHTS];
    let mut point_colour = [[0f32; 4]; POINT_LIGHTS];
    let mut point_far = [1f32; 4];
    let mut ranges = Vec::new();
    for (k, l) in lighting.point_lights.iter().enumerate() {
        let p = l.position;
        // Far enough for every caster: they lie within the scene's radius of its centre.
        let far = (p - lighting.centre).length() + 2.0 * rho + 1000.0;
        ranges.push((p, far));
        point_pos[k] = [p.x as f32, p.y as f32, p.z as f32, 1.0];
        // Radiant intensity per m^2 to per mm^2.
        let c = l.colour.map(|c| c * l.intensity * 1e6);
        point_colour[k] = [c[0], c[1], c[2], if l.downward { 1.0 } else { 0.0 }];
        point_far[k] = far as f32;
    }
    PointLightSet {
        pos: point_pos,
        colour: point_colour,
        far: point_far,
        ranges,
    }
}
