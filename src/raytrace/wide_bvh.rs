//! An eight-wide BVH for CPU ray queries.
//!
//! obvhs builds the tree (PLOC, reinsertion, SAH leaf collapse: [`obvhs::bvh2::builder::build_bvh2`]); it is
//! then collapsed here into nodes of eight children whose f32 boxes sit in structure-of-arrays layout, so
//! one ray is tested against all eight boxes at once: AVX2 where the CPU has it (detected at run time), a
//! plain loop elsewhere. obvhs's own 8-wide CWBVH quantises child boxes to bytes, which costs a
//! dequantisation per node on the CPU; full f32 boxes trade memory (224 bytes a node) for that.
//!
//! The box test is conservative: the far distance (never negative: rays start at `t >= 0`) is scaled up by
//! a few f32 steps (as in Ize's robust BVH traversal), and the caller's boxes carry their own margin, so a
//! primitive the ray meets is never culled. The scaling also covers the f32 rounding of a distant origin:
//! it widens the interval by 2^-21 of the distance travelled, more than the origin's own rounding
//! (2^-24 of its distance from the coordinate origin) once the ray has come from afar, while near the mesh
//! the boxes' margin covers it. Rays with a non-finite origin or direction meet nothing.
//! Leaves are tested by a closure, as in obvhs; it receives the leaf's number, and
//! [`WideBvh::leaf_primitives`] names the primitives in it (so the caller can keep them in packets).

use crate::util::simd::Simd;
use obvhs::aabb::Aabb;
use obvhs::bvh2::builder::build_bvh2;
use obvhs::bvh2::Bvh2;
use obvhs::{Boundable, BvhBuildParams};
use std::mem::MaybeUninit;
use std::time::Duration;

/// Children per node.
const WIDTH: usize = 8;
/// Child code of an unused slot (its box is empty and never hit).
const EMPTY: u32 = u32::MAX;
/// Child codes with this bit are leaves: `LEAF | leaf number`.
const LEAF: u32 = 1 << 31;
/// Scale of the far distance that covers the box test's rounding (1 + 2^-21).
const ROBUST_FAR: f32 = 1.0 + 4.0 * f32::EPSILON;
/// Traversal stack slots on the call stack; deeper trees use a heap stack.
const INLINE_STACK: usize = 256;

/// Build settings: obvhs's `very_slow_build` (the best trees of its presets) with leaves of at most
/// `max_leaf` primitives.
pub const fn build_params(max_leaf: u32) -> BvhBuildParams {
    let mut p = BvhBuildParams::very_slow_build();
    p.max_prims_per_leaf = max_leaf;
    p
}

/// Eight child boxes, `lo[axis][child]` and `hi[axis][child]`, and what each child is.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(32))]
struct Node8 {
    lo: [[f32; WIDTH]; 3],
    hi: [[f32; WIDTH]; 3],
    child: [u32; WIDTH],
}

impl Node8 {
    const EMPTY: Node8 = Node8 {
        lo: [[f32::INFINITY; WIDTH]; 3],
        hi: [[f32::NEG_INFINITY; WIDTH]; 3],
        child: [EMPTY; WIDTH],
    };

    fn set(&mut self, slot: usize, aabb: &Aabb, child: u32) {
        for a in 0..3 {
            self.lo[a][slot] = aabb.min[a];
            self.hi[a][slot] = aabb.max[a];
        }
        self.child[slot] = child;
    }
}

/// A ray in f32 for the box tests: `origin + t dir` for `tmin <= t <= tmax`.
#[derive(Clone, Copy, Debug)]
pub struct WideRay {
    origin: [f32; 3],
    inv_dir: [f32; 3],
    /// Per axis, whether the direction is negative (the near plane is then the box's upper side).
    neg: [bool; 3],
    pub tmin: f32,
    pub tmax: f32,
    /// Origin and direction are finite (a ray that is not meets nothing).
    finite: bool,
}

