//! Four triangles in structure-of-arrays layout, tested against one ray at once: the Möller–Trumbore test
//! of [`super::triangle::intersect_triangle_edges`] lane by lane, in the same f64 operations and order, so
//! each lane's answer equals the scalar test bit for bit (AVX2 where available).

use super::triangle::intersect_triangle_edges;
use crate::util::simd::Simd;
use glam::DVec3;

/// Triangles per packet.
pub const LANES: usize = 4;

/// Up to four triangles as a corner and two edges, `a[axis][lane]`; unused lanes have zero edges, so
/// their determinant is 0 and they never hit.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(32))]
pub struct TrianglePacket {
    a: [[f64; LANES]; 3],
    e1: [[f64; LANES]; 3],
    e2: [[f64; LANES]; 3],
}

impl TrianglePacket {
    /// A packet of `tris` (corners), at most four.
    pub fn new(tris: &[[DVec3; 3]]) -> TrianglePacket {
        assert!(tris.len() <= LANES, "a triangle packet holds at most 4");
        let mut p = TrianglePacket {
            a: [[0.0; LANES]; 3],
            e1: [[0.0; LANES]; 3],
            e2: [[0.0; LANES]; 3],
        };
        for (lane, [a, b, c]) in tris.iter().enumerate() {
            let (e1, e2) = (*b - *a, *c - *a);
            for axis in 0..3 {
                p.a[axis][lane] = a[axis];
                p.e1[axis][lane] = e1[axis];
                p.e2[axis][lane] = e2[axis];
            }
        }
        p
    }

    fn lane(v: &[[f64; LANES]; 3], lane: usize) -> DVec3 {
        DVec3::new(v[0][lane], v[1][lane], v[2][lane])
    }

