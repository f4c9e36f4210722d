// Geometry passes of vapo-synth (no anti-aliasing; one sample at each pixel centre).
//
// `fs_id_depth` writes (instance id, bits of camera Z in mm) to an Rg32Uint target with a reversed-Z depth
// test, and, because it has side effects, also runs for occluded fragments: each one sets its pixel's bit in
// the instance's silhouette plane and, when asked, keeps the instance's own nearest Z (stored inverted, so
// that atomicMax over a buffer cleared to 0 is a minimum and 0 means "not covered"). One pass thus yields the
// id buffer, the depth and every full silhouette. `fs_silhouette` only sets silhouette bits, for the larger
// canvas of an instance that leaves the image.

struct Draw {
    clip_from_model: mat4x4<f32>,
    // Canvas width in pixels (row stride of the bit plane and of the depth plane).
    canvas_width: u32,
    // First word of this instance's silhouette bit plane.
    plane_word: u32,
    // Instance index + 1.
    id: u32,
    // First element of this instance's depth plane, or 0xffffffff when not asked for.
    depth_plane: u32,
}

@group(0) @binding(0) var<uniform> draw: Draw;
@group(0) @binding(1) var<storage, read_write> silhouette_bits: array<atomic<u32>>;
@group(0) @binding(2) var<storage, read_write> instance_depth: array<atomic<u32>>;

struct VsOut {
    @builtin(position) position: vec4<f32>,
    // Camera Z (mm); perspective-correct interpolation of a quantity affine in 3D gives the exact Z of
    // the triangle's plane on the pixel centre's ray.
    @location(0) z: f32,
}

@vertex
fn vs_main(@location(0) p: vec3<f32>) -> VsOut {
    let c = draw.clip_from_model * vec4<f32>(p, 1.0);
    return VsOut(c, c.w);
}

fn set_silhouette_bit(pixel: u32) {
    atomicOr(&silhouette_bits[draw.plane_word + pixel / 32u], 1u << (pixel % 32u));
}

@fragment
fn fs_id_depth(v: VsOut) -> @location(0) vec2<u32> {
    // position.xy is the pixel centre (i + 0.5, j + 0.5): truncation gives (i, j).
    let px = vec2<u32>(v.position.xy);
    let pixel = px.y * draw.canvas_width + px.x;
    set_silhouette_bit(pixel);
    if draw.depth_plane != 0xffffffffu {
        atomicMax(&instance_depth[draw.depth_plane + pixel], ~bitcast<u32>(v.z));
    }
    return vec2<u32>(draw.id, bitcast<u32>(v.z));
}

@fragment
fn fs_silhouette(v: VsOut) {
    let px = vec2<u32>(v.position.xy);
    set_silhouette_bit(px.y * draw.canvas_width + px.x);
}
