//! Collision shapes of the rigid-body drop (`scene.collider`): BlenderProc's default, the convex hull
//! of the mesh, or (this crate's default) a convex decomposition with parry's VHACD, computed once per
//! mesh per job on a copy of the mesh decimated to at most [`MAX_DECOMPOSITION_VERTICES`] vertices.
//!
//! A hull lets objects hover over concave supports (a bowl's opening, a mug's handle, a torus's hole:
//! what BlenderProc users report); the decomposition follows the surface to VHACD's concavity tolerance,
//! its parts grown into each other so that contacts next to where two parts meet push out through the
//! surface ([`crate::scene::part_growth`]).
//! Shapes are lists of convex parts, each given by points in the model frame (mm): the corners of the
//! part's hull to [`HULL_TOLERANCE_MM`] ([`crate::scene::hull::hull_corners`]); the physics engine
//! takes the convex hull of each part.

use crate::objects::Mesh;
use crate::raytrace::MeshBvh;
use crate::scene::part_growth::{
    grow_parts, surface_samples, GROWTH_REACH_MM, GROWTH_TOLERANCE_MM, SAMPLE_SPACING_MM,
};
use crate::scene::physics::RigidShape;
use crate::scene::surface_contacts::Surface;
use glam::DVec3;
use rapier3d::parry::math::Vector as PVector;
use rapier3d::parry::transformation::vhacd::{VHACDParameters, VHACD};
use std::collections::HashMap;
use std::sync::{Arc, OnceLock};

/// The decomposition runs on a copy of the mesh with at most this many vertices.
pub const MAX_DECOMPOSITION_VERTICES: usize = 20_000;

/// VHACD's settings: parry's defaults (voxel resolution 64) with half its concavity tolerance, 0.005
/// of the bounding box's diagonal, so that parts follow concave supports to about a millimetre on
/// Linemod-sized objects.
fn parameters() -> VHACDParameters {
    VHACDParameters {
        concavity: 0.005,
        ..VHACDParameters::default()
    }
}

/// Which collision shape the drop gives each object.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum ColliderKind {
    /// Convex parts from parry's VHACD (voxel resolution 64, concavity 0.005).
    #[default]
    Decomposition,
    /// The convex hull of the mesh (BlenderProc's `collision_shape="CONVEX_HULL"`).
    Hull,
}

/// A collision shape: convex parts, each as points in the model frame (mm).
#[derive(Debug, Clone)]
pub struct ColliderShape {
    pub parts: Vec<Vec<DVec3>>,
    /// The mesh on which the drop measures this shape's contacts with other such shapes
    /// ([`crate::scene::surface_contacts`]): a decomposition's; `None` for a hull (BlenderProc's
    /// shape, contacts on the hull), also the hull a mesh gets where VHACD finds no part.
    pub surface: Option<Arc<Surface>>,
    /// The physics engine's shape of the parts, built by the first drop that uses it (one per mesh
    /// per job, not one per object per scene).
    rigid: OnceLock<Option<RigidShape>>,
}

impl PartialEq for ColliderShape {
    fn eq(&self, other: &ColliderShape) -> bool {
        self.parts == other.parts
    }
}

impl ColliderShape {
    /// The shape whose convex parts are the hulls of `parts`, its contacts measured on `surface`
    /// where given.
    pub fn from_parts(parts: Vec<Vec<DVec3>>, surface: Option<Arc<Surface>>) -> ColliderShape {
        ColliderShape {
            parts,
            surface,
            rigid: OnceLock::new(),
        }
    }

    /// rapier's shape of the parts; `None` when a part has no hull.
    pub fn rigid(&self) -> Option<&RigidShape> {
        self.rigid
            .get_or_init(|| RigidShape::new(&self.parts, self.surface.clone()))
            .as_ref()
    }

    /// The shape of `kind` for `mesh` (whose BVH is `bvh`). A mesh VHACD finds no part in (open or
    /// degenerate) gets its hull.
    pub fn new(mesh: &Arc<Mesh>, bvh: &Arc<MeshBvh>, kind: ColliderKind) -> ColliderShape {
        let hull = || ColliderShape::from_parts(vec![hull_safe(&corners(&mesh.positions))], None);
        match kind {
            ColliderKind::Hull => hull(),
            ColliderKind::Decomposition => {
                let parts = decompose(mesh, MAX_DECOMPOSITION_VERTICES);
                if parts.is_empty() {
                    hull()
                } else {
                    ColliderShape::from_parts(
                        parts.iter().map(|p| hull_safe(&corners(p))).collect(),
                        Some(Arc::new(Surface::new(mesh.clone(), bvh.clone()))),
                    )
                }
            }
        }
    }
}

