//! The drop's contacts measured on the meshes: where two decomposed objects touch, parry finds the
//! contact on their convex parts (which says where, and in which direction, the two meet), and
//! [`SurfaceDispatcher`] then measures each contact's distance on the meshes themselves, along the
//! contact's normal, and adds contacts at the mesh vertices of either object that lie inside the
//! other, before rapier's solver sees them.
//!
//! A part's hull stands off the mesh where the mesh curves (the chord of a bowl's wall stands up to
//! 5 mm into its cavity), so an object resting on parts rests on those chords, floating above the
//! mesh; where a part leaves a corner of the surface uncovered another object's part can push into
//! the mesh by as much. The distance the solver keeps at zero is the meshes' own (docs/job-spec.md,
//! "Contacts measured on the meshes").
//!
//! The mesh rides in the collider's shape ([`SurfaceCompound`]: the parts' compound with the mesh
//! and its BVH), so rapier's contact recycling keeps the measured distances between full contact
//! updates, as it keeps the parts' (a physics hook would turn recycling off for every pair it sees).

use crate::geometry::Pose;
use crate::objects::mesh::{bbox_of, position_key};
use crate::objects::Mesh;
use crate::raytrace::MeshBvh;
use crate::scene::collider::{within, HULL_TOLERANCE_MM};
use crate::scene::contact_hull::ContactHull;
use crate::scene::physics::{from_rapier_pose, to_rapier_pose};
use glam::DVec3;
use rapier3d::geometry::{ContactData, ContactManifoldData};
use rapier3d::parry::bounding_volume::{Aabb, BoundingVolume};
use rapier3d::parry::math::{Pose as PPose, Real, Vector};
use rapier3d::parry::query::details::NormalConstraints;
use rapier3d::parry::query::TrackedContact;
use rapier3d::parry::query::{
    ClosestPoints, Contact, ContactManifold, ContactManifoldsWorkspace, DefaultQueryDispatcher,
    NonlinearRigidMotion, PersistentQueryDispatcher, QueryDispatcher, ShapeCastHit,
    ShapeCastOptions, ShapeDistance, ShapeIntersection, Unsupported,
};
use rapier3d::parry::shape::PackedFeatureId;
use rapier3d::parry::shape::{CompositeShape, Compound, Shape};
use std::sync::Arc;

/// How far (mm) either way along a contact's normal the meshes' surfaces are looked for: past the
/// largest bulge of a part over its mesh (4.9 mm for a 120 mm bowl with 4 mm walls) and a contact's
/// depth. A contact whose surfaces lie farther keeps the parts' distance.
pub const SURFACE_WINDOW_MM: f64 = 6.0;

/// A mesh (model frame, mm) and its BVH.
pub struct Surface {
    mesh: Arc<Mesh>,
    bvh: Arc<MeshBvh>,
    grid: VertexGrid,
}

impl std::fmt::Debug for Surface {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Surface")
            .field("vertices", &self.mesh.positions.len())
            .field("triangles", &self.mesh.triangles.len())
            .finish()
    }
}

/// The side (mm) of the cells [`Surface::vertices_in`] looks vertices up by, for meshes up to 64
/// cells across (larger ones get larger cells).
const VERTEX_CELL_MM: f64 = 8.0;

/// A mesh's distinct vertices (coincident ones once) by cell of a regular grid over its bounding box:
/// cell `c`'s vertices are `order[start[c]..start[c + 1]]`, in index order.
struct VertexGrid {
    lo: DVec3,
    side: f64,
    dims: [usize; 3],
    start: Vec<u32>,
    order: Vec<u32>,
}

impl VertexGrid {
    fn new(positions: &[DVec3]) -> VertexGrid {
        let mut seen = std::collections::HashSet::new();
        let distinct: Vec<u32> = (0..positions.len() as u32)
            .filter(|&k| seen.insert(position_key(positions[k as usize])))
            .collect();
        let (lo, hi) = bbox_of(positions);
        let (lo, extent) = if distinct.is_empty() {
            (DVec3::ZERO, DVec3::ZERO)
        } else {
            (lo, hi - lo)
        };
        let side = VERTEX_CELL_MM.max(extent.max_element() / 64.0);
        let dims = [extent.x, extent.y, extent.z].map(|e| (e / side) as usize + 1);
        let mut grid = VertexGrid {
            lo,
            side,
            dims,
            start: Vec::new(),
            order: Vec::new(),
        };
        let cell_of: Vec<usize> = distinct
            .iter()
            .map(|&v| grid.index(grid.cell(positions[v as usize])))
            .collect();
        let mut count = vec![0u32; dims[0] * dims[1] * dims[2] + 1];
        for &c in &cell_of {
            count[c + 1] += 1;
        }
        for c in 1..count.len() {
            count[c] += count[c - 1];
        }
        let mut next = count.clone();
        let mut order = vec![0u32; distinct.len()];
        for (&v, &c) in distinct.iter().zip(&cell_of) {
            order[next[c] as usize] = v;
            next[c] += 1;
        }
        grid.start = count;
        grid.order = order;
        grid
    }

