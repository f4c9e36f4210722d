//! How deep two posed closed meshes interpenetrate, measured on the meshes themselves (not on any
//! collider): the largest distance from a vertex of either mesh that lies inside the other to the
//! other's surface. Only a closed mesh ([`is_closed`]) has an inside to lie in, so only pairs of
//! closed meshes are measured: the objects' [`PlacementGeometry::solid`] meshes, whose holes are
//! capped ([`crate::objects::hole_caps`]), so that only a mesh whose holes cannot be is left out. The drop checks every pile with it after the objects come to rest
//! ([`crate::scene::physics::drop_placement`]: a pile holding a pair deeper than
//! [`MAX_DROP_DEPTH_MM`] is dropped again), so the bound the issue sets on interpenetration holds on
//! every scene kept, not only on most.
//!
//! A vertex is inside when rays along two of three skew directions cross the surface an odd number
//! of times (parity, so that meshes of overlapping closed shells count right); its depth is then the distance to the nearest surface point, looked for within the nearer
//! of the rays' first crossings (which bounds it from above).
//! Vertices are tried only where both objects' world boxes overlap and inside the other mesh's box,
//! and a vertex whose crossing is nearer than the deepest found so far is not measured further.

use crate::geometry::triangle_distance::closest_point_on_triangle;
use crate::geometry::Pose;
use crate::objects::Mesh;
use crate::raytrace::MeshBvh;
use crate::scene::placement::PlacementGeometry;
use glam::DVec3;

/// The largest interpenetration (mm) of two meshes a dropped pile may keep: the bound.
pub const MAX_DROP_DEPTH_MM: f64 = 1.0;

/// Three skew directions (unit length) that no axis-aligned or diagonal face of a generated mesh
/// lies along: a vertex is inside where two agree that an odd number of faces lie ahead.
const SKEW: [DVec3; 3] = [
    DVec3::new(
        0.129_876_675_709_315_6,
        0.209_800_783_838_125_2,
        0.969_079_811_061_816_4,
    ),
    DVec3::new(
        -0.709_645_266_028_318_9,
        0.369_815_138_634_476_1,
        -0.599_700_224_812_663_9,
    ),
    DVec3::new(
        0.584_705_643_320_346,
        -0.806_490_542_510_822_2,
        0.087_705_846_498_051_9,
    ),
];

/// The point of `mesh`'s surface nearest `p` (model frame, mm) and its distance, if within `radius`
/// (a BVH box query, then Ericson's closest point on each triangle met).
pub fn nearest_surface_point(
    mesh: &Mesh,
    bvh: &MeshBvh,
    p: DVec3,
    radius: f64,
) -> Option<(f64, DVec3)> {
    let r = DVec3::splat(radius);
    let mut best: Option<(f64, DVec3)> = None;
    bvh.triangles_in_box(p - r, p + r, |tri| {
        let [a, b, c] = mesh.triangles[tri as usize].map(|i| mesh.positions[i as usize]);
        let q = closest_point_on_triangle(p, a, b, c);
        let d = (q - p).length();
        if d <= radius && best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, q));
        }
    });
    best
}

/// Whether `q` lies inside the closed mesh of `bvh`: two of three skew rays from it cross the
/// surface an odd number of times.
pub(crate) fn inside(bvh: &MeshBvh, q: DVec3) -> bool {
    inside_and_crossing(bvh, q).0
}

/// [`inside`], and the distance from `q` to the first crossing of its second skew ray (`SKEW[1]`),
/// which bounds how deep `q` lies.
fn inside_and_crossing(bvh: &MeshBvh, q: DVec3) -> (bool, Option<f64>) {
    let odd0 = odd_crossings(bvh, q, SKEW[0]).0;
    let (odd1, t1) = odd_crossings(bvh, q, SKEW[1]);
    let inside = if odd0 == odd1 {
        odd0
    } else {
        odd_crossings(bvh, q, SKEW[2]).0
    };
    (inside, t1)
}

/// Whether an odd number of `mesh`'s triangles cross the ray from `p` along `dir` (the parity test,
/// right for meshes made of several overlapping closed shells, where the first crossing's facing
/// is not), and the distance to the first crossing.
fn odd_crossings(bvh: &MeshBvh, p: DVec3, dir: DVec3) -> (bool, Option<f64>) {
    let (mut t, mut n, mut first) = (0.0, 0u32, None);
    while let Some((hit, _)) = bvh.closest(p, dir, t) {
        first.get_or_insert(hit);
        n += 1;
        t = hit;
    }
    (n % 2 == 1, first)
}

