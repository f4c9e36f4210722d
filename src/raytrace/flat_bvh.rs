//! An eight-wide compressed BVH flattened for the GPU (issue 30's path tracer): obvhs builds it
//! ([`obvhs::cwbvh::builder::build_cwbvh_from_tris`]: PLOC with spatial splits, reinsertion, then the
//! collapse into CWBVH nodes of Ylitie et al., "Efficient Incoherent Ray Traversal on GPUs Through
//! Compressed Wide BVHs", HPG 2017, with the same presets as [`crate::raytrace::wide_bvh`]); its nodes
//! become an array of 80-byte [`FlatNode`]s and its triangles are stored in leaf order as 48-byte
//! [`FlatTriangle`]s, both plain `Pod` data laid out as WGSL's storage structs, so they upload as
//! storage buffers unchanged and `shaders/bvh.wgsl` traverses them.
//!
//! Why eight-wide and quantised: on Mesa's lavapipe (the adapter where there is no GPU) every storage
//! load of a value that differs between the lanes of a SIMD group runs as a loop over the lanes, so the
//! traversal's cost is the number of words it loads. A node here holds eight children's boxes, each
//! plane one byte on the node's grid, in 80 bytes; the binary tree this replaced loaded 56 bytes for two
//! children. Measured in BENCHMARKS.md ("Path-traced appearance against Cycles").
//!
//! [`FlatBvh::closest_hit`] is that traversal on the CPU in the same f32 arithmetic (the same child
//! order, stack and tests), the reference the GPU kernel is checked against; it is itself checked
//! against every triangle tested by brute force.

use bytemuck::{Pod, Zeroable};
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::cwbvh::node::CwBvhNode;
use obvhs::triangle::Triangle;
use std::time::Duration;

/// One CWBVH node, as obvhs lays it out (`CwBvhNode`), in five 16-byte words:
/// - `head`: the grid's origin (x, y, z as f32 bits) and, in `w`, the grid's three power-of-two
///   exponents (bytes 0-2) and the mask of children that are inner nodes (byte 3);
/// - `links`: the first child node, the first triangle, and eight bytes of child metadata (an inner
///   child: `24 + slot`; a leaf: its triangle offset in the low 5 bits, its count in unary above);
/// - `qx`, `qy`, `qz`: per axis, the eight children's low planes then their high planes, one byte each.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct FlatNode {
    pub head: [u32; 4],
    pub links: [u32; 4],
    pub qx: [u32; 4],
    pub qy: [u32; 4],
    pub qz: [u32; 4],
}

/// One triangle, with the index it had in the mesh (in the shader, `id` is the `w` of `v0`).
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct FlatTriangle {
    pub v0: [f32; 3],
    pub id: u32,
    pub v1: [f32; 3],
    pub pad1: u32,
    pub v2: [f32; 3],
    pub pad2: u32,
}

/// The traversal stack's entries (node groups; at most one per level of the tree). `shaders/bvh.wgsl`
/// holds the same number per invocation in workgroup memory.
pub const STACK: usize = 32;

/// The deepest tree (levels of nodes) the stack holds: one entry per level above the deepest.
pub const MAX_DEPTH: usize = STACK + 1;

/// Below this `|det|` a ray is taken as parallel to a triangle.
const PARALLEL: f32 = 1e-12;

/// The nearest a child box may be entered (obvhs's epsilon; in the scene's units, mm).
const NEAR: f32 = 1e-4;