/// VHACD's convex parts of `mesh` (decimated to at most `max_vertices` first), each the points of the
/// hull of the mesh's triangles in that part (parry's `compute_exact_convex_hulls`), grown into its
/// neighbours ([`crate::scene::part_growth`]), in mm.
pub fn decompose(mesh: &Mesh, max_vertices: usize) -> Vec<Vec<DVec3>> {
    let (positions, triangles) = decimate(&mesh.positions, &mesh.triangles, max_vertices);
    if triangles.is_empty() {
        return Vec::new();
    }
    // parry works in f32: metres about the bounding box's centre keep the precision.
    let (lo, hi) = bounds(&positions);
    let centre = 0.5 * (lo + hi);
    let points: Vec<PVector> = positions
        .iter()
        .map(|p| {
            let q = (*p - centre) / 1000.0;
            PVector::new(q.x as f32, q.y as f32, q.z as f32)
        })
        .collect();
    let decomposition = VHACD::decompose(&parameters(), &points, &triangles, false);
    let owner = triangle_parts(&decomposition, &points, &triangles);
    let mut parts: Vec<Vec<u32>> = vec![Vec::new(); decomposition.voxel_parts().len()];
    for (t, k) in triangles.iter().zip(owner) {
        parts[k].extend_from_slice(t);
    }
    let mut surface: Vec<Vec<DVec3>> = Vec::new();
    let parts: Vec<Vec<DVec3>> = parts
        .into_iter()
        .filter_map(|triangle_ids| {
            let mut ids = triangle_ids.clone();
            ids.sort_unstable();
            ids.dedup();
            // Coincident vertices (creases, seams) once: parry's quickhull drops extreme points
            // when some are repeated.
            let mut pts: Vec<DVec3> = ids.iter().map(|&i| positions[i as usize]).collect();
            pts.sort_by(|a, b| a.to_array().partial_cmp(&b.to_array()).unwrap());
            pts.dedup();
            if pts.len() < 4 {
                return None;
            }
            let own: Vec<[u32; 3]> = triangle_ids.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
            surface.push(surface_samples(&positions, &own, SAMPLE_SPACING_MM));
            Some(pts)
        })
        .collect();
    grow_parts(&parts, &surface, GROWTH_REACH_MM, GROWTH_TOLERANCE_MM)
}

/// The part each triangle belongs to: the part whose voxel holds the triangle's centroid, else one of
/// its vertices, else the part with the voxel nearest the centroid. Each part is then the hull of
/// the whole triangles it owns, so that the parts cover the surface (VHACD's own "exact" hulls clip
/// triangles to voxels and leave parts of a curved surface millimetres outside every hull).
fn triangle_parts(d: &VHACD, points: &[PVector], triangles: &[[u32; 3]]) -> Vec<usize> {
    let sets = d.voxel_parts();
    let (origin, scale) = match sets.first() {
        Some(s) => (s.origin, s.scale),
        None => return vec![0; triangles.len()],
    };
    // Voxel `c` is the cube of side `scale` centred on `origin + c * scale`.
    let key = |p: PVector| {
        let c = ((p - origin) / scale).round();
        [c.x as i32, c.y as i32, c.z as i32]
    };
    let mut cells: HashMap<[i32; 3], usize> = HashMap::new();
    debug_assert!(sets.iter().all(|s| s.origin == origin && s.scale == scale));
    let mut centres: Vec<(PVector, usize)> = Vec::new();
    for (k, set) in sets.iter().enumerate() {
        for v in set.voxels() {
            let c = set.get_voxel_point(v);
            cells.entry(key(c)).or_insert(k);
            centres.push((c, k));
        }
    }
    triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| points[i as usize]);
            let centroid = (a + b + c) / 3.0;
            [centroid, a, b, c]
                .iter()
                .find_map(|p| cells.get(&key(*p)).copied())
                .unwrap_or_else(|| {
                    centres
                        .iter()
                        .min_by(|x, y| {
                            (x.0 - centroid)
                                .length_squared()
                                .total_cmp(&(y.0 - centroid).length_squared())
                        })
                        .map_or(0, |x| x.1)
                })
        })
        .collect()
}

