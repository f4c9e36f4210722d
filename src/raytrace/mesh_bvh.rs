//! A BVH over one mesh (obvhs CWBVH, built once), traversed in f32 with exact f64 triangle tests.
//!
//! Node boxes are the f64 triangle bounds rounded outwards to f32, so every box contains its triangle
//! exactly; the traversal's t bounds are widened by one f32 step in the same spirit. Hits are decided by
//! [`intersect_triangle`] in f64, so queries agree with a brute-force loop over all triangles.

use super::triangle::intersect_triangle;
use glam::{DVec3, Vec3A};
use obvhs::aabb::Aabb;
use obvhs::cwbvh::builder::build_cwbvh;
use obvhs::cwbvh::CwBvh;
use obvhs::ray::{Ray, RayHit};
use obvhs::{Boundable, BvhBuildParams};
use std::time::Duration;

/// One triangle in f64 with a conservative f32 box, widened by `margin` so that f32 ray-box tests of
/// rays through an edge or a corner of the box cannot miss it.
#[derive(Debug, Clone, Copy)]
struct BoxedTriangle {
    v: [DVec3; 3],
    margin: f64,
}

fn down(x: f64) -> f32 {
    let f = x as f32;
    if f as f64 > x {
        f.next_down()
    } else {
        f
    }
}

fn up(x: f64) -> f32 {
    let f = x as f32;
    if (f as f64) < x {
        f.next_up()
    } else {
        f
    }
}

impl Boundable for BoxedTriangle {
    fn aabb(&self) -> Aabb {
        let lo = self.v[0].min(self.v[1]).min(self.v[2]) - DVec3::splat(self.margin);
        let hi = self.v[0].max(self.v[1]).max(self.v[2]) + DVec3::splat(self.margin);
        Aabb {
            min: Vec3A::new(down(lo.x), down(lo.y), down(lo.z)),
            max: Vec3A::new(up(hi.x), up(hi.y), up(hi.z)),
        }
    }
}

/// A mesh BVH. `Sync`: one instance serves all threads.
pub struct MeshBvh {
    bvh: CwBvh,
    /// Triangles in BVH slot order.
    slots: Vec<[DVec3; 3]>,
    /// Mesh triangle index of each slot.
    slot_face: Vec<u32>,
    pub triangle_count: usize,
}

fn to_f32(v: DVec3) -> Vec3A {
    Vec3A::new(v.x as f32, v.y as f32, v.z as f32)
}

impl MeshBvh {
    /// Builds the BVH (obvhs `very_slow_build`: SAH with pre-splits; the fastest traversal of its presets here).
    pub fn new(positions: &[DVec3], triangles: &[[u32; 3]]) -> MeshBvh {
        // A few f32 steps of the largest coordinate (5e-5 mm for a 100 mm object).
        let scale = positions
            .iter()
            .fold(1.0f64, |m, p| m.max(p.abs().max_element()));
        let margin = 4.0 * f32::EPSILON as f64 * scale;
        let prims: Vec<BoxedTriangle> = triangles
            .iter()
            .map(|t| BoxedTriangle {
                v: t.map(|i| positions[i as usize]),
                margin,
            })
            .collect();
        let bvh = build_cwbvh(
            &prims,
            BvhBuildParams::very_slow_build(),
            &mut Duration::default(),
        );
        let slot_face: Vec<u32> = bvh.primitive_indices.clone();
        let slots = slot_face.iter().map(|&i| prims[i as usize].v).collect();
        MeshBvh {
            bvh,
            slots,
            slot_face,
            triangle_count: triangles.len(),
        }
    }

    fn ray(origin: DVec3, dir: DVec3, t_max: f64) -> Ray {
        let tmax = if t_max.is_finite() {
            up(t_max)
        } else {
            f32::INFINITY
        };
        Ray::new(to_f32(origin), to_f32(dir), 0.0, tmax)
    }

    /// Whether a triangle meets `origin + t dir` for `t_min < t < t_max` (exact f64 test per triangle).
    pub fn occluded(&self, origin: DVec3, dir: DVec3, t_min: f64, t_max: f64) -> bool {
        if t_max <= t_min {
            return false;
        }
        let ray = Self::ray(origin, dir, t_max);
        !self.bvh.ray_traverse_miss(ray, |_, slot| {
            let [a, b, c] = self.slots[slot];
            // Any value below the ray's tmax stops the traversal.
            match intersect_triangle(origin, dir, a, b, c, t_min, t_max) {
                Some(_) => 0.0,
                None => f32::INFINITY,
            }
        })
    }

    /// The closest hit `(t, mesh triangle index)` with `t > t_min`; ties at equal f64 `t` go to the lower
    /// triangle index.
    pub fn closest(&self, origin: DVec3, dir: DVec3, t_min: f64) -> Option<(f64, u32)> {
        let ray = Self::ray(origin, dir, f64::INFINITY);
        let mut best: Option<(f64, u32)> = None;
        let mut hit = RayHit::none();
        self.bvh.ray_traverse(ray, &mut hit, |_, slot| {
            let [a, b, c] = self.slots[slot];
            let t_max = best.map_or(f64::INFINITY, |b| b.0);
            match intersect_triangle(origin, dir, a, b, c, t_min, f64::INFINITY) {
                Some(t) if t <= t_max => {
                    let face = self.slot_face[slot];
                    if t < t_max || best.is_none_or(|b| face < b.1) {
                        best = Some((t, face));
                    }
                    // Shrink the f32 bound without cutting off hits equal in f64.
                    up(t).next_up()
                }
                _ => f32::INFINITY,
            }
        });
        best
    }
}