    /// The cell of `p`, clamped to the grid.
    fn cell(&self, p: DVec3) -> [usize; 3] {
        let c = ((p - self.lo) / self.side).floor();
        let clamp = |x: f64, n: usize| x.clamp(0.0, (n - 1) as f64) as usize;
        [
            clamp(c.x, self.dims[0]),
            clamp(c.y, self.dims[1]),
            clamp(c.z, self.dims[2]),
        ]
    }

    fn index(&self, [x, y, z]: [usize; 3]) -> usize {
        (z * self.dims[1] + y) * self.dims[0] + x
    }
}

impl Surface {
    /// The surface of `mesh`, whose BVH is `bvh`.
    pub fn new(mesh: Arc<Mesh>, bvh: Arc<MeshBvh>) -> Surface {
        let grid = VertexGrid::new(&mesh.positions);
        Surface { mesh, bvh, grid }
    }

    /// The vertices within the box `lo..hi` (model frame, mm), in a fixed order.
    fn vertices_in(&self, (lo, hi): (DVec3, DVec3)) -> impl Iterator<Item = (u32, DVec3)> + '_ {
        let g = &self.grid;
        let (a, b) = (g.cell(lo), g.cell(hi));
        let outside = !(lo.cmple(hi).all() && hi.cmpge(g.lo).all()) || g.order.is_empty();
        let (za, zb) = if outside { (1, 0) } else { (a[2], b[2]) };
        (za..=zb)
            .flat_map(move |z| (a[1]..=b[1]).map(move |y| (y, z)))
            .flat_map(move |(y, z)| {
                let (first, last) = (g.index([a[0], y, z]), g.index([b[0], y, z]));
                &g.order[g.start[first] as usize..g.start[last + 1] as usize]
            })
            .map(|&v| (v, self.mesh.positions[v as usize]))
            .filter(move |(_, p)| p.cmpge(lo).all() && p.cmple(hi).all())
    }

    /// The point of the surface nearest `p` (model frame, mm) and its distance, if within `radius`.
    fn nearest(&self, p: DVec3, radius: f64) -> Option<(f64, DVec3)> {
        crate::scene::mesh_depth::nearest_surface_point(&self.mesh, &self.bvh, p, radius)
    }

    /// How deep `p` (model frame, mm) lies inside the mesh along `dir`: the distance to the first
    /// crossing ahead where the line leaves the solid, within `window`; `None` where the first
    /// crossing enters it (`p` outside) or none lies within the window.
    fn depth_along(&self, p: DVec3, dir: DVec3, window: f64) -> Option<f64> {
        let (t, tri) = self.bvh.closest(p, dir, 0.0)?;
        let [a, b, c] = self.mesh.triangles[tri as usize].map(|i| self.mesh.positions[i as usize]);
        ((b - a).cross(c - a).dot(dir) > 0.0 && t <= window).then_some(t)
    }

    /// Where the line `p + s n` (model frame, mm; `n` of unit length) crosses the surface within
    /// `|s| <= window`: the crossing nearest `s = 0` at which the line leaves the solid (`leaving`:
    /// the triangle's outward normal along `n`), or enters it.
    pub fn crossing(&self, p: DVec3, n: DVec3, leaving: bool, window: f64) -> Option<f64> {
        let origin = p - n * window;
        let (mut t, mut best): (f64, Option<f64>) = (0.0, None);
        while let Some((hit, tri)) = self.bvh.closest(origin, n, t) {
            if hit > 2.0 * window {
                break;
            }
            let [a, b, c] =
                self.mesh.triangles[tri as usize].map(|i| self.mesh.positions[i as usize]);
            let outward = (b - a).cross(c - a).dot(n);
            if outward != 0.0 && (outward > 0.0) == leaving {
                let s = hit - window;
                if best.is_none_or(|b| s.abs() < b.abs()) {
                    best = Some(s);
                }
            }
            t = hit;
        }
        best
    }
}

