// Shadow-map passes of vapo-synth: depth of the scene as seen from one key light (orthographic), and
// the distance to a point light (one cube face at a time; distance / range as the depth).

struct ShadowDraw {
    light_clip_from_model: mat4x4<f32>,
}

@group(0) @binding(0) var<uniform> shadow_draw: ShadowDraw;

@vertex
fn vs_shadow(@location(0) position: vec3<f32>) -> @builtin(position) vec4<f32> {
    return shadow_draw.light_clip_from_model * vec4<f32>(position, 1.0);
}

struct PointShadowDraw {
    face_clip_from_model: mat4x4<f32>,
    world_from_model: mat4x4<f32>,
    // xyz: the light's position (world, mm); w: its shadow range (mm).
    light: vec4<f32>,
}

@group(0) @binding(0) var<uniform> point_draw: PointShadowDraw;

struct PointOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
}

@vertex
fn vs_point_shadow(@location(0) position: vec3<f32>) -> PointOut {
    var out: PointOut;
    out.clip = point_draw.face_clip_from_model * vec4<f32>(position, 1.0);
    out.world = (point_draw.world_from_model * vec4<f32>(position, 1.0)).xyz;
    return out;
}

@fragment
fn fs_point_shadow(p: PointOut) -> @builtin(frag_depth) f32 {
    return clamp(length(p.world - point_draw.light.xyz) / point_draw.light.w, 0.0, 1.0);
}