/// The convex hull of `points` (mm) as the physics engine builds it (parry's quickhull, in metres):
/// its vertices (mm) and triangles. `None` when the points span no volume.
pub(crate) fn hull_mesh(points: &[DVec3]) -> Option<(Vec<DVec3>, Vec<[u32; 3]>)> {
    let pts: Vec<PVector> = points
        .iter()
        .map(|p| PVector::new((p.x / 1e3) as f32, (p.y / 1e3) as f32, (p.z / 1e3) as f32))
        .collect();
    let (vertices, faces) = rapier3d::parry::transformation::try_convex_hull(&pts).ok()?;
    let v = vertices
        .iter()
        .map(|p| DVec3::new(p.x as f64, p.y as f64, p.z as f64) * 1e3)
        .collect();
    Some((v, faces))
}

/// The smallest and largest coordinates of `points` (mm).
pub(crate) fn bounds(points: &[DVec3]) -> (DVec3, DVec3) {
    points.iter().fold(
        (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    )
}

/// The face planes of the convex hull of `points` (mm) as the physics engine builds it (parry's
/// quickhull, in metres): outward unit normal `n` and offset `d`, `n . x <= d` inside. Empty when the points
/// span no volume.
pub(crate) fn hull_planes(points: &[DVec3]) -> Vec<(DVec3, f64)> {
    let Some((v, faces)) = hull_mesh(points) else {
        return Vec::new();
    };
    let centre = v.iter().copied().sum::<DVec3>() / v.len().max(1) as f64;
    faces
        .iter()
        .filter_map(|f| {
            let [a, b, c] = f.map(|i| v[i as usize]);
            let n = (b - a).cross(c - a).try_normalize()?;
            let n = if n.dot(centre - a) > 0.0 { -n } else { n };
            Some((n, n.dot(a)))
        })
        .collect()
}

/// `points` moved by a deterministic jitter of at most `amplitude` mm per axis (a SplitMix stream
/// from `seed`).
fn jittered(points: &[DVec3], amplitude: f64, seed: u64) -> Vec<DVec3> {
    let mut state = seed;
    let mut next = || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * amplitude
    };
    points
        .iter()
        .map(|p| *p + DVec3::new(next(), next(), next()))
        .collect()
}

/// Points whose quickhull holds them all: parry's quickhull drops extreme points of inputs with many
/// coplanar or repeated points (a lathed bowl's floor, a torus part: millimetres outside the hull),
/// so the points are jittered by 0.01 mm (a new draw, and 0.01 mm more every second retry) until none lies outside the hull by
/// more than twice the jitter. The jitter is far below the meshes' precision and the same on every run.
const JITTER_ATTEMPTS: u64 = 8;

/// How far a part's convex hull may be cut back (mm) when its points are reduced to its corners
/// ([`crate::scene::hull::hull_corners`]): a quarter of the contacts' allowed overlap.
pub const HULL_TOLERANCE_MM: f64 = 0.05;

/// The corners of the hull of `points` to [`HULL_TOLERANCE_MM`] (all of them where they span no volume).
fn corners(points: &[DVec3]) -> Vec<DVec3> {
    crate::scene::hull::hull_corners(points, HULL_TOLERANCE_MM).unwrap_or_else(|| points.to_vec())
}

fn hull_safe(points: &[DVec3]) -> Vec<DVec3> {
    let mut last = points.to_vec();
    for attempt in 0..JITTER_ATTEMPTS {
        let amplitude = 0.01 * (1 + attempt / 2) as f64;
        let p = jittered(points, amplitude, attempt);
        let planes = hull_planes(&p);
        if !planes.is_empty() && p.iter().all(|q| outside(&planes, *q) <= 2.0 * amplitude) {
            return p;
        }
        last = p;
    }
    last
}

