//! A binary BVH flattened for the GPU (the first part of issue 30's path tracer): obvhs builds the tree
//! ([`obvhs::bvh2::builder::build_bvh2`], the same presets as [`crate::raytrace::wide_bvh`]); its nodes
//! become an array of 32-byte [`FlatNode`]s and its triangles are stored in leaf order as 48-byte
//! [`FlatTriangle`]s, both plain `Pod` data laid out as WGSL's storage structs (`vec3<f32>` then a
//! `u32` fills 16 bytes), so they upload as storage buffers unchanged and `shaders/bvh.wgsl`
//! traverses them.
//!
//! [`FlatBvh::closest_hit`] is that traversal on the CPU in the same f32 arithmetic (nearer child first,
//! a 64-entry stack, Möller–Trumbore with the same tests), the reference the GPU kernel is checked
//! against; it is itself checked against every triangle tested by brute force.

use bytemuck::{Pod, Zeroable};
use obvhs::bvh2::builder::build_bvh2;
use obvhs::triangle::Triangle;
use std::time::Duration;

/// One node: an inner node (`count == 0`) has its children at `first` and `first + 1`; a leaf has
/// triangles `first .. first + count` of [`FlatBvh::triangles`].
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct FlatNode {
    pub min: [f32; 3],
    pub first: u32,
    pub max: [f32; 3],
    pub count: u32,
}

/// One triangle, with the index it had in the mesh.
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

/// The deepest traversal the stack holds (obvhs's trees of meshes up to millions of triangles are far
/// shallower).
pub const STACK: usize = 64;

/// Below this `|det|` a ray is taken as parallel to a triangle.
const PARALLEL: f32 = 1e-12;

/// A mesh's BVH as the GPU reads it.
#[derive(Debug, Clone)]
pub struct FlatBvh {
    pub nodes: Vec<FlatNode>,
    pub triangles: Vec<FlatTriangle>,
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

/// The ray parameter at which `origin + t dir` enters the node's box within `(0, t_max]`, if it does.
fn enter(n: &FlatNode, origin: [f32; 3], inv: [f32; 3], t_max: f32) -> Option<f32> {
    let mut near = 0.0f32;
    let mut far = t_max;
    for a in 0..3 {
        let t0 = (n.min[a] - origin[a]) * inv[a];
        let t1 = (n.max[a] - origin[a]) * inv[a];
        near = near.max(t0.min(t1));
        far = far.min(t0.max(t1));
    }
    (near <= far).then_some(near)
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

impl FlatBvh {
    /// The BVH of a triangle mesh (f32 positions), leaves of at most `max_leaf` triangles.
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
            };
        }
        let params = crate::raytrace::wide_bvh::build_params(max_leaf);
        let bvh = build_bvh2(&prims, params, &mut Duration::default());
        let nodes = bvh
            .nodes
            .iter()
            .map(|n| FlatNode {
                min: n.aabb.min.into(),
                first: n.first_index,
                max: n.aabb.max.into(),
                count: n.prim_count,
            })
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
        FlatBvh { nodes, triangles }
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

    /// The nearest hit `(t, triangle id)` of `origin + t dir` for `0 < t < t_max`: the traversal of
    /// `shaders/bvh.wgsl`, on the CPU.
    pub fn closest_hit(&self, origin: [f32; 3], dir: [f32; 3], t_max: f32) -> Option<(f32, u32)> {
        let inv = safe_inverse(dir);
        let root = self.nodes.first()?;
        enter(root, origin, inv, t_max)?;
        let mut best = t_max;
        let mut id = None;
        let mut stack = [0u32; STACK];
        let mut sp = 0usize;
        let mut node = 0u32;
        loop {
            let n = &self.nodes[node as usize];
            if n.count > 0 {
                for k in n.first..n.first + n.count {
                    let t = &self.triangles[k as usize];
                    if let Some(hit) = intersect(t, origin, dir, best) {
                        best = hit;
                        id = Some(t.id);
                    }
                }
            } else {
                let (l, r) = (n.first, n.first + 1);
                let tl = enter(&self.nodes[l as usize], origin, inv, best);
                let tr = enter(&self.nodes[r as usize], origin, inv, best);
                match (tl, tr) {
                    (Some(a), Some(b)) => {
                        let (near, far) = if a <= b { (l, r) } else { (r, l) };
                        if sp < STACK {
                            stack[sp] = far;
                            sp += 1;
                        }
                        node = near;
                        continue;
                    }
                    (Some(_), None) => {
                        node = l;
                        continue;
                    }
                    (None, Some(_)) => {
                        node = r;
                        continue;
                    }
                    (None, None) => {}
                }
            }
            if sp == 0 {
                break;
            }
            sp -= 1;
            node = stack[sp];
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
        let bvh = FlatBvh::build(&p, &t, 4);
        assert_eq!(bvh.triangles.len(), t.len());
        assert!(bvh.nodes.len() > 1);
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
