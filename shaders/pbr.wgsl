// Appearance pass of vapo-synth: metallic-roughness GGX / Smith (height-correlated) / Schlick shading with
// vertex colours and textures, image-based lighting from the procedural sky (spherical-harmonics diffuse,
// a GGX-prefiltered equirectangular map for specular with the split-sum approximation of the BRDF
// integral) or from an HDR environment map (turned by a yaw about z, and seen as the background), up to
// LIGHTS shadow-casting directional lights (a map's extracted light and key lights; shadow maps, PCF over
// 3x3 texels), ACES tone mapping; the target is sRGB and multisampled (anti-aliasing). World frame: z up.

const PI: f32 = 3.14159265;
// Above this roughness the specular environment term uses the SH irradiance (see fs_main).
const ROUGH_ENV: f32 = 0.8;
// Directional lights (FrameUniform's LIGHTS in src/render/gpu/uniforms.rs).
const LIGHTS: i32 = 3;
// Point lights with cube shadow maps (POINT_LIGHTS in src/render/gpu/uniforms.rs).
const POINT_LIGHTS: i32 = 2;

struct Frame {
    clip_from_world: mat4x4<f32>,
    world_from_clip: mat4x4<f32>,
    light_clip_from_world: array<mat4x4<f32>, 3>,
    camera_pos: vec4<f32>,
    // xyz: unit direction towards the light; w: 1 when the light is on.
    light_dir: array<vec4<f32>, 3>,
    // rgb: colour x intensity.
    light_colour: array<vec4<f32>, 3>,
    sh: array<vec4<f32>, 9>,
    // x: sky intensity, y: exposure, z: 1 = background texture instead of the sky, w: shadow texel size.
    params: vec4<f32>,
    sky_zenith: vec4<f32>,
    sky_horizon: vec4<f32>,
    sky_ground: vec4<f32>,
    // x, y: cos and sin of the environment's yaw about z; z: 1 = env_background is the background;
    // w: its mip levels.
    environment: vec4<f32>,
    // xyz: position (mm); w: 1 = on.
    point_pos: array<vec4<f32>, 2>,
    // rgb: colour x intensity per mm^2; w: 1 = emits downwards only, Lambertian.
    point_colour: array<vec4<f32>, 2>,
    // Each point light's shadow range (mm).
    point_far: vec4<f32>,
}

struct Draw {
    world_from_model: mat4x4<f32>,
    normal_from_model: mat4x4<f32>,
    base_color: vec4<f32>,
    // x: roughness, y: metallic, z: 1 = sample the texture, w: 1 = uv from world xy / uv_scale (planes).
    material: vec4<f32>,
    // x: uv scale (mm per texture tile) for planes; y: 1 (normal_texture is a normal map) + 2
    // (orm_texture is an ORM map: its R, the ambient occlusion, applies); z, w: 1 = its G is the
    // roughness, its B the metallic.
    extra: vec4<f32>,
    // rgb: emitted radiance; w: 1 = emissive, drawn unlit.
    emission: vec4<f32>,
}

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var shadow_map: texture_depth_2d_array;
@group(0) @binding(2) var shadow_sampler: sampler_comparison;
@group(0) @binding(3) var env_map: texture_2d_array<f32>;
@group(0) @binding(4) var env_sampler: sampler;
@group(0) @binding(5) var env_background: texture_2d<f32>;
@group(0) @binding(6) var point_shadow_0: texture_depth_cube;
@group(0) @binding(7) var point_shadow_1: texture_depth_cube;
@group(1) @binding(0) var<uniform> draw: Draw;
@group(2) @binding(0) var base_texture: texture_2d<f32>;
@group(2) @binding(1) var base_sampler: sampler;
// Tangent-space normals, OpenGL convention (green = towards the image's top), linear.
@group(2) @binding(2) var normal_texture: texture_2d<f32>;
// R = ambient occlusion, G = roughness, B = metallic, linear.
@group(2) @binding(3) var orm_texture: texture_2d<f32>;

struct VsIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) colour: vec4<f32>,
    @location(3) uv: vec2<f32>,
}

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) colour: vec4<f32>,
    @location(3) uv: vec2<f32>,
}

@vertex
fn vs_main(v: VsIn) -> VsOut {
    let world = draw.world_from_model * vec4<f32>(v.position, 1.0);
    var out: VsOut;
    out.clip = frame.clip_from_world * world;
    out.world = world.xyz;
    out.normal = (draw.normal_from_model * vec4<f32>(v.normal, 0.0)).xyz;
    out.colour = v.colour;
    out.uv = v.uv;
    return out;
}