/// A mesh's BVH as the GPU reads it.
#[derive(Debug, Clone)]
pub struct FlatBvh {
    pub nodes: Vec<FlatNode>,
    pub triangles: Vec<FlatTriangle>,
    /// Levels of nodes from the root to the deepest leaf (0: no nodes); the traversal needs
    /// `depth - 1` stack entries at most.
    pub depth: usize,
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `1 / d`, with a zero (or tiny) component replaced by the largest finite value of its sign, so the
/// slab test never computes `0 * inf` (WGSL does not promise infinities).
pub fn safe_inverse(d: [f32; 3]) -> [f32; 3] {
    d.map(|c| {
        if c.abs() < 1e-30 {
            f32::MAX.copysign(c)
        } else {
            1.0 / c
        }
    })
}

/// Byte `c` of eight bytes held in two words.
fn byte8(lo: u32, hi: u32, c: u32) -> u32 {
    (if c >= 4 { hi } else { lo } >> ((c & 3) * 8)) & 0xff
}

/// The ray's octant as the child order reads it: bit 2 for +x, bit 1 for +y, bit 0 for +z.
fn octant(dir: [f32; 3]) -> u32 {
    (u32::from(dir[0] >= 0.0) << 2) | (u32::from(dir[1] >= 0.0) << 1) | u32::from(dir[2] >= 0.0)
}

/// The children of `n` that `origin + t dir` enters within `(NEAR, t_max]`, as a hit mask: an inner
/// child sets bit `24 + (slot ^ octant)` (so the highest bit is the nearest child in the ray's
/// direction), a leaf sets its triangles' bits (offsets from the node's first triangle). Each plane is
/// placed on the grid (`origin + q 2^e`) before the slab test, so an axis-parallel ray meets no
/// `0 * inf`.
fn node_hits(n: &FlatNode, origin: [f32; 3], inv: [f32; 3], oct: u32, t_max: f32) -> u32 {
    let e = [0, 1, 2].map(|a| f32::from_bits(((n.head[3] >> (8 * a)) & 0xff) << 23));
    let base = [0, 1, 2].map(|a| f32::from_bits(n.head[a]) - origin[a]);
    let planes = [n.qx, n.qy, n.qz];
    let mut mask = 0;
    for c in 0..8u32 {
        let m = byte8(n.links[2], n.links[3], c);
        if m == 0 {
            continue;
        }
        let mut near = NEAR;
        let mut far = t_max;
        for a in 0..3 {
            let q = planes[a];
            let lo = (byte8(q[0], q[1], c) as f32 * e[a] + base[a]) * inv[a];
            let hi = (byte8(q[2], q[3], c) as f32 * e[a] + base[a]) * inv[a];
            near = near.max(lo.min(hi));
            far = far.min(lo.max(hi));
        }
        if near <= far {
            let inner = m & (m << 1) & 0x10 != 0;
            let bit = (m ^ if inner { oct } else { 0 }) & 0x1f;
            mask |= ((m >> 5) & 7) << bit;
        }
    }
    mask
}

/// Möller–Trumbore: the ray parameter of the hit with triangle `t`, if it lies in `(0, t_max)`.
pub fn intersect(t: &FlatTriangle, origin: [f32; 3], dir: [f32; 3], t_max: f32) -> Option<f32> {
    let e1 = sub(t.v1, t.v0);
    let e2 = sub(t.v2, t.v0);
    let p = cross(dir, e2);
    let det = dot(e1, p);
    if det.abs() < PARALLEL {
        return None;
    }
    let inv = 1.0 / det;
    let s = sub(origin, t.v0);
    let u = dot(s, p) * inv;
    // Written as the shader writes it (a NaN passes both there).
    #[allow(clippy::manual_range_contains)]
    if u < 0.0 || u > 1.0 {
        return None;
    }
    let q = cross(s, e1);
    let v = dot(dir, q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let hit = dot(e2, q) * inv;
    (hit > 0.0 && hit < t_max).then_some(hit)
}

/// Levels of nodes from the root (node 0) down to the deepest leaf.
fn tree_depth(nodes: &[FlatNode]) -> usize {
    if nodes.is_empty() {
        return 0;
    }
    let mut deepest = 0;
    let mut todo = vec![(0usize, 1usize)];
    while let Some((i, level)) = todo.pop() {
        deepest = deepest.max(level);
        let n = &nodes[i];
        // A node's inner children sit one after another from its first child.
        let inner = (n.head[3] >> 24).count_ones() as usize;
        todo.extend((0..inner).map(|k| (n.links[0] as usize + k, level + 1)));
    }
    deepest
}

impl FlatBvh {
    /// The BVH of a triangle mesh (f32 positions), leaves of at most `max_leaf` triangles (1 to 3, the
    /// most a CWBVH leaf holds; larger values are taken as 3). A triangle that spatial splits cut into
    /// pieces sits in several leaves, so `triangles` may hold it more than once.
    pub fn build(positions: &[[f32; 3]], triangles: &[[u32; 3]], max_leaf: u32) -> FlatBvh {
        let v = |i: u32| glam::Vec3A::from(positions[i as usize]);
        let prims: Vec<Triangle> = triangles
            .iter()
            .map(|t| Triangle {
                v0: v(t[0]),
                v1: v(t[1]),
                v2: v(t[2]),
            })
            .collect();
        if prims.is_empty() {
            return FlatBvh {
                nodes: Vec::new(),
                triangles: Vec::new(),
                depth: 0,
            };
        }
        let params = crate::raytrace::wide_bvh::build_params(max_leaf.clamp(1, 3));
        let bvh = build_cwbvh_from_tris(&prims, params, &mut Duration::default());
        let nodes: Vec<FlatNode> = bvh
            .nodes
            .iter()
            .map(|n: &CwBvhNode| bytemuck::cast(*n))
            .collect();
        let triangles = bvh
            .primitive_indices
            .iter()
            .map(|&i| {
                let p = &prims[i as usize];
                FlatTriangle {
                    v0: p.v0.into(),
                    id: i,
                    v1: p.v1.into(),
                    pad1: 0,
                    v2: p.v2.into(),
                    pad2: 0,
                }
            })
            .collect();
        let depth = tree_depth(&nodes);
        FlatBvh {
            nodes,
            triangles,
            depth,
        }
    }

    /// The BVH of posed meshes in one frame (a scene in camera or world coordinates: `x = R x_m + t`),
    /// with each instance's first triangle id: triangle ids run over the instances in order, so the
    /// instance of id `k` is the last one whose first id is at most `k` ([`FlatBvh::instance_of`]).
    pub fn build_posed(
        instances: &[(&crate::objects::Mesh, crate::geometry::Pose)],
        max_leaf: u32,
    ) -> (FlatBvh, Vec<u32>) {
        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        let mut first = Vec::with_capacity(instances.len());
        for (mesh, pose) in instances {
            first.push(triangles.len() as u32);
            let base = positions.len() as u32;
            positions.extend(mesh.positions.iter().map(|p| {
                let x = pose.r * *p + pose.t;
                [x.x as f32, x.y as f32, x.z as f32]
            }));
            triangles.extend(mesh.triangles.iter().map(|t| t.map(|v| v + base)));
        }
        (FlatBvh::build(&positions, &triangles, max_leaf), first)
    }

    /// The instance a triangle id of [`FlatBvh::build_posed`] belongs to.
    pub fn instance_of(first: &[u32], id: u32) -> usize {
        first.partition_point(|&f| f <= id).saturating_sub(1)
    }

    /// Whether the GPU traversal's stack ([`STACK`] entries) holds this tree's deepest path.
    pub fn fits_stack(&self) -> bool {
        self.depth <= MAX_DEPTH
    }

    /// The nearest hit `(t, triangle id)` of `origin + t dir` for `0 < t < t_max`: the traversal of
    /// `shaders/bvh.wgsl`, on the CPU. A group of children still to visit waits on the stack while the
    /// nearest is entered; a node's leaf triangles are tested before the next node is.
    pub fn closest_hit(&self, origin: [f32; 3], dir: [f32; 3], t_max: f32) -> Option<(f32, u32)> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv = safe_inverse(dir);
        let oct = octant(dir);
        let mut best = t_max;
        let mut id = None;
        let mut stack = [[0u32; 2]; STACK];
        let mut sp = 0usize;
        // (first node, hit bits in the high byte and the inner-child mask in the low byte), and
        // (first triangle, hit bits): the root is the one inner child of a virtual group.
        let mut group = [0u32, 0x8000_0000];
        let mut prims = [0u32, 0];
        loop {
            while prims[1] != 0 {
                let k = 31 - prims[1].leading_zeros();
                prims[1] &= !(1 << k);
                let t = &self.triangles[(prims[0] + k) as usize];
                if let Some(hit) = intersect(t, origin, dir, best) {
                    best = hit;
                    id = Some(t.id);
                }
            }
            if group[1] & 0xff00_0000 != 0 {
                let hits = group[1];
                let bit = 31 - hits.leading_zeros();
                group[1] &= !(1 << bit);
                if group[1] & 0xff00_0000 != 0 && sp < STACK {
                    stack[sp] = group;
                    sp += 1;
                }
                let slot = (bit - 24) ^ oct;
                let rank = (hits & !(u32::MAX << slot)).count_ones();
                let n = &self.nodes[(group[0] + rank) as usize];
                let mask = node_hits(n, origin, inv, oct, best);
                group = [n.links[0], (mask & 0xff00_0000) | (n.head[3] >> 24)];
                prims = [n.links[1], mask & 0x00ff_ffff];
            } else {
                group = [0, 0];
            }
            if prims[1] == 0 && group[1] & 0xff00_0000 == 0 {
                if sp == 0 {
                    break;
                }
                sp -= 1;
                group = stack[sp];
            }
        }
        id.map(|i| (best, i))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The mug's triangles in f32.
    fn mug() -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
        let m = crate::objects::Builtin::Mug.mesh();
        let p = m
            .positions
            .iter()
            .map(|v| [v.x as f32, v.y as f32, v.z as f32])
            .collect();
        (p, m.triangles.clone())
    }

    #[test]
    fn the_traversal_finds_the_brute_force_nearest_hit() {
        let (p, t) = mug();
        let bvh = FlatBvh::build(&p, &t, 3);
        // Every triangle is in a leaf (spatial splits may put one in several).
        let mut seen = vec![false; t.len()];
        bvh.triangles
            .iter()
            .for_each(|tri| seen[tri.id as usize] = true);
        assert!(seen.iter().all(|&s| s), "a triangle is in no leaf");
        assert!(bvh.nodes.len() > 1);
        assert!(bvh.depth > 1 && bvh.fits_stack(), "depth {}", bvh.depth);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (mut hits, n) = (0, 4000);
        for _ in 0..n {
            let o = [
                rng.random_range(-200.0..200.0f32),
                rng.random_range(-200.0..200.0f32),
                rng.random_range(-200.0..200.0f32),
            ];
            let target = [
                rng.random_range(-50.0..50.0f32),
                rng.random_range(-50.0..50.0f32),
                rng.random_range(-50.0..50.0f32),
            ];
            let d = sub(target, o);
            let got = bvh.closest_hit(o, d, f32::MAX);
            let mut want: Option<(f32, u32)> = None;
            for tri in &bvh.triangles {
                let limit = want.map_or(f32::MAX, |w| w.0);
                if let Some(h) = intersect(tri, o, d, limit) {
                    want = Some((h, tri.id));
                }
            }
            assert_eq!(
                got.map(|g| g.0),
                want.map(|w| w.0),
                "ray {o:?} -> {target:?}"
            );
            hits += got.is_some() as usize;
        }
        assert!(hits > n / 4, "{hits} of {n} rays hit the mug");
    }

    #[test]
    fn axis_aligned_rays_hit_a_unit_square() {
        let p = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ];
        let bvh = FlatBvh::build(&p, &[[0, 1, 2], [0, 2, 3]], 1);
        let hit = bvh.closest_hit([0.25, 0.5, 2.0], [0.0, 0.0, -1.0], f32::MAX);
        assert_eq!(hit, Some((2.0, 1)));
        assert_eq!(
            bvh.closest_hit([2.0, 0.5, 2.0], [0.0, 0.0, -1.0], f32::MAX),
            None
        );
        assert_eq!(
            bvh.closest_hit([0.25, 0.5, 2.0], [0.0, 0.0, -1.0], 1.5),
            None
        );
    }
}