/// The gap (mm; negative: interpenetration) between surface `a` and surface `b` posed by `pose12`
/// in `a`'s frame, along the line through `point` (`a`'s frame, mm) in the direction `normal` (from
/// `a` towards `b`, unit length): where the line enters `b` less where it leaves `a`. `None` where
/// either surface is not within `window` of `point` along the line.
pub fn surface_gap(
    a: &Surface,
    b: &Surface,
    pose12: &Pose,
    point: DVec3,
    normal: DVec3,
    window: f64,
) -> Option<f64> {
    let leave_a = a.crossing(point, normal, true, window)?;
    let rt = pose12.r.transpose();
    let (point_b, normal_b) = (rt * (point - pose12.t), rt * normal);
    let enter_b = b.crossing(point_b, normal_b, false, window)?;
    if enter_b < leave_a {
        // An overlap only if the stretch between the two crossings lies inside both meshes: from its
        // middle, the line first leaves a where it was found to leave a, and (backwards) first leaves
        // b where it enters b. Where the line crosses thin walls, the two crossings can belong to
        // walls that do not meet.
        let mid = 0.5 * (leave_a + enter_b);
        let ahead_a = a.depth_along(point + normal * mid, normal, window);
        let behind_b = b.depth_along(point_b + normal_b * mid, -normal_b, window);
        let same = |got: Option<f64>, want: f64| got.is_some_and(|t| (t - want).abs() <= 1e-6);
        if !(same(ahead_a, leave_a - mid) && same(behind_b, mid - enter_b)) {
            return None;
        }
    }
    Some(enter_b - leave_a)
}

/// A decomposition's convex parts (rapier's compound, metres) with the mesh its contacts are
/// measured on (module doc). Every query but [`SurfaceDispatcher`]'s contacts is the compound's.
#[derive(Clone)]
pub struct SurfaceCompound {
    parts: Compound,
    surface: Arc<Surface>,
    /// Each part's hull (empty for a part that is not a [`ContactHull`]).
    hulls: Arc<Vec<PartHull>>,
}

impl SurfaceCompound {
    pub fn new(parts: Compound, surface: Arc<Surface>) -> SurfaceCompound {
        let hulls = parts
            .shapes()
            .iter()
            .map(|(_, part)| {
                part.as_shape::<ContactHull>()
                    .map(PartHull::new)
                    .unwrap_or_default()
            })
            .collect();
        SurfaceCompound {
            parts,
            surface,
            hulls: Arc::new(hulls),
        }
    }
}

crate::scene::shape_delegation::delegate_ray_and_point_queries!(SurfaceCompound, parts);

impl Shape for SurfaceCompound {
    crate::scene::shape_delegation::delegate_shape_geometry!(parts);

    fn compute_aabb(&self, position: &rapier3d::parry::math::Pose) -> Aabb {
        self.parts.compute_aabb(position)
    }

    /// A scaled copy would no longer match its mesh.
    fn scale_dyn(&self, _scale: Vector, _num_subdivisions: u32) -> Option<Box<dyn Shape>> {
        None
    }

    fn as_composite_shape(&self) -> Option<&(dyn CompositeShape + Sync)> {
        self.parts.as_composite_shape()
    }
}