    /// Per lane, the distance `t` with `t_min < t < t_max` at which the ray meets the triangle
    /// (`hit mask` bit set), as [`super::triangle::intersect_triangle`].
    #[inline(always)]
    pub fn intersect(
        &self,
        origin: DVec3,
        dir: DVec3,
        t_min: f64,
        t_max: f64,
        simd: Simd,
    ) -> (u32, [f64; LANES]) {
        #[cfg(target_arch = "x86_64")]
        if simd.avx2 {
            // SAFETY: `Simd::avx2` is only set where the CPU has AVX2.
            return unsafe { avx2::intersect(self, origin, dir, t_min, t_max) };
        }
        let _ = simd;
        let mut mask = 0;
        let mut t = [0.0; LANES];
        for (lane, t) in t.iter_mut().enumerate() {
            let (a, e1, e2) = (
                Self::lane(&self.a, lane),
                Self::lane(&self.e1, lane),
                Self::lane(&self.e2, lane),
            );
            if let Some(hit) = intersect_triangle_edges(origin, dir, a, e1, e2, t_min, t_max) {
                *t = hit;
                mask |= 1 << lane;
            }
        }
        (mask, t)
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{TrianglePacket, LANES};
    use glam::DVec3;
    use std::arch::x86_64::*;

    type V = [__m256d; 3];

    #[inline(always)]
    unsafe fn load(v: &[[f64; LANES]; 3]) -> V {
        // SAFETY: the packet is 32-byte aligned and each row is 32 bytes.
        unsafe {
            [
                _mm256_load_pd(v[0].as_ptr()),
                _mm256_load_pd(v[1].as_ptr()),
                _mm256_load_pd(v[2].as_ptr()),
            ]
        }
    }

    #[inline(always)]
    unsafe fn splat(v: DVec3) -> V {
        [
            _mm256_set1_pd(v.x),
            _mm256_set1_pd(v.y),
            _mm256_set1_pd(v.z),
        ]
    }

    /// glam's `DVec3::cross`, operation for operation.
    #[inline(always)]
    unsafe fn cross(s: V, r: V) -> V {
        let m = |a, b| _mm256_mul_pd(a, b);
        [
            _mm256_sub_pd(m(s[1], r[2]), m(r[1], s[2])),
            _mm256_sub_pd(m(s[2], r[0]), m(r[2], s[0])),
            _mm256_sub_pd(m(s[0], r[1]), m(r[0], s[1])),
        ]
    }

    /// glam's `DVec3::dot`: `(x x' + y y') + z z'`.
    #[inline(always)]
    unsafe fn dot(s: V, r: V) -> __m256d {
        let xy = _mm256_add_pd(_mm256_mul_pd(s[0], r[0]), _mm256_mul_pd(s[1], r[1]));
        _mm256_add_pd(xy, _mm256_mul_pd(s[2], r[2]))
    }

    /// The scalar test's branches as lane masks: `det == 0` rejects (NaN passes on, as there), `u` must
    /// lie in `[0, 1]`, `v < 0` and `u + v > 1` reject, and `t_min < t < t_max`.
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn intersect(
        p: &TrianglePacket,
        origin: DVec3,
        dir: DVec3,
        t_min: f64,
        t_max: f64,
    ) -> (u32, [f64; LANES]) {
        let (a, e1, e2) = (load(&p.a), load(&p.e1), load(&p.e2));
        let d = splat(dir);
        let o = splat(origin);
        let pv = cross(d, e2);
        let det = dot(e1, pv);
        let inv = _mm256_div_pd(_mm256_set1_pd(1.0), det);
        let s = [
            _mm256_sub_pd(o[0], a[0]),
            _mm256_sub_pd(o[1], a[1]),
            _mm256_sub_pd(o[2], a[2]),
        ];
        let u = _mm256_mul_pd(dot(s, pv), inv);
        let q = cross(s, e1);
        let v = _mm256_mul_pd(dot(d, q), inv);
        let t = _mm256_mul_pd(dot(e2, q), inv);
        let zero = _mm256_setzero_pd();
        let one = _mm256_set1_pd(1.0);
        let ok = _mm256_and_pd(
            _mm256_and_pd(
                _mm256_cmp_pd::<_CMP_NEQ_UQ>(det, zero),
                _mm256_and_pd(
                    _mm256_cmp_pd::<_CMP_GE_OQ>(u, zero),
                    _mm256_cmp_pd::<_CMP_LE_OQ>(u, one),
                ),
            ),
            _mm256_and_pd(
                _mm256_and_pd(
                    _mm256_cmp_pd::<_CMP_NLT_UQ>(v, zero),
                    _mm256_cmp_pd::<_CMP_NGT_UQ>(_mm256_add_pd(u, v), one),
                ),
                _mm256_and_pd(
                    _mm256_cmp_pd::<_CMP_GT_OQ>(t, _mm256_set1_pd(t_min)),
                    _mm256_cmp_pd::<_CMP_LT_OQ>(t, _mm256_set1_pd(t_max)),
                ),
            ),
        );
        let mut out = [0.0; LANES];
        _mm256_storeu_pd(out.as_mut_ptr(), t);
        (_mm256_movemask_pd(ok) as u32, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::raytrace::triangle::intersect_triangle;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Every lane equals the scalar test bit for bit, with both kernels, on rays aimed at random points,
    /// at vertices and at edge midpoints (where rounding decides), and with partly filled packets.
    #[test]
    fn each_lane_equals_the_scalar_test_bit_for_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut pick = |s: f64| {
            DVec3::new(
                rng.random_range(-s..s),
                rng.random_range(-s..s),
                rng.random_range(-s..s),
            )
        };
        let kernels = [Simd::detect(), Simd::portable()];
        let (mut hits, mut rays) = (0, 0);
        for round in 0..4000 {
            let n = 1 + round % LANES;
            let tris: Vec<[DVec3; 3]> = (0..n).map(|_| [pick(1.0), pick(1.0), pick(1.0)]).collect();
            let packet = TrianglePacket::new(&tris);
            let [a, b, c] = tris[round % n];
            let target = match round % 4 {
                0 => a,
                1 => 0.5 * (b + c),
                2 => (a + b + c) / 3.0,
                _ => pick(1.0),
            };
            let origin = pick(4.0);
            let dir = target - origin;
            let (t_min, t_max) = if round % 5 == 0 {
                (0.0, 1.0)
            } else {
                (0.0, f64::INFINITY)
            };
            for simd in kernels {
                let (mask, t) = packet.intersect(origin, dir, t_min, t_max, simd);
                for (lane, [a, b, c]) in tris.iter().enumerate() {
                    let want = intersect_triangle(origin, dir, *a, *b, *c, t_min, t_max);
                    let got = (mask >> lane & 1 == 1).then_some(t[lane]);
                    assert_eq!(
                        got.map(f64::to_bits),
                        want.map(f64::to_bits),
                        "round {round} lane {lane} ({simd:?})"
                    );
                    hits += want.is_some() as usize;
                    rays += 1;
                }
                assert_eq!(mask >> n, 0, "round {round}: an unused lane hit");
            }
        }
        assert!(hits > rays / 10, "test set too easy: {hits} of {rays} hit");
    }
}