/// How far `p` lies outside the hull of `planes` (mm; <= 0 inside).
pub(crate) fn outside(planes: &[(DVec3, f64)], p: DVec3) -> f64 {
    planes
        .iter()
        .map(|(n, d)| n.dot(p) - d)
        .fold(f64::MIN, f64::max)
}

/// Whether `p` lies within `tol` outside the hull of `planes`: `outside(planes, p) <= tol`, decided at
/// the first plane that `p` lies farther than `tol` beyond.
pub(crate) fn within(planes: &[(DVec3, f64)], p: DVec3, tol: f64) -> bool {
    !planes.iter().any(|(n, d)| n.dot(p) - d > tol)
}

/// Vertex clustering: vertices are merged per cell of a cubic grid whose cell is the smallest (found by
/// bisection on the bounding box's size) that leaves at most `max_vertices` clusters; each cluster sits
/// at its vertices' mean, triangles that collapse are dropped. A mesh already small enough comes back
/// unchanged.
pub fn decimate(
    positions: &[DVec3],
    triangles: &[[u32; 3]],
    max_vertices: usize,
) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    if positions.len() <= max_vertices || positions.is_empty() {
        return (positions.to_vec(), triangles.to_vec());
    }
    let (lo, hi) = bounds(positions);
    let size = (hi - lo).max_element().max(1e-9);
    // A cell of the whole box leaves one cluster; find the smallest cell (to 1/64 of the range) that
    // leaves at most `max_vertices`.
    let (mut small, mut big) = (0.0f64, size);
    for _ in 0..24 {
        let mid = 0.5 * (small + big);
        if count_clusters(positions, lo, mid) <= max_vertices {
            big = mid;
        } else {
            small = mid;
        }
    }
    cluster(positions, triangles, lo, big)
}

fn cell_of(p: DVec3, lo: DVec3, cell: f64) -> [i64; 3] {
    let c = ((p - lo) / cell).floor();
    [c.x as i64, c.y as i64, c.z as i64]
}

fn count_clusters(positions: &[DVec3], lo: DVec3, cell: f64) -> usize {
    let mut cells: Vec<[i64; 3]> = positions.iter().map(|p| cell_of(*p, lo, cell)).collect();
    cells.sort_unstable();
    cells.dedup();
    cells.len()
}