impl WideRay {
    /// A ray; `tmin` must not be negative (the box test's widening assumes `t >= 0`).
    pub fn new(origin: [f32; 3], dir: [f32; 3], tmin: f32, tmax: f32) -> WideRay {
        debug_assert!(tmin >= 0.0, "WideRay: tmin {tmin} < 0");
        // A zero component gives +-f32::MAX rather than an infinity, so `0 * inv` is 0, never NaN.
        let inv = |d: f32| {
            let i = 1.0 / d;
            if i.is_finite() {
                i
            } else {
                f32::MAX.copysign(i)
            }
        };
        WideRay {
            origin,
            inv_dir: dir.map(inv),
            neg: dir.map(|d| d.is_sign_negative()),
            tmin,
            tmax,
            finite: origin.iter().chain(&dir).all(|x| x.is_finite()) && tmin >= 0.0,
        }
    }
}

/// An eight-wide BVH over caller-owned primitives. `Sync`: one serves all threads.
#[derive(Debug, Clone)]
pub struct WideBvh {
    nodes: Vec<Node8>,
    /// The caller's primitive index at each leaf position; leaves hold consecutive positions.
    primitive_indices: Vec<u32>,
    /// Per leaf, its first position and primitive count.
    leaves: Vec<(u32, u32)>,
    /// Levels of nodes below the root (bounds the traversal stack).
    depth: usize,
}

impl WideBvh {
    /// Builds the tree over `prims` (obvhs Bvh2, then collapsed to eight children per node).
    pub fn build<T: Boundable>(prims: &[T], params: BvhBuildParams) -> WideBvh {
        assert!(
            prims.len() < LEAF as usize,
            "a BVH holds fewer than 2^31 primitives"
        );
        let mut bvh = WideBvh {
            nodes: Vec::new(),
            primitive_indices: Vec::new(),
            leaves: Vec::new(),
            depth: 0,
        };
        if prims.is_empty() {
            return bvh;
        }
        let bvh2 = build_bvh2(prims, params, &mut Duration::default());
        bvh.primitive_indices = bvh2.primitive_indices.clone();
        bvh.depth = collapse(&bvh2, 0, &mut bvh.nodes, &mut bvh.leaves).1;
        #[cfg(debug_assertions)]
        bvh.validate(prims);
        bvh
    }

    /// The number of leaves.
    pub fn leaf_count(&self) -> usize {
        self.leaves.len()
    }

    /// The caller's indices of the primitives in leaf `leaf`.
    pub fn leaf_primitives(&self, leaf: usize) -> &[u32] {
        let (first, count) = self.leaves[leaf];
        &self.primitive_indices[first as usize..(first + count) as usize]
    }

    /// Whether `hit(leaf)` returns true for a leaf whose box the ray meets, visiting nearer boxes first;
    /// stops at the first. Inlined, so that the caller's AVX2 function compiles it (and `hit`) for AVX2.
    #[inline(always)]
    pub fn any_hit<F: FnMut(usize) -> bool>(&self, ray: &WideRay, simd: Simd, hit: F) -> bool {
        if self.nodes.is_empty() || !ray.finite {
            return false;
        }
        let mut inline = [MaybeUninit::uninit(); INLINE_STACK];
        let mut heap = Vec::new();
        let stack = self.stack(&mut inline, &mut heap);
        #[cfg(target_arch = "x86_64")]
        if simd.avx2 {
            // SAFETY: `Simd::avx2` is only set where the CPU has AVX2.
            return any_hit_with(&self.nodes, ray, stack, hit, |n, r| unsafe {
                avx2::node_mask(n, r)
            });
        }
        let _ = simd;
        any_hit_with(&self.nodes, ray, stack, hit, node_mask_portable)
    }

    /// Visits the leaves whose boxes the ray meets, nearest box first; `hit(leaf)` returns a new (smaller)
    /// `tmax` when it finds an intersection, and boxes beyond it are skipped.
    #[inline(always)]
    pub fn closest_hit<F: FnMut(usize) -> Option<f32>>(&self, ray: &WideRay, simd: Simd, hit: F) {
        if self.nodes.is_empty() || !ray.finite {
            return;
        }
        let mut inline = [MaybeUninit::uninit(); INLINE_STACK];
        let mut heap = Vec::new();
        let stack = self.stack(&mut inline, &mut heap);
        #[cfg(target_arch = "x86_64")]
        if simd.avx2 {
            // SAFETY: `Simd::avx2` is only set where the CPU has AVX2.
            return closest_hit_with(&self.nodes, ray, stack, hit, |n, r| unsafe {
                avx2::node_mask(n, r)
            });
        }
        let _ = simd;
        closest_hit_with(&self.nodes, ray, stack, hit, node_mask_portable)
    }