fn sky(d: vec3<f32>) -> vec3<f32> {
    let z = clamp(d.z, -1.0, 1.0);
    if z >= 0.0 {
        return mix(frame.sky_horizon.rgb, frame.sky_zenith.rgb, sqrt(z));
    }
    return mix(frame.sky_horizon.rgb, frame.sky_ground.rgb, min(-z * 4.0, 1.0));
}

// A world direction in the environment map's frame: turned by -yaw about z.
fn env_dir(d: vec3<f32>) -> vec3<f32> {
    let c = frame.environment.x;
    let s = frame.environment.y;
    return vec3<f32>(c * d.x + s * d.y, c * d.y - s * d.x, d.z);
}

fn sh_irradiance(world_n: vec3<f32>) -> vec3<f32> {
    let n = env_dir(world_n);
    let x = n.x;
    let y = n.y;
    let z = n.z;
    var e = frame.sh[0].rgb * 0.282095;
    e += frame.sh[1].rgb * (0.488603 * y);
    e += frame.sh[2].rgb * (0.488603 * z);
    e += frame.sh[3].rgb * (0.488603 * x);
    e += frame.sh[4].rgb * (1.092548 * x * y);
    e += frame.sh[5].rgb * (1.092548 * y * z);
    e += frame.sh[6].rgb * (0.315392 * (3.0 * z * z - 1.0));
    e += frame.sh[7].rgb * (1.092548 * x * z);
    e += frame.sh[8].rgb * (0.546274 * (x * x - y * y));
    return max(e, vec3<f32>(0.0));
}

fn prefiltered(world_r: vec3<f32>, roughness: f32) -> vec3<f32> {
    let r = env_dir(world_r);
    let u = fract(atan2(r.y, r.x) / (2.0 * PI) + 1.0);
    let v = acos(clamp(r.z, -1.0, 1.0)) / PI;
    let level = roughness * 5.0;
    let l0 = i32(floor(level));
    let l1 = min(l0 + 1, 5);
    let a = textureSampleLevel(env_map, env_sampler, vec2<f32>(u, v), l0, 0.0).rgb;
    let b = textureSampleLevel(env_map, env_sampler, vec2<f32>(u, v), l1, 0.0).rgb;
    return mix(a, b, level - f32(l0));
}

// Karis' analytic fit of the split-sum BRDF integral (scale, bias) for F0.
fn env_brdf(f0: vec3<f32>, roughness: f32, nv: f32) -> vec3<f32> {
    let c0 = vec4<f32>(-1.0, -0.0275, -0.572, 0.022);
    let c1 = vec4<f32>(1.0, 0.0425, 1.04, -0.04);
    let r = roughness * c0 + c1;
    let a004 = min(r.x * r.x, exp2(-9.28 * nv)) * r.x + r.y;
    let ab = vec2<f32>(-1.04, 1.04) * a004 + r.zw;
    return f0 * ab.x + ab.y;
}

fn shadow(k: i32, world: vec3<f32>, n: vec3<f32>) -> f32 {
    let l = frame.light_dir[k].xyz;
    // Normal offset against acne on grazing surfaces.
    let p = frame.light_clip_from_world[k] * vec4<f32>(world + n * 1.5, 1.0);
    let ndc = p.xyz / p.w;
    let uv = vec2<f32>(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5);
    if uv.x < 0.0 || uv.x > 1.0 || uv.y < 0.0 || uv.y > 1.0 || ndc.z > 1.0 {
        return 1.0;
    }
    // 2x2 taps of the bilinear comparison filter: a 3x3-texel PCF footprint.
    let texel = frame.params.w;
    var lit = 0.0;
    for (var t = 0; t < 4; t++) {
        let o = (vec2<f32>(f32(t & 1), f32(t >> 1u)) - 0.5) * texel;
        lit += textureSampleCompareLevel(shadow_map, shadow_sampler, uv + o, k, ndc.z - 0.0015);
    }
    return lit * 0.25;
}

// Tangent-space normal mapping with the tangent frame from the derivatives of position and texture
// coordinates (Schueler's cotangent frame: no per-vertex tangents). `t`: the map's normal in [-1, 1].
fn perturb(n: vec3<f32>, dpx: vec3<f32>, dpy: vec3<f32>, duvx: vec2<f32>, duvy: vec2<f32>, t: vec3<f32>) -> vec3<f32> {
    let dp2perp = cross(dpy, n);
    let dp1perp = cross(n, dpx);
    let tangent = dp2perp * duvx.x + dp1perp * duvy.x;
    let bitangent = dp2perp * duvx.y + dp1perp * duvy.y;
    let m = max(dot(tangent, tangent), dot(bitangent, bitangent));
    if m <= 0.0 {
        return n;
    }
    let s = inverseSqrt(m);
    // Schueler wrote the frame for GLSL, whose dFdy grows up the framebuffer; WGSL's dpdy grows down,
    // which turns (tangent, bitangent) into (-dP/du, -dP/dv). Texture v grows down the image, so
    // OpenGL's green (up the image) is -v: the normal is dP/du x - dP/dv y + n z.
    return normalize(-tangent * (t.x * s) + bitangent * (t.y * s) + n * t.z);
}