fn dvec(v: Vector) -> DVec3 {
    DVec3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// rapier's query dispatcher for the drop: parry's, except that the contacts between two
/// [`SurfaceCompound`]s get the meshes' distance along each contact's normal ([`surface_gap`]).
pub struct SurfaceDispatcher;

impl SurfaceDispatcher {
    /// Replaces each contact's distance in `manifolds` (between the parts of `a` and of `b`, posed
    /// by `pos12` in `a`'s frame, metres, and by `pose12`, the same in mm) by the meshes' where both
    /// surfaces lie within the window.
    fn measure_on_meshes(
        a: &SurfaceCompound,
        b: &SurfaceCompound,
        (pos12, pose12): (&PPose, &Pose),
        manifolds: &mut [ContactManifold<ContactManifoldData, ContactData>],
    ) {
        for m in manifolds {
            let sub = |p: Option<&PPose>| p.copied().unwrap_or(PPose::IDENTITY);
            let (sub1, sub2) = (sub(m.subshape_pos1()), sub(m.subshape_pos2()));
            let n = dvec(sub1.rotation * m.local_n1).normalize_or_zero();
            if n == DVec3::ZERO {
                continue;
            }
            for c in m.points.iter_mut() {
                let p1 = dvec(sub1.transform_point(c.local_p1));
                let p2 = dvec(pos12.transform_point(sub2.transform_point(c.local_p2)));
                let mid = (p1 + p2) * 500.0;
                if let Some(gap) =
                    surface_gap(&a.surface, &b.surface, pose12, mid, n, SURFACE_WINDOW_MM)
                {
                    c.dist = (gap / 1000.0) as Real;
                } else {
                    // Neither pushed apart by the parts' overlap (a part sunk into another's bulge
                    // where the meshes are apart) nor let through.
                    c.dist = c.dist.max(0.0);
                }
            }
        }
    }
}

/// Marks the feature ids of the contacts [`SurfaceDispatcher::vertex_contacts`] adds.
const VERTEX_CONTACT: u32 = 1 << 29;

/// The overlap of two boxes, if any.
fn overlap(a: &Aabb, b: &Aabb) -> Option<Aabb> {
    let (lo, hi) = (a.mins.max(b.mins), a.maxs.min(b.maxs));
    lo.cmple(hi).all().then(|| Aabb::new(lo, hi))
}

/// The overlap of two boxes (mm; empty where `lo > hi` somewhere).
fn clip((lo, hi): (DVec3, DVec3), (lo2, hi2): (DVec3, DVec3)) -> (DVec3, DVec3) {
    (lo.max(lo2), hi.min(hi2))
}

/// A part's hull (mm): its face planes (outward unit normal `n` and offset `d`: the hull is where
/// `n · p <= d` for every face) and its corners.
#[derive(Debug, Default)]
struct PartHull {
    planes: Vec<(DVec3, f64)>,
    corners: Vec<DVec3>,
}

impl PartHull {
    fn new(hull: &ContactHull) -> PartHull {
        let poly = hull.polyhedron();
        let corners: Vec<DVec3> = poly.points().iter().map(|p| dvec(*p) * 1000.0).collect();
        let planes = poly
            .faces()
            .iter()
            .map(|f| {
                let first = poly.vertices_adj_to_face()[f.first_vertex_or_edge as usize];
                let n = dvec(f.normal);
                (n, n.dot(corners[first as usize]))
            })
            .collect();
        PartHull { planes, corners }
    }

    /// Whether `p` (mm) lies inside the hull or within [`PART_REACH_MM`] of its face planes.
    fn contains(&self, p: DVec3) -> bool {
        within(&self.planes, p, PART_REACH_MM)
    }

    /// The box (mm) around the hull's corners moved by `pose`, widened by [`BOUNDS_SLACK_MM`]: no
    /// point the hull [`contains`](PartHull::contains), moved by `pose`, lies outside it.
    fn bounds_moved(&self, pose: &Pose) -> (DVec3, DVec3) {
        let (lo, hi) = self.corners.iter().map(|c| pose.apply(*c)).fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(l, h), p| (l.min(p), h.max(p)),
        );
        let slack = DVec3::splat(BOUNDS_SLACK_MM);
        (lo - slack, hi + slack)
    }
}

/// How far outside a part's hull (mm) a mesh vertex still counts as the part's: the hull is cut
/// back by up to [`HULL_TOLERANCE_MM`], so the mesh's own vertices (a bowl's rim) can lie that far
/// outside it, and outside the part's box (seed 87 of the contact sweep: a rim vertex 2.6 mm deep in
/// a torus, 0.008 mm outside its part's box, was never tried).
const PART_REACH_MM: f64 = HULL_TOLERANCE_MM;

/// Slack (mm) of [`PartHull::bounds_moved`]: [`PART_REACH_MM`], and 0.01 mm more for the face planes
/// of faces parry merged though not quite coplanar (a plane through one corner of such a face can
/// pass outside another corner).
const BOUNDS_SLACK_MM: f64 = PART_REACH_MM + 0.01;

/// [`BOUNDS_SLACK_MM`] in metres, by which the parts' boxes are loosened.
const REACH_M: Real = (BOUNDS_SLACK_MM / 1000.0) as Real;