/// Whether every edge of `mesh` (its corners matched by position to 1e-4 mm, so that vertices
/// split at seams count as one) is shared by exactly two triangles: a closed surface, whose inside
/// the parity of a ray's crossings tells. A scanned model with holes (Linemod's obj_000014 has 198
/// open edges) is not: rays through a hole miscount, and a vertex next to it can look 12 mm deep;
/// the drop measures it with its holes capped ([`PlacementGeometry::solid`]).
pub fn is_closed(mesh: &Mesh) -> bool {
    let key = |i: u32| crate::objects::mesh::position_key(mesh.positions[i as usize]);
    let mut edges: std::collections::HashMap<([i64; 3], [i64; 3]), u32> =
        std::collections::HashMap::with_capacity(mesh.triangles.len() * 3 / 2);
    for t in &mesh.triangles {
        let k = t.map(key);
        // A triangle with two corners in one place (a lathe's pole) has no area and no edges.
        if k[0] == k[1] || k[1] == k[2] || k[2] == k[0] {
            continue;
        }
        for (a, b) in [(k[0], k[1]), (k[1], k[2]), (k[2], k[0])] {
            *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    !edges.is_empty() && edges.values().all(|&n| n == 2)
}

/// One object of a pile: its geometry and model-to-world pose, with its vertices in the world and
/// their bounding box (computed once per pile).
pub struct PosedMesh<'a> {
    geometry: &'a PlacementGeometry,
    pose: Pose,
    world: Vec<DVec3>,
    lo: DVec3,
    hi: DVec3,
    /// The mesh's own bounding box (model frame).
    model_lo: DVec3,
    model_hi: DVec3,
}

impl<'a> PosedMesh<'a> {
    pub fn new(geometry: &'a PlacementGeometry, pose: Pose) -> PosedMesh<'a> {
        let world: Vec<DVec3> = geometry
            .solid()
            .mesh
            .positions
            .iter()
            .map(|v| pose.apply(*v))
            .collect();
        let (lo, hi) = crate::objects::mesh::bbox_of(&world);
        let (model_lo, model_hi) = geometry.solid().mesh.bbox();
        PosedMesh {
            geometry,
            pose,
            world,
            lo,
            hi,
            model_lo,
            model_hi,
        }
    }
}

/// The deepest vertex of `x` inside `y` (mm; 0 where none is, or where `y` is not closed).
fn deepest_vertex_in(x: &PosedMesh, y: &PosedMesh) -> f64 {
    let (lo, hi) = (x.lo.max(y.lo), x.hi.min(y.hi));
    if !lo.cmple(hi).all() || !y.geometry.is_closed() {
        return 0.0;
    }
    let to_y = y.pose.inverse();
    let solid = y.geometry.solid();
    let (mesh, bvh) = (&*solid.mesh, &*solid.bvh);
    let mut deepest = 0f64;
    for w in &x.world {
        if !(w.cmpge(lo).all() && w.cmple(hi).all()) {
            continue;
        }
        let q = to_y.apply(*w);
        if !(q.cmpge(y.model_lo).all() && q.cmple(y.model_hi).all()) {
            continue;
        }
        // The surface point where a ray first crosses bounds the depth from above, so a vertex
        // whose first crossing is no farther than the deepest found is not tested further.
        let Some((t0, _)) = bvh.closest(q, SKEW[0], 0.0) else {
            continue;
        };
        if t0 <= deepest {
            continue;
        }
        let (inside, t1) = inside_and_crossing(bvh, q);
        if !inside {
            continue;
        }
        let bound = t1.map_or(t0, |t1| t0.min(t1));
        if bound <= deepest {
            continue;
        }
        let depth = nearest_surface_point(mesh, bvh, q, bound).map_or(bound, |(d, _)| d);
        deepest = deepest.max(depth);
    }
    deepest
}

/// How deep two posed closed meshes interpenetrate (mm): the deepest vertex of either inside the
/// other, its distance to the other's surface, both with their holes capped; 0 where they do not,
/// or where either mesh has holes that cannot be capped (its inside is not defined).
pub fn interpenetration(a: &PosedMesh, b: &PosedMesh) -> f64 {
    if !(a.geometry.is_closed() && b.geometry.is_closed()) {
        return 0.0;
    }
    let (ca, cb) = (
        a.pose.apply(a.geometry.centre),
        b.pose.apply(b.geometry.centre),
    );
    if (ca - cb).length() > a.geometry.radius + b.geometry.radius {
        return 0.0;
    }
    deepest_vertex_in(a, b).max(deepest_vertex_in(b, a))
}

/// The deepest interpenetration (mm) of any two objects of a pile, and the pair (indices into
/// `objects`); `None` for a pile with no interpenetrating pair.
pub fn deepest_pair(objects: &[PosedMesh]) -> Option<(f64, usize, usize)> {
    let mut worst: Option<(f64, usize, usize)> = None;
    for i in 0..objects.len() {
        for j in i + 1..objects.len() {
            let d = interpenetration(&objects[i], &objects[j]);
            if d > 0.0 && worst.is_none_or(|(w, _, _)| d > w) {
                worst = Some((d, i, j));
            }
        }
    }
    worst
}

/// The exact distance from `q` to the mesh, by every triangle (the tests' reference for
/// [`nearest_surface_point`] and for depths measured on the meshes).
#[cfg(test)]
pub(crate) fn brute_distance(mesh: &Mesh, q: DVec3) -> f64 {
    mesh.triangles.iter().fold(f64::INFINITY, |m, t| {
        let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
        m.min((closest_point_on_triangle(q, a, b, c) - q).length())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::Builtin;
    use glam::DMat3;

    fn geometry(b: Builtin) -> PlacementGeometry {
        PlacementGeometry::new(std::sync::Arc::new(b.mesh()))
    }

    /// Whether `q` is inside the closed mesh: an odd number of crossings along three skew rays, by
    /// every triangle (no BVH).
    fn brute_inside(mesh: &Mesh, q: DVec3) -> bool {
        let dirs = [
            DVec3::new(0.3, 0.5, 0.81),
            DVec3::new(-0.6, 0.7, -0.38),
            DVec3::new(0.9, -0.1, 0.42),
        ];
        let odd = dirs.iter().filter(|d| {
            let d = d.normalize();
            let n = mesh
                .triangles
                .iter()
                .filter(|t| {
                    let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
                    crate::raytrace::triangle::intersect_triangle(q, d, a, b, c, 0.0, f64::INFINITY)
                        .is_some()
                })
                .count();
            n % 2 == 1
        });
        odd.count() >= 2
    }

    /// The deepest vertex of either mesh inside the other, by brute force over every vertex and
    /// triangle.
    fn brute_depth(a: &PlacementGeometry, pa: &Pose, b: &PlacementGeometry, pb: &Pose) -> f64 {
        let one = |x: &PlacementGeometry, px: &Pose, y: &PlacementGeometry, py: &Pose| {
            let rel = py.inverse().compose(px);
            x.mesh
                .positions
                .iter()
                .map(|v| rel.apply(*v))
                .filter(|q| brute_inside(&y.mesh, *q))
                .map(|q| brute_distance(&y.mesh, q))
                .fold(0.0, f64::max)
        };
        one(a, pa, b, pb).max(one(b, pb, a, pa))
    }

    #[test]
    fn the_skew_directions_are_unit_vectors() {
        for d in SKEW {
            assert!((d.length() - 1.0).abs() < 1e-15, "{d}");
        }
    }

    #[test]
    fn the_depth_of_two_meshes_is_the_brute_force_one() {
        let kinds = [Builtin::Brick, Builtin::Spool, Builtin::Can, Builtin::Rock];
        let mut rng = crate::scene::rng::SceneRng::new(7, 0);
        let mut compared = 0;
        let mut overlapping = 0;
        for k in 0..24 {
            let a = geometry(kinds[k % 4]);
            let b = geometry(kinds[(k / 4) % 4]);
            let rot = |rng: &mut crate::scene::rng::SceneRng| {
                crate::geometry::so3::rotation_from_uniforms(
                    rng.uniform(),
                    rng.uniform(),
                    rng.uniform(),
                )
            };
            let pa = Pose::new(rot(&mut rng), DVec3::ZERO);
            // b's centre at a distance that makes some pairs overlap by millimetres, others not.
            let dir = DVec3::new(rng.range([-1.0, 1.0]), rng.range([-1.0, 1.0]), 0.3).normalize();
            let reach = a.radius + b.radius;
            let rb = rot(&mut rng);
            let centre = dir * reach * rng.range([0.35, 0.8]);
            let pb = Pose::new(rb, centre - rb * b.centre + pa.r * a.centre);
            let want = brute_depth(&a, &pa, &b, &pb);
            let got = interpenetration(&PosedMesh::new(&a, pa), &PosedMesh::new(&b, pb));
            assert!(
                (got - want).abs() <= 1e-9,
                "pair {k}: {got} mm against brute force {want} mm"
            );
            compared += 1;
            overlapping += (want > 0.5) as usize;
        }
        assert_eq!(compared, 24);
        assert!(overlapping >= 8, "only {overlapping} pairs overlap");
    }

    #[test]
    fn a_mesh_is_closed_when_every_edge_has_two_triangles() {
        let brick = Builtin::Brick.mesh();
        assert!(is_closed(&brick));
        // A lathe's fans at its axis have triangles with two corners in one place.
        assert!(is_closed(&crate::objects::builtin::bowl(60.0, 40.0, 4.0)));
        // Every triangle its own three vertices: the same surface, closed by position.
        let mut split = brick.clone();
        split.positions = brick
            .triangles
            .iter()
            .flat_map(|t| t.map(|i| brick.positions[i as usize]))
            .collect();
        split.triangles = (0..brick.triangles.len() as u32)
            .map(|k| [3 * k, 3 * k + 1, 3 * k + 2])
            .collect();
        assert!(is_closed(&split));
        let mut holed = brick.clone();
        holed.triangles.pop();
        assert!(!is_closed(&holed));
        // A mesh with a hole is measured with the hole capped: the same depth as the closed brick's.
        // (Shifted 3 mm across its x faces, one brick's vertices inside the other lie up to 3 mm
        // from its faces.)
        let g = geometry(Builtin::Brick);
        let h = PlacementGeometry::new(std::sync::Arc::new(holed.clone()));
        let a = PosedMesh::new(&g, Pose::IDENTITY);
        let shifted = Pose::new(DMat3::IDENTITY, DVec3::new(3.0, 2.0, 1.5));
        let depth = deepest_vertex_in(&a, &PosedMesh::new(&g, shifted));
        assert!(depth > 1.0, "{depth}");
        assert!(h.is_closed() && h.solid().holes_capped == 1);
        assert_eq!(deepest_vertex_in(&a, &PosedMesh::new(&h, shifted)), depth);
        // One whose hole cannot be capped gets no depth: its inside is not defined. (A triangle
        // twice: three triangles on each of its edges.)
        let mut fin = holed;
        fin.triangles.push(fin.triangles[0]);
        let f = PlacementGeometry::new(std::sync::Arc::new(fin));
        assert!(!f.is_closed() && f.solid().not_capped.is_some());
        assert_eq!(deepest_vertex_in(&a, &PosedMesh::new(&f, shifted)), 0.0);
        assert_eq!(interpenetration(&PosedMesh::new(&f, shifted), &a), 0.0);
    }

    #[test]
    fn a_box_pushed_into_another_is_as_deep_as_pushed() {
        let g = geometry(Builtin::Brick);
        let (lo, hi) = g.mesh.bbox();
        let width = hi.x - lo.x;
        let at = |x: f64| Pose::new(DMat3::IDENTITY, DVec3::new(x, 0.0, 0.0));
        for push in [0.0, 0.4, 1.3, 3.0] {
            let a = PosedMesh::new(&g, at(0.0));
            let b = PosedMesh::new(&g, at(width - push));
            let d = interpenetration(&a, &b);
            // The corners of one box inside the other lie `push` from its face (nearest face: the
            // pushed one while the push is under half the box's other sides).
            assert!((d - push).abs() < 1e-9, "pushed {push} mm: measured {d} mm");
        }
        let apart = [
            PosedMesh::new(&g, at(0.0)),
            PosedMesh::new(&g, at(width + 0.5)),
        ];
        assert_eq!(deepest_pair(&apart), None);
        let pile = [
            PosedMesh::new(&g, at(0.0)),
            PosedMesh::new(&g, at(width + 5.0)),
            PosedMesh::new(&g, at(2.0 * width + 3.0)),
        ];
        let (d, i, j) = deepest_pair(&pile).unwrap();
        assert!((d - 2.0).abs() < 1e-9 && (i, j) == (1, 2), "{d} {i} {j}");
    }
}