// The fraction of point light k's light that reaches `world` (normal `n`): its cube map holds the
// distance to the nearest caster over the light's range, compared with this point's.
fn point_shadow(k: i32, world: vec3<f32>, n: vec3<f32>) -> f32 {
    let v = world + n * 1.5 - frame.point_pos[k].xyz;
    // Receivers beyond the range (walls) compare as at its end: lit unless a caster is in between.
    let reference = min(length(v) / frame.point_far[k], 0.9995) - 0.0005;
    if k == 0 {
        return textureSampleCompareLevel(point_shadow_0, shadow_sampler, v, reference);
    }
    return textureSampleCompareLevel(point_shadow_1, shadow_sampler, v, reference);
}

fn aces(x: vec3<f32>) -> vec3<f32> {
    let a = 2.51;
    let b = 0.03;
    let c = 2.43;
    let d = 0.59;
    let e = 0.14;
    return clamp((x * (a * x + b)) / (x * (c * x + d) + e), vec3<f32>(0.0), vec3<f32>(1.0));
}

// GGX / Smith / Schlick reflectance times n.l for light direction `l`.
fn brdf_nl(n: vec3<f32>, view: vec3<f32>, l: vec3<f32>, albedo: vec3<f32>, f0: vec3<f32>, a: f32, metallic: f32, nv: f32) -> vec3<f32> {
    let nl = dot(n, l);
    if nl <= 0.0 {
        return vec3<f32>(0.0);
    }
    let h = normalize(l + view);
    let nh = max(dot(n, h), 0.0);
    let vh = max(dot(view, h), 0.0);
    let a2 = a * a;
    let dd = nh * nh * (a2 - 1.0) + 1.0;
    let d_ggx = a2 / (PI * dd * dd);
    // Height-correlated Smith visibility V = G / (4 nl nv).
    let gv = nl * sqrt(nv * nv * (1.0 - a2) + a2);
    let gl = nv * sqrt(nl * nl * (1.0 - a2) + a2);
    let vis = 0.5 / max(gv + gl, 1e-6);
    let f = f0 + (vec3<f32>(1.0) - f0) * pow(1.0 - vh, 5.0);
    let specular = d_ggx * vis * f;
    let diffuse = (vec3<f32>(1.0) - f) * (1.0 - metallic) * albedo / PI;
    return (diffuse + specular) * nl;
}