/// At most this many vertex contacts per pair of objects (the deepest).
const VERTEX_CONTACTS_PER_PAIR: usize = 8;

fn fvec(v: DVec3) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

/// One manifold of a vertex contact (its own normal: the direction out of the mesh it lies in).
type Manifold = ContactManifold<ContactManifoldData, ContactData>;

/// Marks (in `user_data`) the manifolds [`SurfaceDispatcher::vertex_contacts`] adds; they follow
/// parry's manifolds and are taken off before parry's next update.
const VERTEX_MANIFOLD: u32 = 0x7665_7274;

/// A mesh vertex that may lie inside the other object: whose (`of_a`), its index, where it lies in
/// the other's frame (mm), the direction its inside test looks along there, and the part pair that
/// found it.
struct Candidate {
    of_a: bool,
    vertex: u32,
    at: DVec3,
    look: DVec3,
    parts: (u32, u32),
}

impl SurfaceDispatcher {
    /// The vertex contacts of one pair of objects: the mesh vertices of either that lie inside the
    /// other's mesh (looked for within the overlap of each pair of parts in contact, inside the
    /// other's part; a pair of parts whose manifold has no contact point is farther apart than the
    /// prediction distance and is not looked in), the [`VERTEX_CONTACTS_PER_PAIR`] deepest, each in a
    /// manifold of its own whose normal is the shortest way out of the other's mesh (to its nearest
    /// surface point) and whose depth is that distance. The parts' contact points say where their
    /// hulls meet, which need not be where the meshes cross (a bowl's rim in a torus's tube), and
    /// their normal need not point out of the mesh there (docs/job-spec.md, "Contacts measured on
    /// the meshes").
    fn vertex_contacts(
        a: &SurfaceCompound,
        b: &SurfaceCompound,
        pose12: &Pose,
        manifolds: &[Manifold],
    ) -> Vec<Manifold> {
        let rt = pose12.r.transpose();
        let pose21 = pose12.inverse();
        let (pos12, pos21) = (to_rapier_pose(pose12), to_rapier_pose(&pose21));
        let mut candidates: Vec<Candidate> = Vec::new();
        // Three in four of parry's manifolds between two objects are empty: pairs of parts whose
        // boxes overlap but which lie farther apart than the prediction distance. Looking in them
        // took half the vertices tried and found only vertices within hundredths of a millimetre
        // of the other's surface (docs/job-spec.md, "The drop's cost").
        for m in manifolds.iter().filter(|m| !m.points.is_empty()) {
            let n = dvec(m.local_n1).normalize_or_zero();
            if n == DVec3::ZERO {
                continue;
            }
            let (Some(ba), Some(bb)) = (
                a.parts.aabbs().get(m.subshape1 as usize),
                b.parts.aabbs().get(m.subshape2 as usize),
            ) else {
                continue;
            };
            let (Some(hull_a), Some(hull_b)) = (
                a.hulls
                    .get(m.subshape1 as usize)
                    .filter(|h| !h.planes.is_empty()),
                b.hulls
                    .get(m.subshape2 as usize)
                    .filter(|h| !h.planes.is_empty()),
            ) else {
                continue;
            };
            // Where the two parts' boxes (as far as the parts reach) overlap, in each frame.
            let (ba, bb) = (ba.loosened(REACH_M), bb.loosened(REACH_M));
            let Some(in_a) = overlap(&ba, &bb.transform_by(&pos12)) else {
                continue;
            };
            let Some(in_b) = overlap(&bb, &in_a.transform_by(&pos21)) else {
                continue;
            };
            let parts = (m.subshape1, m.subshape2);
            // `own`'s vertices within `within` (its frame) that lie in the other's part `hull` once
            // moved by `to_other`, to be looked out of along `look`.
            let mut gather = |of_a: bool,
                              own: &SurfaceCompound,
                              to_other: &Pose,
                              hull: &PartHull,
                              within: (DVec3, DVec3),
                              look: DVec3| {
                for (vertex, v) in own.surface.vertices_in(within) {
                    let at = to_other.apply(v);
                    if hull.contains(at) {
                        candidates.push(Candidate {
                            of_a,
                            vertex,
                            at,
                            look,
                            parts,
                        });
                    }
                }
            };
            // b's vertices inside a's part: they would leave a along +n. Only those within the box
            // around a's hull can be (tighter than the box around a's part box, once turned).
            let in_b_mm = clip(
                (dvec(in_b.mins) * 1000.0, dvec(in_b.maxs) * 1000.0),
                hull_a.bounds_moved(&pose21),
            );
            gather(false, b, pose12, hull_a, in_b_mm, n);
            // a's vertices inside b's part: they would leave b along -n.
            let in_a_mm = clip(
                (dvec(in_a.mins) * 1000.0, dvec(in_a.maxs) * 1000.0),
                hull_b.bounds_moved(pose12),
            );
            gather(true, a, &pose21, hull_b, in_a_mm, -(rt * n));
        }
        // Each vertex once (the first part pair that found it).
        candidates.sort_by_key(|c| (c.of_a, c.vertex));
        candidates.dedup_by_key(|c| (c.of_a, c.vertex));
        let mut found: Vec<(f64, Manifold)> = candidates
            .iter()
            .filter_map(|c| {
                let (inside, own) = if c.of_a { (b, a) } else { (a, b) };
                let ahead = inside.surface.depth_along(c.at, c.look, f64::INFINITY)?;
                let (depth, exit) = inside.surface.nearest(c.at, ahead.min(SURFACE_WINDOW_MM))?;
                if depth <= 0.0 {
                    return None;
                }
                let out = (exit - c.at) / depth;
                let own_point = own.surface.mesh.positions[c.vertex as usize];
                let mut data = ContactManifoldData::default();
                data.user_data = VERTEX_MANIFOLD;
                let mut m = Manifold::with_data(c.parts.0, c.parts.1, data);
                let (contact, n1, n2) = if c.of_a {
                    // a is pushed out of b along `out` (b's frame): the normal from a to b is -out.
                    let contact = TrackedContact::new(
                        fvec(own_point / 1000.0),
                        fvec(exit / 1000.0),
                        PackedFeatureId::vertex(VERTEX_CONTACT | c.vertex),
                        PackedFeatureId::face(VERTEX_CONTACT),
                        (-depth / 1000.0) as Real,
                    );
                    (contact, -(pose12.r * out), out)
                } else {
                    let contact = TrackedContact::new(
                        fvec(exit / 1000.0),
                        fvec(own_point / 1000.0),
                        PackedFeatureId::face(VERTEX_CONTACT),
                        PackedFeatureId::vertex(VERTEX_CONTACT | c.vertex),
                        (-depth / 1000.0) as Real,
                    );
                    (contact, out, -(rt * out))
                };
                m.local_n1 = fvec(n1);
                m.local_n2 = fvec(n2);
                m.points.push(contact);
                Some((depth, m))
            })
            .collect();
        found.sort_by(|x, y| y.0.total_cmp(&x.0));
        found
            .into_iter()
            .take(VERTEX_CONTACTS_PER_PAIR)
            .map(|(_, m)| m)
            .collect()
    }
}

