// Closest-hit and any-hit traversal of a binary BVH in storage buffers (src/raytrace/flat_bvh.rs lays
// them out). A library: the shader that includes it (its source is prepended) declares
// `nodes: array<Node>` and `tris: array<Tri>`. The nearer child first, a 64-entry stack, Möller–Trumbore;
// the same arithmetic as FlatBvh::closest_hit on the CPU.

struct Node {
    min: vec3<f32>,
    first: u32,
    max: vec3<f32>,
    count: u32,
};

struct Tri {
    v0: vec3<f32>,
    id: u32,
    v1: vec3<f32>,
    pad1: u32,
    v2: vec3<f32>,
    pad2: u32,
};

// A traversal's result: `id` NO_HIT for none (then `t` is the ray's t_max); `u`, `v` the barycentric
// weights of the triangle's second and third vertices; `slot` its index in `tris`.
struct TraceHit {
    t: f32,
    id: u32,
    u: f32,
    v: f32,
    slot: u32,
};

const STACK: u32 = 64u;
const NO_HIT: u32 = 0xffffffffu;
const PARALLEL: f32 = 1e-12;
const BIG: f32 = 3.4028235e38;

fn safe_inverse(d: vec3<f32>) -> vec3<f32> {
    let big = select(vec3<f32>(BIG), vec3<f32>(-BIG), d < vec3<f32>(0.0));
    return select(vec3<f32>(1.0) / d, big, abs(d) < vec3<f32>(1e-30));
}

// The parameter at which the ray enters the node's box within (0, t_max], or -1 when it misses.
fn enter(n: Node, origin: vec3<f32>, inv: vec3<f32>, t_max: f32) -> f32 {
    let t0 = (n.min - origin) * inv;
    let t1 = (n.max - origin) * inv;
    let lo = min(t0, t1);
    let hi = max(t0, t1);
    let near = max(max(max(lo.x, lo.y), lo.z), 0.0);
    let far = min(min(min(hi.x, hi.y), hi.z), t_max);
    return select(-1.0, near, near <= far);
}

// Möller–Trumbore: (t, u, v) of the hit with t in (0, t_max), or t = -1.
fn intersect(t: Tri, origin: vec3<f32>, dir: vec3<f32>, t_max: f32) -> vec3<f32> {
    let e1 = t.v1 - t.v0;
    let e2 = t.v2 - t.v0;
    let p = cross(dir, e2);
    let det = dot(e1, p);
    if (abs(det) < PARALLEL) {
        return vec3<f32>(-1.0, 0.0, 0.0);
    }
    let inv = 1.0 / det;
    let s = origin - t.v0;
    let u = dot(s, p) * inv;
    if (u < 0.0 || u > 1.0) {
        return vec3<f32>(-1.0, 0.0, 0.0);
    }
    let q = cross(s, e1);
    let v = dot(dir, q) * inv;
    if (v < 0.0 || u + v > 1.0) {
        return vec3<f32>(-1.0, 0.0, 0.0);
    }
    let h = dot(e2, q) * inv;
    return vec3<f32>(select(-1.0, h, h > 0.0 && h < t_max), u, v);
}

// The nearest hit of `origin + t dir` for 0 < t < t_max; with `any`, the first hit found.
fn trace(origin: vec3<f32>, dir: vec3<f32>, t_max: f32, any: bool) -> TraceHit {
    var hit = TraceHit(t_max, NO_HIT, 0.0, 0.0, 0u);
    if (arrayLength(&nodes) == 0u) {
        return hit;
    }
    let inv = safe_inverse(dir);
    if (enter(nodes[0], origin, inv, t_max) < 0.0) {
        return hit;
    }
    var stack: array<u32, STACK>;
    var sp = 0u;
    var node = 0u;
    loop {
        let n = nodes[node];
        if (n.count > 0u) {
            for (var k = n.first; k < n.first + n.count; k++) {
                let h = intersect(tris[k], origin, dir, hit.t);
                if (h.x >= 0.0) {
                    hit = TraceHit(h.x, tris[k].id, h.y, h.z, k);
                    if (any) {
                        return hit;
                    }
                }
            }
        } else {
            let l = n.first;
            let r = n.first + 1u;
            let tl = enter(nodes[l], origin, inv, hit.t);
            let tr = enter(nodes[r], origin, inv, hit.t);
            if (tl >= 0.0 && tr >= 0.0) {
                if (sp < STACK) {
                    stack[sp] = select(l, r, tl <= tr);
                    sp++;
                }
                node = select(r, l, tl <= tr);
                continue;
            }
            if (tl >= 0.0) {
                node = l;
                continue;
            }
            if (tr >= 0.0) {
                node = r;
                continue;
            }
        }
        if (sp == 0u) {
            break;
        }
        sp--;
        node = stack[sp];
    }
    return hit;
}