    /// Visits the leaves whose boxes meet the box `lo..hi` (each once, in a fixed order).
    pub fn leaves_in_box<F: FnMut(usize)>(&self, lo: [f32; 3], hi: [f32; 3], mut visit: F) {
        if self.nodes.is_empty() || !(0..3).all(|a| lo[a] <= hi[a]) {
            return;
        }
        let mut inline = [MaybeUninit::uninit(); INLINE_STACK];
        let mut heap = Vec::new();
        let stack = self.stack(&mut inline, &mut heap);
        stack[0].write((0, 0.0));
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            // SAFETY: entries below the old `sp` were written.
            let c = unsafe { stack[sp].assume_init().0 };
            if c & LEAF != 0 {
                visit((c & !LEAF) as usize);
                continue;
            }
            let n = &self.nodes[c as usize];
            for slot in 0..WIDTH {
                let meets = n.child[slot] != EMPTY
                    && (0..3).all(|a| n.lo[a][slot] <= hi[a] && lo[a] <= n.hi[a][slot]);
                if meets {
                    stack[sp].write((n.child[slot], 0.0));
                    sp += 1;
                }
            }
        }
    }

    /// A stack for one traversal: at most 7 pending children per level, plus the root.
    #[inline(always)]
    fn stack<'a>(
        &self,
        inline: &'a mut [Entry; INLINE_STACK],
        heap: &'a mut Vec<Entry>,
    ) -> &'a mut [Entry] {
        let need = (WIDTH - 1) * (self.depth + 1) + 1;
        if need <= INLINE_STACK {
            inline
        } else {
            heap.resize(need, MaybeUninit::uninit());
            heap
        }
    }

    /// Debug builds: every primitive sits in exactly one leaf, and every box contains its primitives.
    #[cfg(debug_assertions)]
    fn validate<T: Boundable>(&self, prims: &[T]) {
        let mut seen = vec![0u32; self.primitive_indices.len()];
        for node in &self.nodes {
            for slot in 0..WIDTH {
                let c = node.child[slot];
                if c == EMPTY || c & LEAF == 0 {
                    continue;
                }
                let (first, count) = self.leaves[(c & !LEAF) as usize];
                for pos in first as usize..(first + count) as usize {
                    seen[pos] += 1;
                    let b = prims[self.primitive_indices[pos] as usize].aabb();
                    for a in 0..3 {
                        assert!(node.lo[a][slot] <= b.min[a] && b.max[a] <= node.hi[a][slot]);
                    }
                }
            }
        }
        assert!(
            seen.iter().all(|&n| n == 1),
            "a primitive is not in exactly one leaf"
        );
    }
}

/// A traversal stack entry: a child code and its entry distance (written before it is read).
type Entry = MaybeUninit<(u32, f32)>;

/// Pushes `entry` onto `stack[start..*sp]`, kept sorted by decreasing distance (the nearest on top).
#[inline(always)]
fn push_sorted(stack: &mut [Entry], start: usize, sp: &mut usize, entry: (u32, f32)) {
    let mut j = *sp;
    // SAFETY: entries below `sp` were written.
    while j > start && unsafe { stack[j - 1].assume_init().1 } < entry.1 {
        stack[j] = stack[j - 1];
        j -= 1;
    }
    stack[j].write(entry);
    *sp += 1;
}