impl QueryDispatcher for SurfaceDispatcher {
    fn intersection_test(
        &self,
        _: &PPose,
        _: &dyn Shape,
        _: &dyn Shape,
    ) -> Result<ShapeIntersection, Unsupported> {
        Err(Unsupported)
    }

    fn distance(
        &self,
        _: &PPose,
        _: &dyn Shape,
        _: &dyn Shape,
    ) -> Result<ShapeDistance, Unsupported> {
        Err(Unsupported)
    }

    fn contact(
        &self,
        _: &PPose,
        _: &dyn Shape,
        _: &dyn Shape,
        _: Real,
    ) -> Result<Option<Contact>, Unsupported> {
        Err(Unsupported)
    }

    fn closest_points(
        &self,
        _: &PPose,
        _: &dyn Shape,
        _: &dyn Shape,
        _: Real,
    ) -> Result<ClosestPoints, Unsupported> {
        Err(Unsupported)
    }

    fn cast_shapes(
        &self,
        _: &PPose,
        _: Vector,
        _: &dyn Shape,
        _: &dyn Shape,
        _: ShapeCastOptions,
    ) -> Result<Option<ShapeCastHit>, Unsupported> {
        Err(Unsupported)
    }

    fn cast_shapes_nonlinear(
        &self,
        _: &NonlinearRigidMotion,
        _: &dyn Shape,
        _: &NonlinearRigidMotion,
        _: &dyn Shape,
        _: Real,
        _: Real,
        _: bool,
    ) -> Result<Option<ShapeCastHit>, Unsupported> {
        Err(Unsupported)
    }
}

