// Closest-hit and any-hit traversal of an eight-wide compressed BVH (CWBVH, Ylitie et al. 2017, as
// obvhs lays it out; src/raytrace/flat_bvh.rs flattens it) in storage buffers. A library: the shader
// that includes it (its source is prepended) declares `nodes: array<Node>` and `tris: array<Tri>`, runs
// 64 invocations per workgroup and sets `bvh_lane` to its `local_invocation_index` before tracing. The
// same arithmetic, child order and stack as FlatBvh::closest_hit on the CPU.
//
// The traversal stack lives in workgroup memory, one column per invocation (on the GL backend,
// src/render/gpu/bvh_stack.rs rewrites it into a private array): a function's private array
// is zero-filled on every call and, on Mesa's lavapipe, spilled lane by lane (there a private stack cost
// the binary tree this replaced about a third of its traversal time; BENCHMARKS.md). Nodes and triangles
// are read as whole 16-byte words, so each is a few loads.

// See FlatNode: head (grid origin, exponents and inner-child mask), links (first child, first
// triangle, child metadata), per axis the children's low then high planes, one byte each.
struct Node {
    head: vec4<u32>,
    links: vec4<u32>,
    qx: vec4<u32>,
    qy: vec4<u32>,
    qz: vec4<u32>,
};

// A triangle's corners; the w of `v0_id` is the triangle's index in the mesh (as bits).
struct Tri {
    v0_id: vec4<f32>,
    v1: vec4<f32>,
    v2: vec4<f32>,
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

// Stack entries per invocation (FlatBvh::fits_stack checks every tree against it), and invocations
// per workgroup.
const STACK: u32 = 32u;
const BVH_GROUP: u32 = 64u;
const NO_HIT: u32 = 0xffffffffu;
const PARALLEL: f32 = 1e-12;
const BIG: f32 = 3.4028235e38;
// The nearest a child box may be entered (mm).
const NEAR: f32 = 1e-4;

// Node groups still to visit: entry k of invocation i at k * BVH_GROUP + i.
var<workgroup> bvh_stack: array<vec2<u32>, 2048>;
var<private> bvh_lane: u32;

fn safe_inverse(d: vec3<f32>) -> vec3<f32> {
    let big = select(vec3<f32>(BIG), vec3<f32>(-BIG), d < vec3<f32>(0.0));
    return select(vec3<f32>(1.0) / d, big, abs(d) < vec3<f32>(1e-30));
}

// Möller–Trumbore: (t, u, v) of the hit with t in (0, t_max), or t = -1.
fn intersect(t: Tri, origin: vec3<f32>, dir: vec3<f32>, t_max: f32) -> vec3<f32> {
    let v0 = t.v0_id.xyz;
    let e1 = t.v1.xyz - v0;
    let e2 = t.v2.xyz - v0;
    let p = cross(dir, e2);
    let det = dot(e1, p);
    if (abs(det) < PARALLEL) {
        return vec3<f32>(-1.0, 0.0, 0.0);
    }
    let inv = 1.0 / det;
    let s = origin - v0;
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

// Byte c (0-7) of eight bytes held in two words, as a float.
fn byte8(w: vec2<u32>, c: u32) -> f32 {
    return f32((select(w.x, w.y, c >= 4u) >> ((c & 3u) * 8u)) & 0xffu);
}

// The children of `n` the ray enters within (NEAR, t_max], as a hit mask: an inner child sets bit
// 24 + (slot ^ octant) (the highest bit is the nearest child in the ray's direction), a leaf its
// triangles' bits. Each plane is put on the grid before the slab test, so no 0 * inf arises.
fn node_hits(n: Node, origin: vec3<f32>, inv: vec3<f32>, oct: u32, t_max: f32) -> u32 {
    let w = n.head.w;
    let e = vec3<f32>(bitcast<f32>((w & 0xffu) << 23u), bitcast<f32>(((w >> 8u) & 0xffu) << 23u), bitcast<f32>(((w >> 16u) & 0xffu) << 23u));
    let base = bitcast<vec3<f32>>(n.head.xyz) - origin;
    var mask = 0u;
    for (var c = 0u; c < 8u; c++) {
        let m = (select(n.links.z, n.links.w, c >= 4u) >> ((c & 3u) * 8u)) & 0xffu;
        if (m == 0u) {
            continue;
        }
        let lo = (vec3<f32>(byte8(n.qx.xy, c), byte8(n.qy.xy, c), byte8(n.qz.xy, c)) * e + base) * inv;
        let hi = (vec3<f32>(byte8(n.qx.zw, c), byte8(n.qy.zw, c), byte8(n.qz.zw, c)) * e + base) * inv;
        let a = min(lo, hi);
        let b = max(lo, hi);
        let near = max(max(max(a.x, a.y), a.z), NEAR);
        let far = min(min(min(b.x, b.y), b.z), t_max);
        if (near <= far) {
            let inner = (m & (m << 1u) & 0x10u) != 0u;
            let bit = (m ^ select(0u, oct, inner)) & 0x1fu;
            mask |= ((m >> 5u) & 7u) << bit;
        }
    }
    return mask;
}

// The nearest hit of `origin + t dir` for 0 < t < t_max; with `any`, the first hit found. A group of
// children still to visit waits on the stack while the nearest is entered; a node's leaf triangles are
// tested before the next node is.
fn trace(origin: vec3<f32>, dir: vec3<f32>, t_max: f32, any: bool) -> TraceHit {
    var hit = TraceHit(t_max, NO_HIT, 0.0, 0.0, 0u);
    let inv = safe_inverse(dir);
    let oct = select(0u, 4u, dir.x >= 0.0) | select(0u, 2u, dir.y >= 0.0) | select(0u, 1u, dir.z >= 0.0);
    var sp = 0u;
    // (first node, hit bits in the high byte | inner-child mask), (first triangle, hit bits): the root
    // is the one inner child of a virtual group.
    var group = vec2<u32>(0u, 0x80000000u);
    var prims = vec2<u32>(0u, 0u);
    loop {
        while (prims.y != 0u) {
            let k = firstLeadingBit(prims.y);
            prims.y &= ~(1u << k);
            let slot = prims.x + k;
            let tri = tris[slot];
            let h = intersect(tri, origin, dir, hit.t);
            if (h.x >= 0.0) {
                hit = TraceHit(h.x, bitcast<u32>(tri.v0_id.w), h.y, h.z, slot);
                if (any) {
                    return hit;
                }
            }
        }
        if ((group.y & 0xff000000u) != 0u) {
            let hits = group.y;
            let bit = firstLeadingBit(hits);
            group.y &= ~(1u << bit);
            if ((group.y & 0xff000000u) != 0u && sp < STACK) {
                bvh_stack[sp * BVH_GROUP + bvh_lane] = group;
                sp++;
            }
            let slot = (bit - 24u) ^ oct;
            let rank = countOneBits(hits & ~(0xffffffffu << slot));
            let n = nodes[group.x + rank];
            let mask = node_hits(n, origin, inv, oct, hit.t);
            group = vec2<u32>(n.links.x, (mask & 0xff000000u) | (n.head.w >> 24u));
            prims = vec2<u32>(n.links.y, mask & 0x00ffffffu);
        } else {
            group = vec2<u32>(0u, 0u);
        }
        if (prims.y == 0u && (group.y & 0xff000000u) == 0u) {
            if (sp == 0u) {
                break;
            }
            sp--;
            group = bvh_stack[sp * BVH_GROUP + bvh_lane];
        }
    }
    return hit;
}