/// Writes the wide node for Bvh2 node `n` (and its subtree, after it) and returns its index and the
/// subtree's depth. A node's children are found by opening, while fewer than eight, the inner child with
/// the largest surface area.
fn collapse(
    bvh2: &Bvh2,
    n: usize,
    out: &mut Vec<Node8>,
    leaves: &mut Vec<(u32, u32)>,
) -> (u32, usize) {
    let node = &bvh2.nodes[n];
    let mut kids: Vec<usize> = if node.prim_count > 0 {
        vec![n]
    } else {
        let f = node.first_index as usize;
        vec![f, f + 1]
    };
    while kids.len() < WIDTH {
        let widest = kids
            .iter()
            .enumerate()
            .filter(|(_, &k)| bvh2.nodes[k].prim_count == 0)
            .max_by(|a, b| {
                let area = |k: usize| bvh2.nodes[k].aabb.half_area();
                area(*a.1).total_cmp(&area(*b.1))
            })
            .map(|(i, _)| i);
        let Some(i) = widest else { break };
        let f = bvh2.nodes[kids[i]].first_index as usize;
        kids[i] = f;
        kids.push(f + 1);
    }
    let at = out.len();
    out.push(Node8::EMPTY);
    let mut depth = 0;
    for (slot, &k) in kids.iter().enumerate() {
        let kid = &bvh2.nodes[k];
        let code = if kid.prim_count > 0 {
            leaves.push((kid.first_index, kid.prim_count));
            LEAF | (leaves.len() - 1) as u32
        } else {
            let (index, below) = collapse(bvh2, k, out, leaves);
            depth = depth.max(below + 1);
            index
        };
        let aabb = kid.aabb;
        out[at].set(slot, &aabb, code);
    }
    (at as u32, depth)
}

/// The hit mask of a node's eight boxes and their entry distances (portable).
#[inline(always)]
fn node_mask_portable(node: &Node8, ray: &WideRay) -> (u32, [f32; WIDTH]) {
    let mut mask = 0;
    let mut near = [0f32; WIDTH];
    for (i, near) in near.iter_mut().enumerate() {
        let mut t0 = ray.tmin;
        let mut t1 = ray.tmax;
        for a in 0..3 {
            let (n, f) = if ray.neg[a] {
                (node.hi[a][i], node.lo[a][i])
            } else {
                (node.lo[a][i], node.hi[a][i])
            };
            t0 = t0.max((n - ray.origin[a]) * ray.inv_dir[a]);
            t1 = t1.min((f - ray.origin[a]) * ray.inv_dir[a]);
        }
        *near = t0;
        mask |= ((t0 <= t1 * ROBUST_FAR) as u32) << i;
    }
    (mask, near)
}

/// Any-hit traversal with a given box test. Children are visited nearest first (leaves too): an occluded
/// segment usually ends at the first surface it meets.
#[inline(always)]
fn any_hit_with<F, M>(
    nodes: &[Node8],
    ray: &WideRay,
    stack: &mut [Entry],
    mut hit: F,
    mask_of: M,
) -> bool
where
    F: FnMut(usize) -> bool,
    M: Fn(&Node8, &WideRay) -> (u32, [f32; WIDTH]),
{
    let mut sp = 0;
    let mut c = 0u32;
    loop {
        if c & LEAF != 0 {
            if hit((c & !LEAF) as usize) {
                return true;
            }
        } else {
            let n = &nodes[c as usize];
            let (mut mask, nears) = mask_of(n, ray);
            let start = sp;
            while mask != 0 {
                let slot = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                push_sorted(stack, start, &mut sp, (n.child[slot], nears[slot]));
            }
        }
        if sp == 0 {
            return false;
        }
        sp -= 1;
        // SAFETY: entries below the old `sp` were written.
        c = unsafe { stack[sp].assume_init().0 };
    }
}