impl PersistentQueryDispatcher<ContactManifoldData, ContactData> for SurfaceDispatcher {
    fn contact_manifolds(
        &self,
        pos12: &PPose,
        g1: &dyn Shape,
        g2: &dyn Shape,
        prediction: Real,
        manifolds: &mut Vec<ContactManifold<ContactManifoldData, ContactData>>,
        workspace: &mut Option<ContactManifoldsWorkspace>,
    ) -> Result<(), Unsupported> {
        let (Some(a), Some(b)) = (
            g1.as_shape::<SurfaceCompound>(),
            g2.as_shape::<SurfaceCompound>(),
        ) else {
            return Err(Unsupported);
        };
        // The vertex contacts of the last update, by features, for their impulses; then off, so
        // that parry finds its own manifolds as it left them.
        let last: std::collections::HashMap<(u32, u32), ContactData> = manifolds
            .iter()
            .filter(|m| m.data.user_data == VERTEX_MANIFOLD)
            .flat_map(|m| m.points.iter().map(|c| ((c.fid1.0, c.fid2.0), c.data)))
            .collect();
        manifolds.retain(|m| m.data.user_data != VERTEX_MANIFOLD);
        DefaultQueryDispatcher
            .contact_manifolds(pos12, g1, g2, prediction, manifolds, workspace)?;
        let pose12 = from_rapier_pose(pos12);
        SurfaceDispatcher::measure_on_meshes(a, b, (pos12, &pose12), manifolds);
        let mut vertex = SurfaceDispatcher::vertex_contacts(a, b, &pose12, manifolds);
        for c in vertex.iter_mut().flat_map(|m| m.points.iter_mut()) {
            if let Some(d) = last.get(&(c.fid1.0, c.fid2.0)) {
                c.data = *d;
            }
        }
        manifolds.extend(vertex);
        Ok(())
    }

