//! A BVH over one mesh (built once by obvhs, laid out eight wide: [`super::wide_bvh`]), traversed in f32
//! with exact f64 triangle tests.
//!
//! Node boxes are the f64 triangle bounds rounded outwards to f32, so every box contains its triangle
//! exactly; the traversal's t bounds are widened by one f32 step in the same spirit. Hits are decided in
//! f64 by the test of [`super::triangle::intersect_triangle`] (the triangles of a leaf four at once:
//! [`TrianglePacket`]), so queries agree with a brute-force loop over all triangles.
//!
//! Where the CPU has AVX2, each query runs in one function compiled for it, with the BVH traversal, the
//! box tests and the triangle tests inlined into it.

use super::triangle_packet::{TrianglePacket, LANES};
use super::wide_bvh::{self, WideBvh, WideRay};
use crate::util::simd::Simd;
use glam::{DVec3, Vec3A};
use obvhs::aabb::Aabb;
use obvhs::Boundable;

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

/// The body of [`MeshBvh::occluded`], written out in each kernel's function so that the leaf closure is
/// compiled with that function's target features (and inlined into the traversal).
macro_rules! occluded_body {
    ($bvh:expr, $origin:expr, $dir:expr, $t_min:expr, $t_max:expr, $simd:expr) => {{
        let (bvh, origin, dir, t_min, t_max, simd) = ($bvh, $origin, $dir, $t_min, $t_max, $simd);
        let ray = MeshBvh::ray(origin, dir, t_max);
        bvh.bvh.any_hit(
            &ray,
            simd,
            #[inline(always)]
            |leaf| {
                let (mask, _) = bvh.packets[leaf].intersect(origin, dir, t_min, t_max, simd);
                mask != 0
            },
        )
    }};
}

/// The body of [`MeshBvh::closest`] (see [`occluded_body`]).
macro_rules! closest_body {
    ($bvh:expr, $origin:expr, $dir:expr, $t_min:expr, $simd:expr) => {{
        let (bvh, origin, dir, t_min, simd) = ($bvh, $origin, $dir, $t_min, $simd);
        let ray = MeshBvh::ray(origin, dir, f64::INFINITY);
        let mut best: Option<(f64, u32)> = None;
        bvh.bvh.closest_hit(
            &ray,
            simd,
            #[inline(always)]
            |leaf| {
                let (mut mask, t) =
                    bvh.packets[leaf].intersect(origin, dir, t_min, f64::INFINITY, simd);
                let mut shrunk = None;
                while mask != 0 {
                    let lane = mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    let t_max = best.map_or(f64::INFINITY, |b| b.0);
                    let face = bvh.packet_faces[leaf][lane];
                    if t[lane] < t_max || (t[lane] == t_max && best.is_none_or(|b| face < b.1)) {
                        best = Some((t[lane], face));
                        // Shrink the f32 bound without cutting off hits equal in f64.
                        shrunk = Some(up(t[lane]).next_up());
                    }
                }
                shrunk
            },
        );
        best
    }};
}

/// A mesh BVH. `Sync`: one instance serves all threads.
pub struct MeshBvh {
    bvh: WideBvh,
    /// The triangles of each leaf (at most four).
    packets: Vec<TrianglePacket>,
    /// Mesh triangle index of each packet lane.
    packet_faces: Vec<[u32; LANES]>,
    simd: Simd,
    pub triangle_count: usize,
}