@fragment
fn fs_main(v: VsOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    if draw.emission.w > 0.5 {
        return vec4<f32>(aces(draw.emission.rgb * frame.params.y), 1.0);
    }
    var n = normalize(v.normal);
    let view = normalize(frame.camera_pos.xyz - v.world);
    // Two-sided: shade the side the camera sees.
    if dot(n, view) < 0.0 {
        n = -n;
    }
    var albedo = draw.base_color.rgb * v.colour.rgb;
    var roughness = clamp(draw.material.x, 0.02, 1.0);
    var metallic = draw.material.y;
    var occlusion = 1.0;
    var uv = v.uv;
    if draw.material.w > 0.5 {
        uv = v.world.xy / draw.extra.x;
    }
    let duvx = dpdx(uv);
    let duvy = dpdy(uv);
    let dpx = dpdx(v.world);
    let dpy = dpdy(v.world);
    if draw.material.z > 0.5 {
        // Wrapped by hand (the sampler repeats anyway), with the unwrapped derivatives so the mip level
        // and seams are unchanged: llvmpipe's sampler takes seconds per frame on the far floor's large
        // repeat coordinates otherwise.
        let tuv = fract(uv);
        albedo *= textureSampleGrad(base_texture, base_sampler, tuv, duvx, duvy).rgb;
        let maps = u32(draw.extra.y + 0.5);
        // Sampled only when bound: on software rasterisers every texture sample of the plane counts.
        if (maps & 2u) != 0u {
            let orm = textureSampleGrad(orm_texture, base_sampler, tuv, duvx, duvy).rgb;
            occlusion = orm.r;
            if draw.extra.z > 0.5 {
                roughness = clamp(orm.g, 0.02, 1.0);
            }
            if draw.extra.w > 0.5 {
                metallic = orm.b;
            }
        }
        if (maps & 1u) != 0u {
            let t = textureSampleGrad(normal_texture, base_sampler, tuv, duvx, duvy).rgb * 2.0 - 1.0;
            n = perturb(n, dpx, dpy, duvx, duvy, t);
        }
    }
    let a = roughness * roughness;
    let f0 = mix(vec3<f32>(0.04), albedo, metallic);
    let nv = max(dot(n, view), 1e-4);
    var colour = vec3<f32>(0.0);
    for (var k = 0; k < LIGHTS; k++) {
        if frame.light_dir[k].w < 0.5 {
            continue;
        }
        let l = frame.light_dir[k].xyz;
        if dot(n, l) <= 0.0 {
            continue;
        }
        colour += brdf_nl(n, view, l, albedo, f0, a, metallic, nv) * frame.light_colour[k].rgb * shadow(k, v.world, n);
    }
    for (var k = 0; k < POINT_LIGHTS; k++) {
        if frame.point_pos[k].w < 0.5 {
            continue;
        }
        let to_light = frame.point_pos[k].xyz - v.world;
        let d2 = max(dot(to_light, to_light), 1.0);
        let l = to_light * inverseSqrt(d2);
        if dot(n, l) <= 0.0 {
            continue;
        }
        var emitted = frame.point_colour[k].rgb / d2;
        if frame.point_colour[k].w > 0.5 {
            // A downward Lambertian emitter: I(theta) = I0 cos(theta) from its normal (-z).
            emitted *= max(l.z, 0.0);
        }
        colour += brdf_nl(n, view, l, albedo, f0, a, metallic, nv) * emitted * point_shadow(k, v.world, n);
    }
    let sky_scale = frame.params.x;
    let irradiance = sh_irradiance(n);
    let r = reflect(-view, n);
    // Very rough surfaces (the ground plane, roughness 0.85): the GGX-prefiltered environment is then
    // close to the cosine-weighted irradiance about the reflection direction, which the SH terms give
    // without the two environment-map samples (most pixels are the plane; on llvmpipe they are the cost).
    var env = vec3<f32>(0.0);
    if roughness > ROUGH_ENV {
        env = sh_irradiance(r) / PI;
    } else {
        env = prefiltered(r, roughness);
    }
    let ambient_spec = env * env_brdf(f0, roughness, nv);
    let ambient_diff = (1.0 - metallic) * albedo * irradiance / PI;
    colour += (ambient_diff + ambient_spec) * sky_scale * occlusion;
    return vec4<f32>(aces(colour * frame.params.y), 1.0);
}

// Background: the sky (or a background texture) behind everything.
struct BgOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) ndc: vec2<f32>,
}

@vertex
fn vs_background(@builtin(vertex_index) i: u32) -> BgOut {
    let xy = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u)) * 2.0 - 1.0;
    var out: BgOut;
    // Reversed Z: depth 0 is infinitely far.
    out.clip = vec4<f32>(xy, 0.0, 1.0);
    out.ndc = xy;
    return out;
}

@fragment
fn fs_background(b: BgOut) -> @location(0) vec4<f32> {
    if frame.params.z > 0.5 {
        let uv = vec2<f32>(b.ndc.x * 0.5 + 0.5, 0.5 - b.ndc.y * 0.5);
        // Mipmapped and anisotropic like every texture (a background image larger than the frame).
        let c = textureSample(base_texture, base_sampler, uv).rgb;
        return vec4<f32>(c, 1.0);
    }
    let p = frame.world_from_clip * vec4<f32>(b.ndc, 1e-6, 1.0);
    let d = normalize(p.xyz / p.w - frame.camera_pos.xyz);
    if frame.environment.z > 0.5 {
        // The map as the camera sees it: level from the angle a pixel spans (continuous across the
        // map's seam, where the texture coordinates' derivatives are not).
        let m = env_dir(d);
        let uv = vec2<f32>(fract(atan2(m.y, m.x) / (2.0 * PI) + 1.0), acos(clamp(m.z, -1.0, 1.0)) / PI);
        let size = vec2<f32>(textureDimensions(env_background, 0));
        let span = max(length(dpdx(d)), length(dpdy(d))) * size.x / (2.0 * PI);
        let level = clamp(log2(max(span, 1e-6)), 0.0, frame.environment.w - 1.0);
        let c = textureSampleLevel(env_background, env_sampler, uv, level).rgb;
        return vec4<f32>(aces(c * frame.params.x * frame.params.y), 1.0);
    }
    return vec4<f32>(aces(sky(d) * frame.params.x * 1.6 * frame.params.y), 1.0);
}