fn cluster(
    positions: &[DVec3],
    triangles: &[[u32; 3]],
    lo: DVec3,
    cell: f64,
) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let mut index: HashMap<[i64; 3], u32> = HashMap::new();
    let mut sums: Vec<(DVec3, f64)> = Vec::new();
    let remap: Vec<u32> = positions
        .iter()
        .map(|p| {
            let k = *index.entry(cell_of(*p, lo, cell)).or_insert_with(|| {
                sums.push((DVec3::ZERO, 0.0));
                (sums.len() - 1) as u32
            });
            sums[k as usize].0 += *p;
            sums[k as usize].1 += 1.0;
            k
        })
        .collect();
    let points = sums.into_iter().map(|(s, n)| s / n).collect();
    let mut tris: Vec<[u32; 3]> = triangles
        .iter()
        .map(|t| t.map(|i| remap[i as usize]))
        .filter(|[a, b, c]| a != b && b != c && a != c)
        .collect();
    // Two triangles that collapsed onto the same three clusters are one.
    let key = |t: &[u32; 3]| {
        let mut k = *t;
        k.sort_unstable();
        k
    };
    tris.sort_by_key(key);
    tris.dedup_by_key(|t| key(t));
    (points, tris)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::Builtin;

    /// `within` decides `outside(planes, p) <= tol` (without looking at every plane) on points in,
    /// near and far from a rock's hull, at tolerances either side of their distances.
    #[test]
    fn within_is_outside_under_the_tolerance() {
        let rock = Builtin::Rock.mesh();
        let planes = hull_planes(&rock.positions);
        assert!(!planes.is_empty());
        let mut rng = crate::scene::rng::SceneRng::new(7, 0);
        let (mut inside, mut out) = (0, 0);
        for _ in 0..2000 {
            let p = DVec3::new(
                rng.range([-80.0, 80.0]),
                rng.range([-80.0, 80.0]),
                rng.range([-80.0, 80.0]),
            );
            let d = outside(&planes, p);
            for tol in [0.0, 0.5, d, d - 1e-9, d + 1e-9, 20.0] {
                assert_eq!(within(&planes, p, tol), d <= tol, "{p} {d} {tol}");
            }
            if d <= 0.0 {
                inside += 1
            } else {
                out += 1
            }
        }
        assert!(inside > 50 && out > 50, "{inside} {out}");
    }

    #[test]
    fn decimation_keeps_small_meshes_and_bounds_large_ones_near_the_surface() {
        let mug = Builtin::Mug.mesh();
        let (p, t) = decimate(&mug.positions, &mug.triangles, usize::MAX);
        assert_eq!((p, t), (mug.positions.clone(), mug.triangles.clone()));
        let n = mug.positions.len();
        let max = n / 4;
        let (p, t) = decimate(&mug.positions, &mug.triangles, max);
        assert!(p.len() <= max && p.len() > max / 4, "{} of {n}", p.len());
        assert!(!t.is_empty());
        for tri in &t {
            assert!(tri.iter().all(|&i| (i as usize) < p.len()));
        }
        // Every decimated vertex is near an original one: within a cell's diagonal of the mesh.
        let (lo, hi) = mug.bbox();
        let bound = (hi - lo).max_element() * 0.2;
        for q in &p {
            let d = mug
                .positions
                .iter()
                .map(|o| (*o - *q).length())
                .fold(f64::MAX, f64::min);
            assert!(d < bound, "{d}");
        }
    }

    #[test]
    fn a_brick_decomposes_into_parts_that_fill_its_box_and_a_hull_is_one_part() {
        let brick = Arc::new(Builtin::Brick.mesh());
        let bvh = Arc::new(MeshBvh::new(&brick.positions, &brick.triangles));
        let hull = ColliderShape::new(&brick, &bvh, ColliderKind::Hull);
        assert_eq!(hull.parts.len(), 1);
        // The hull's points are the box's 8 corners (to the jitter), not its 726 vertices.
        assert_eq!(hull.parts[0].len(), 8);
        let half = DVec3::new(40.0, 25.0, 15.0);
        for p in &hull.parts[0] {
            assert!((p.abs() - half).abs().max_element() <= 0.04, "{p}");
        }
        let parts = ColliderShape::new(&brick, &bvh, ColliderKind::Decomposition).parts;
        assert!(!parts.is_empty());
        // Each part's hull (as the physics engine builds it) holds the part's points.
        for p in parts.iter().chain(&hull.parts) {
            let planes = hull_planes(p);
            assert!(p.iter().all(|q| outside(&planes, *q) <= 0.1));
        }
        // Every part's points lie on or in the brick, and together they reach its corners (the
        // decomposition covers the brick).
        let mut lo = DVec3::splat(f64::MAX);
        let mut hi = DVec3::splat(f64::MIN);
        for p in parts.iter().flatten() {
            assert!((p.abs() - half).max_element() < 0.05, "{p}");
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        assert!((hi - half).abs().max_element() < 0.05 && (lo + half).abs().max_element() < 0.05);
    }

    /// Every vertex of a torus and a bowl lies in (or on) some part of its decomposition, and the
    /// parts follow the hole and the cavity: the torus's centre and the bowl's inside above its floor
    /// lie in no part.
    #[test]
    fn decompositions_cover_the_surface_and_leave_holes_and_cavities_open() {
        use crate::objects::builtin::{bowl, torus};
        for (mesh, empty) in [
            (torus(40.0, 12.0, 32, 16), DVec3::ZERO),
            (bowl(60.0, 40.0, 4.0), DVec3::new(0.0, 0.0, 25.0)),
        ] {
            let bvh = Arc::new(MeshBvh::new(&mesh.positions, &mesh.triangles));
            let parts =
                ColliderShape::new(&Arc::new(mesh.clone()), &bvh, ColliderKind::Decomposition)
                    .parts;
            assert!(parts.len() > 1);
            let hulls: Vec<_> = parts.iter().map(|p| hull_planes(p)).collect();
            let outside = |v: DVec3| hulls.iter().map(|h| outside(h, v)).fold(f64::MAX, f64::min);
            for v in &mesh.positions {
                assert!(outside(*v) < 0.05, "{v} outside by {}", outside(*v));
            }
            assert!(outside(empty) > 5.0, "{empty}: {}", outside(empty));
        }
    }
}