impl MeshBvh {
    /// Builds the BVH ([`wide_bvh::build_params`] with leaves of at most one packet: of the leaf sizes
    /// 1 to 4 and collapse costs 1, 3 and 6, four and 3 traverse fastest on Linemod meshes).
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
        let bvh = WideBvh::build(&prims, wide_bvh::build_params(LANES as u32));
        let mut packets = Vec::with_capacity(bvh.leaf_count());
        let mut packet_faces = Vec::with_capacity(bvh.leaf_count());
        for leaf in 0..bvh.leaf_count() {
            let faces = bvh.leaf_primitives(leaf);
            let tris: Vec<[DVec3; 3]> = faces.iter().map(|&f| prims[f as usize].v).collect();
            packets.push(TrianglePacket::new(&tris));
            let mut lanes = [u32::MAX; LANES];
            lanes[..faces.len()].copy_from_slice(faces);
            packet_faces.push(lanes);
        }
        MeshBvh {
            bvh,
            packets,
            packet_faces,
            simd: Simd::detect(),
            triangle_count: triangles.len(),
        }
    }

    /// Visits the mesh triangles (by index) whose boxes meet the box `lo..hi`: every triangle with a
    /// point in the box, and a few more.
    pub fn triangles_in_box<F: FnMut(u32)>(&self, lo: DVec3, hi: DVec3, mut visit: F) {
        let (lo, hi) = (
            [down(lo.x), down(lo.y), down(lo.z)],
            [up(hi.x), up(hi.y), up(hi.z)],
        );
        self.bvh.leaves_in_box(lo, hi, |leaf| {
            for &face in self.packet_faces[leaf].iter().filter(|&&f| f != u32::MAX) {
                visit(face);
            }
        });
    }

    /// The same tree with the portable kernels (for comparing them with the SIMD ones).
    pub fn without_simd(mut self) -> MeshBvh {
        self.simd = Simd::portable();
        self
    }

    /// Whether the AVX2 kernels are in use.
    pub fn uses_avx2(&self) -> bool {
        self.simd.uses_avx2()
    }

    #[inline(always)]
    fn ray(origin: DVec3, dir: DVec3, t_max: f64) -> WideRay {
        let tmax = if t_max.is_finite() {
            up(t_max)
        } else {
            f32::INFINITY
        };
        let f = |v: DVec3| [v.x as f32, v.y as f32, v.z as f32];
        WideRay::new(f(origin), f(dir), 0.0, tmax)
    }

    /// Whether a triangle meets `origin + t dir` for `t_min < t < t_max` (exact f64 test per triangle).
    /// `t_min` must not be negative.
    pub fn occluded(&self, origin: DVec3, dir: DVec3, t_min: f64, t_max: f64) -> bool {
        debug_assert!(
            t_min >= 0.0 || t_min.is_nan(),
            "MeshBvh::occluded: t_min {t_min} < 0"
        );
        // An empty or NaN range, or a non-finite ray: no triangle test can succeed.
        let empty = t_max <= t_min || t_max.is_nan() || t_min.is_nan();
        if empty || !origin.is_finite() || !dir.is_finite() {
            return false;
        }
        #[cfg(target_arch = "x86_64")]
        if self.simd.avx2 {
            // SAFETY: `Simd::avx2` is only set where the CPU has AVX2.
            return unsafe { self.occluded_avx2(origin, dir, t_min, t_max) };
        }
        occluded_body!(self, origin, dir, t_min, t_max, Simd::portable())
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn occluded_avx2(&self, origin: DVec3, dir: DVec3, t_min: f64, t_max: f64) -> bool {
        occluded_body!(self, origin, dir, t_min, t_max, self.simd)
    }

    /// The closest hit `(t, mesh triangle index)` with `t > t_min`; ties at equal f64 `t` go to the lower
    /// triangle index.
    /// `t_min` must not be negative.
    pub fn closest(&self, origin: DVec3, dir: DVec3, t_min: f64) -> Option<(f64, u32)> {
        debug_assert!(
            t_min >= 0.0 || t_min.is_nan(),
            "MeshBvh::closest: t_min {t_min} < 0"
        );
        if t_min.is_nan() || !origin.is_finite() || !dir.is_finite() {
            return None;
        }
        #[cfg(target_arch = "x86_64")]
        if self.simd.avx2 {
            // SAFETY: `Simd::avx2` is only set where the CPU has AVX2.
            return unsafe { self.closest_avx2(origin, dir, t_min) };
        }
        closest_body!(self, origin, dir, t_min, Simd::portable())
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn closest_avx2(&self, origin: DVec3, dir: DVec3, t_min: f64) -> Option<(f64, u32)> {
        closest_body!(self, origin, dir, t_min, self.simd)
    }
}