/// Nearest-first traversal with a given box test.
#[inline(always)]
fn closest_hit_with<F, M>(
    nodes: &[Node8],
    ray: &WideRay,
    stack: &mut [Entry],
    mut hit: F,
    mask_of: M,
) where
    F: FnMut(usize) -> Option<f32>,
    M: Fn(&Node8, &WideRay) -> (u32, [f32; WIDTH]),
{
    let mut ray = *ray;
    let mut sp = 0;
    stack[0].write((0, ray.tmin));
    sp += 1;
    while sp > 0 {
        sp -= 1;
        // SAFETY: entries below the old `sp` were written.
        let (c, near) = unsafe { stack[sp].assume_init() };
        if near > ray.tmax * ROBUST_FAR {
            continue;
        }
        if c & LEAF != 0 {
            if let Some(t) = hit((c & !LEAF) as usize) {
                ray.tmax = ray.tmax.min(t);
            }
            continue;
        }
        let n = &nodes[c as usize];
        let (mut mask, nears) = mask_of(n, &ray);
        let start = sp;
        while mask != 0 {
            let slot = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            push_sorted(stack, start, &mut sp, (n.child[slot], nears[slot]));
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{Node8, WideRay, ROBUST_FAR, WIDTH};
    use std::arch::x86_64::*;

    /// The hit mask of a node's eight boxes and their entry distances, eight lanes at once. For finite
    /// rays NaN cannot arise (the inverse direction is finite; empty slots give +-inf); `max`/`min` keep
    /// the ray bound as the second operand.
    #[inline]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn node_mask(node: &Node8, ray: &WideRay) -> (u32, [f32; WIDTH]) {
        let mut t0 = _mm256_set1_ps(ray.tmin);
        let mut t1 = _mm256_set1_ps(ray.tmax);
        for a in 0..3 {
            let (n, f) = if ray.neg[a] {
                (&node.hi[a], &node.lo[a])
            } else {
                (&node.lo[a], &node.hi[a])
            };
            let o = _mm256_set1_ps(ray.origin[a]);
            let inv = _mm256_set1_ps(ray.inv_dir[a]);
            // SAFETY: Node8 is 32-byte aligned and each row is 32 bytes.
            let tn = _mm256_mul_ps(_mm256_sub_ps(_mm256_load_ps(n.as_ptr()), o), inv);
            let tf = _mm256_mul_ps(_mm256_sub_ps(_mm256_load_ps(f.as_ptr()), o), inv);
            t0 = _mm256_max_ps(tn, t0);
            t1 = _mm256_min_ps(tf, t1);
        }
        let t1 = _mm256_mul_ps(t1, _mm256_set1_ps(ROBUST_FAR));
        let mask = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(t0, t1)) as u32;
        let mut near = [0f32; WIDTH];
        _mm256_storeu_ps(near.as_mut_ptr(), t0);
        (mask, near)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3A;

    #[derive(Clone, Copy)]
    struct Cube(Vec3A);

    impl Boundable for Cube {
        fn aabb(&self) -> Aabb {
            Aabb {
                min: self.0 - Vec3A::splat(0.25),
                max: self.0 + Vec3A::splat(0.25),
            }
        }
    }

    /// The boxes a ray along +x at height `y` meets, by traversal and by direct slab tests.
    fn boxes_hit(bvh: &WideBvh, prims: &[Cube], y: f32, simd: Simd) -> (Vec<u32>, Vec<u32>) {
        let ray = WideRay::new([-100.0, y, 0.1], [1.0, 0.0, 0.0], 0.0, f32::INFINITY);
        let mut got = Vec::new();
        bvh.closest_hit(&ray, simd, |leaf| {
            got.extend_from_slice(bvh.leaf_primitives(leaf));
            None
        });
        got.sort();
        let want = (0..prims.len() as u32)
            .filter(|&i| {
                (prims[i as usize].0.y - y).abs() <= 0.25 && prims[i as usize].0.z.abs() <= 0.35
            })
            .collect();
        (got, want)
    }

    /// A 20 x 20 grid of unit boxes in the plane z = 0, and its tree.
    fn cube_grid() -> (Vec<Cube>, WideBvh) {
        let prims: Vec<Cube> = (0..400)
            .map(|i| Cube(Vec3A::new((i % 20) as f32, (i / 20) as f32, 0.0)))
            .collect();
        let bvh = WideBvh::build(&prims, build_params(4));
        (prims, bvh)
    }

    /// A 20 x 20 grid of boxes: the traversal reaches exactly the leaves whose boxes the ray meets (plus
    /// leaf neighbours), every primitive sits in one leaf, and both kernels agree.
    #[test]
    fn traversal_reaches_the_boxes_on_the_ray_with_both_kernels() {
        let (prims, bvh) = cube_grid();
        let mut all: Vec<u32> = (0..bvh.leaf_count())
            .flat_map(|l| bvh.leaf_primitives(l).to_vec())
            .collect();
        all.sort();
        assert_eq!(all, (0..400).collect::<Vec<u32>>());
        for y in [0.0, 3.1, 7.9, 19.2, 25.0] {
            let mut results = Vec::new();
            for simd in [Simd::detect(), Simd::portable()] {
                let (got, want) = boxes_hit(&bvh, &prims, y, simd);
                for w in &want {
                    assert!(got.contains(w), "y {y}: box {w} on the ray was not reached");
                }
                results.push(got);
            }
            assert_eq!(results[0], results[1], "y {y}: kernels disagree");
        }
        // Any-hit stops at the first leaf it is told is a hit.
        let ray = WideRay::new([-100.0, 3.0, 0.0], [1.0, 0.0, 0.0], 0.0, f32::INFINITY);
        let mut calls = 0;
        assert!(bvh.any_hit(&ray, Simd::detect(), |_| {
            calls += 1;
            true
        }));
        assert_eq!(calls, 1);
        let mut nearest = None;
        bvh.any_hit(&ray, Simd::detect(), |leaf| {
            nearest = Some(bvh.leaf_primitives(leaf).to_vec());
            true
        });
        // Nearest first: the first leaf reached holds a box of the ray's first column.
        let first = nearest.unwrap();
        assert!(
            first.contains(&60),
            "the first leaf reached was {first:?}, not the one holding box 60 at x = 0"
        );
    }

    /// The leaves a box query visits hold exactly the boxes that meet the query box (each once), by
    /// brute force over the grid of [`traversal_reaches_the_boxes_on_the_ray_with_both_kernels`].
    #[test]
    fn a_box_query_visits_the_leaves_of_the_boxes_it_meets() {
        let (prims, bvh) = cube_grid();
        for (lo, hi) in [
            ([2.6, 3.1, -1.0], [5.2, 3.9, 1.0]),
            ([-5.0, -5.0, 0.2], [0.1, 0.1, 0.3]),
            ([0.0, 0.0, 0.3], [20.0, 20.0, 1.0]),
            ([3.0, 3.0, 0.0], [2.0, 4.0, 0.0]),
        ] {
            let mut leaves = Vec::new();
            bvh.leaves_in_box(lo, hi, |leaf| leaves.push(leaf));
            let mut seen = leaves.clone();
            seen.sort();
            seen.dedup();
            assert_eq!(seen.len(), leaves.len(), "a leaf visited twice");
            let got: Vec<u32> = leaves
                .iter()
                .flat_map(|&l| bvh.leaf_primitives(l).to_vec())
                .collect();
            let meets = |c: &Cube| {
                let b = c.aabb();
                (0..3).all(|a| b.min[a] <= hi[a] && lo[a] <= b.max[a])
            };
            for (i, c) in prims.iter().enumerate() {
                if meets(c) {
                    assert!(got.contains(&(i as u32)), "box {i} meets {lo:?}..{hi:?}");
                }
            }
            // Only leaves whose box (the union of their boxes) meets the query.
            for &l in &leaves {
                let (mut bl, mut bh) = (Vec3A::splat(f32::INFINITY), Vec3A::splat(-f32::INFINITY));
                for &i in bvh.leaf_primitives(l) {
                    let b = prims[i as usize].aabb();
                    (bl, bh) = (bl.min(b.min), bh.max(b.max));
                }
                assert!(
                    (0..3).all(|a| bl[a] <= hi[a] && lo[a] <= bh[a]),
                    "leaf {l} is off the box"
                );
            }
            if lo[0] > hi[0] {
                assert!(leaves.is_empty());
            }
        }
    }

    #[test]
    fn empty_and_single_primitive_trees() {
        let ray = WideRay::new([-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0.0, 10.0);
        let empty = WideBvh::build::<Cube>(&[], build_params(4));
        assert!(!empty.any_hit(&ray, Simd::detect(), |_| true));
        let one = WideBvh::build(&[Cube(Vec3A::ZERO)], build_params(4));
        assert_eq!(one.leaf_count(), 1);
        assert!(one.any_hit(&ray, Simd::detect(), |_| true));
        let away = WideRay::new([-1.0, 2.0, 0.0], [1.0, 0.0, 0.0], 0.0, 10.0);
        assert!(!one.any_hit(&away, Simd::portable(), |_| true));
        let short = WideRay::new([-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0.0, 0.5);
        assert!(!one.any_hit(&short, Simd::detect(), |_| true));
    }
}