    fn contact_manifold_convex_convex(
        &self,
        _: &PPose,
        _: &dyn Shape,
        _: &dyn Shape,
        _: Option<&dyn NormalConstraints>,
        _: Option<&dyn NormalConstraints>,
        _: Real,
        _: &mut ContactManifold<ContactManifoldData, ContactData>,
    ) -> Result<(), Unsupported> {
        Err(Unsupported)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::Builtin;
    use glam::DMat3;

    /// The built-in brick: a box 80 x 50 x 30 mm about the origin.
    fn brick() -> Surface {
        let mesh = Arc::new(Builtin::Brick.mesh());
        let bvh = Arc::new(MeshBvh::new(&mesh.positions, &mesh.triangles));
        Surface::new(mesh, bvh)
    }

    #[test]
    fn the_gap_along_a_normal_is_where_one_box_ends_and_the_other_begins() {
        let (a, b) = (brick(), brick());
        // b beside a along x, 3 mm apart, then 1.5 mm into it; b turned a quarter about z (its
        // 50 mm side along x), so that a wrong frame would give another gap.
        let turn = DMat3::from_rotation_z(std::f64::consts::FRAC_PI_2);
        for (offset, gap) in [(40.0 + 25.0 + 3.0, 3.0), (40.0 + 25.0 - 1.5, -1.5)] {
            let pose12 = Pose::new(turn, DVec3::new(offset, 2.0, -1.0));
            let mid = DVec3::new(40.0 + 0.5 * gap, 5.0, 3.0);
            let g = surface_gap(&a, &b, &pose12, mid, DVec3::X, SURFACE_WINDOW_MM).unwrap();
            assert!((g - gap).abs() < 1e-6, "{g} vs {gap}");
        }
        // Beyond the window either way: no gap.
        let far = Pose::new(turn, DVec3::new(40.0 + 25.0 + 20.0, 0.0, 0.0));
        let mid = DVec3::new(50.0, 0.0, 0.0);
        assert_eq!(
            surface_gap(&a, &b, &far, mid, DVec3::X, SURFACE_WINDOW_MM),
            None
        );
    }

    #[test]
    fn a_crossing_is_the_nearest_one_facing_the_asked_way() {
        let a = brick();
        // From 1 mm inside the +x face: it leaves at +1 mm; it enters only through the -x face,
        // 79 mm behind, beyond the window.
        let p = DVec3::new(39.0, 0.0, 0.0);
        assert!((a.crossing(p, DVec3::X, true, 6.0).unwrap() - 1.0).abs() < 1e-9);
        assert_eq!(a.crossing(p, DVec3::X, false, 6.0), None);
        // From 2 mm outside the +x face along -x: it enters at 2 mm and leaves through the -x
        // face, 82 mm on, beyond the window.
        let q = DVec3::new(42.0, 0.0, 0.0);
        assert!((a.crossing(q, -DVec3::X, false, 6.0).unwrap() - 2.0).abs() < 1e-9);
        assert_eq!(a.crossing(q, -DVec3::X, true, 6.0), None);
        // Depth inside along a direction: the first crossing ahead, if it leaves the solid.
        assert!(
            (a.depth_along(DVec3::new(0.0, 0.0, 14.0), DVec3::Z, 6.0)
                .unwrap()
                - 1.0)
                .abs()
                < 1e-9
        );
        assert_eq!(
            a.depth_along(DVec3::new(0.0, 0.0, 16.0), -DVec3::Z, 6.0),
            None
        );
        assert_eq!(
            a.depth_along(DVec3::new(0.0, 0.0, 0.0), DVec3::Z, 6.0),
            None
        );
    }

    #[test]
    fn vertices_are_looked_up_by_box_each_once() {
        let a = brick();
        let all: Vec<u32> = a
            .vertices_in((DVec3::splat(-100.0), DVec3::splat(100.0)))
            .map(|(v, _)| v)
            .collect();
        // The brick's distinct vertices, each once (a box larger than the grid).
        let mut distinct: Vec<[i64; 3]> = a
            .mesh
            .positions
            .iter()
            .map(|p| [p.x, p.y, p.z].map(|c| (c * 1e4).round() as i64))
            .collect();
        distinct.sort_unstable();
        distinct.dedup();
        assert_eq!(all.len(), distinct.len());
        // A box about one corner holds exactly the vertices a brute force finds there.
        let (lo, hi) = (DVec3::new(30.0, 15.0, 5.0), DVec3::new(41.0, 26.0, 16.0));
        let mut got: Vec<u32> = a.vertices_in((lo, hi)).map(|(v, _)| v).collect();
        got.sort_unstable();
        let mut want: Vec<u32> = all
            .iter()
            .copied()
            .filter(|&v| {
                let p = a.mesh.positions[v as usize];
                p.cmpge(lo).all() && p.cmple(hi).all()
            })
            .collect();
        want.sort_unstable();
        assert!(!want.is_empty());
        assert_eq!(got, want);
    }

    #[test]
    fn a_point_is_inside_a_hull_behind_all_its_faces() {
        let corners: Vec<Vector> = (0..8)
            .map(|k| {
                let s = |b: usize| if k & b == 0 { -1.0 } else { 1.0 };
                Vector::new(0.04 * s(1), 0.025 * s(2), 0.015 * s(4))
            })
            .collect();
        let hull = PartHull::new(&ContactHull::from_points(&corners).unwrap());
        assert_eq!(hull.planes.len(), 6);
        assert!(hull.contains(DVec3::new(39.9, 24.9, 14.9)));
        assert!(hull.contains(DVec3::ZERO));
        assert!(!hull.contains(DVec3::new(40.1, 0.0, 0.0)));
        assert!(!hull.contains(DVec3::new(0.0, -25.1, 0.0)));
        assert!(!hull.contains(DVec3::new(0.0, 0.0, 15.1)));
        // A mesh vertex the hull was cut back from (within the tolerance) is still the part's, and
        // the box the vertices are looked up in, turned with the part, holds it.
        let rim = DVec3::new(40.0 + 0.8 * PART_REACH_MM, 25.0, -15.0);
        assert!(hull.contains(rim));
        let turn = Pose::new(
            glam::DMat3::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7),
            DVec3::new(5.0, -3.0, 2.0),
        );
        let (lo, hi) = hull.bounds_moved(&turn);
        let moved = turn.apply(rim);
        assert!(
            moved.cmpge(lo).all() && moved.cmple(hi).all(),
            "{moved:?} {lo:?} {hi:?}"
        );
        assert!(!hull.contains(DVec3::new(40.0 + 1.5 * PART_REACH_MM, 0.0, 0.0)));
    }
}
