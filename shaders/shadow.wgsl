// Shadow-map pass of vapo-synth: depth of the scene as seen from one key light (orthographic).

struct ShadowDraw {
    light_clip_from_model: mat4x4<f32>,
}

@group(0) @binding(0) var<uniform> shadow_draw: ShadowDraw;

@vertex
fn vs_shadow(@location(0) position: vec3<f32>) -> @builtin(position) vec4<f32> {
    return shadow_draw.light_clip_from_model * vec4<f32>(position, 1.0);
}
