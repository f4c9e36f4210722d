// Closest-hit ray queries (src/render/gpu/ray_query.rs dispatches this): one invocation per ray over
// the BVH of shaders/bvh.wgsl, whose source is prepended to this one.

struct Ray {
    origin: vec3<f32>,
    t_max: f32,
    dir: vec3<f32>,
    pad: u32,
};

// id 0xffffffff: no hit.
struct Hit {
    t: f32,
    id: u32,
};

@group(0) @binding(0) var<storage, read> nodes: array<Node>;
@group(0) @binding(1) var<storage, read> tris: array<Tri>;
@group(0) @binding(2) var<storage, read> rays: array<Ray>;
@group(0) @binding(3) var<storage, read_write> hits: array<Hit>;

@compute @workgroup_size(64)
fn closest_hit(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    bvh_lane = lane;
    let i = gid.x;
    if (i >= arrayLength(&rays)) {
        return;
    }
    let ray = rays[i];
    let h = trace(ray.origin, ray.dir, ray.t_max, false);
    hits[i] = Hit(h.t, h.id);
}
