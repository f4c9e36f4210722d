//! Placing objects: dropped on the plane z = 0 in stable poses at random positions, or floating with
//! random rotations, never interpenetrating. Interpenetration is checked exactly: no edge of either mesh
//! crosses the other's surface (segment queries against each object's BVH), after a bounding-sphere test.

use super::collider::{ColliderKind, ColliderShape};
use super::hull::convex_hull;
use super::rng::SceneRng;
use super::solid_mesh::SolidMesh;
use super::stable_poses::{stable_poses, StablePose};
use crate::geometry::so3::rotation_from_uniforms;
use crate::geometry::Pose;
use crate::objects::Mesh;
use crate::raytrace::MeshBvh;
use glam::{DMat3, DVec3};
use std::sync::Arc;

/// What placement needs of an object, computed once per job.
pub struct PlacementGeometry {
    pub mesh: Arc<Mesh>,
    /// Shared with the [`PlacementGeometry::solid`] mesh where that is the mesh itself.
    pub bvh: Arc<MeshBvh>,
    /// Unique undirected edges of the mesh.
    pub edges: Vec<[u32; 2]>,
    pub stable: Vec<StablePose>,
    /// Centre of mass (hull volume centroid) and the radius of the bounding sphere around it.
    pub centre: DVec3,
    pub radius: f64,
    /// The drop's collision shape, made on first use ([`PlacementGeometry::collider`]) or by
    /// [`PlacementGeometry::with_collider`], so that jobs without a drop never build one.
    collider: std::sync::OnceLock<ColliderShape>,
    /// [`PlacementGeometry::scoring_keypoints`], made on first use.
    keypoints: std::sync::OnceLock<Vec<DVec3>>,
    /// [`PlacementGeometry::solid`], made on first use.
    solid: std::sync::OnceLock<SolidMesh>,
}

/// How many keypoints the occlusion scoring casts per target (`scene.occlusion.by: "keypoints"`).
pub const SCORING_KEYPOINTS: usize = 64;

impl PlacementGeometry {
    pub fn new(mesh: Arc<Mesh>) -> PlacementGeometry {
        let bvh = Arc::new(MeshBvh::new(&mesh.positions, &mesh.triangles));
        let mut edges: Vec<[u32; 2]> = mesh
            .triangles
            .iter()
            .flat_map(|t| [[t[0], t[1]], [t[1], t[2]], [t[2], t[0]]])
            .map(|[a, b]| [a.min(b), a.max(b)])
            .collect();
        edges.sort_unstable();
        edges.dedup();
        let (centre, stable) = match convex_hull(&mesh.positions) {
            Some(h) => {
                let (_, com) = h.volume_centroid();
                (com, stable_poses(&h, com))
            }
            None => {
                let (lo, hi) = mesh.bbox();
                (0.5 * (lo + hi), Vec::new())
            }
        };
        let radius = mesh
            .positions
            .iter()
            .map(|p| (*p - centre).length())
            .fold(0.0, f64::max);
        PlacementGeometry {
            collider: std::sync::OnceLock::new(),
            keypoints: std::sync::OnceLock::new(),
            solid: std::sync::OnceLock::new(),
            mesh,
            bvh,
            edges,
            stable,
            centre,
            radius,
        }
    }

    /// The same geometry with the drop's collision shape of `kind` (computed here, once per mesh, on
    /// the [`PlacementGeometry::solid`] mesh).
    pub fn with_collider(self, kind: ColliderKind) -> PlacementGeometry {
        let solid = self.solid();
        if let Some(why) = &solid.not_capped {
            tracing::warn!(
                vertices = self.mesh.positions.len(),
                "a mesh of the drop has holes that cannot be capped ({why}): its collider is made \
                 from the open mesh and the pile's check on the meshes leaves it out"
            );
        }
        let shape = ColliderShape::new(&solid.mesh, &solid.bvh, kind);
        PlacementGeometry {
            collider: std::sync::OnceLock::from(shape),
            keypoints: std::sync::OnceLock::new(),
            ..self
        }
    }

    /// The mesh the drop works on: the mesh with its holes capped ([`SolidMesh`]), made on first use.
    pub fn solid(&self) -> &SolidMesh {
        self.solid
            .get_or_init(|| SolidMesh::of(&self.mesh, &self.bvh))
    }

    /// Whether the [`PlacementGeometry::solid`] mesh is closed
    /// ([`crate::scene::mesh_depth::is_closed`]: every edge, its corners matched by position, shared
    /// by exactly two triangles), so that its inside is defined.
    pub fn is_closed(&self) -> bool {
        self.solid().closed
    }

    /// The height of the mesh's lowest vertex once turned by `r` (mm): lowering the object by it sets
    /// it on the plane z = 0.
    pub fn lowest_z(&self, r: &DMat3) -> f64 {
        self.mesh
            .positions
            .iter()
            .map(|p| (*r * *p).z)
            .fold(f64::INFINITY, f64::min)
    }

    /// The first [`SCORING_KEYPOINTS`] FPS keypoints of the mesh's vertices on a face (model frame), with
    /// the cards' FPS rule: the first keypoints of a card of a mesh with at least N surface vertices.
    pub fn scoring_keypoints(&self) -> &[DVec3] {
        self.keypoints.get_or_init(|| {
            let mut on_face = vec![false; self.mesh.positions.len()];
            for t in &self.mesh.triangles {
                for &i in t {
                    if let Some(f) = on_face.get_mut(i as usize) {
                        *f = true;
                    }
                }
            }
            let pts: Vec<DVec3> = self
                .mesh
                .positions
                .iter()
                .zip(&on_face)
                .filter(|(_, f)| **f)
                .map(|(p, _)| *p)
                .collect();
            crate::objects::keypoints::farthest_point_sampling(&pts, SCORING_KEYPOINTS)
                .ids
                .into_iter()
                .map(|i| pts[i])
                .collect()
        })
    }

    /// The drop's collision shape: the one [`PlacementGeometry::with_collider`] gave, else the hull
    /// (BlenderProc's), made on first use.
    pub fn collider(&self) -> &ColliderShape {
        self.collider.get_or_init(|| {
            let solid = self.solid();
            ColliderShape::new(&solid.mesh, &solid.bvh, ColliderKind::Hull)
        })
    }
}

/// Whether any edge of `a` (posed by `pa`) crosses the surface of `b` (posed by `pb`), or vice versa.
pub fn meshes_intersect(
    a: &PlacementGeometry,
    pa: &Pose,
    b: &PlacementGeometry,
    pb: &Pose,
) -> bool {
    spheres_meet(a, pa, b, pb)
        && (edges_cross(a, pa, b, pb, &b.bvh) || edges_cross(b, pb, a, pa, &a.bvh))
}

/// The drop's start-pose test: whether two posed objects overlap as solids, that is whether an edge of
/// either crosses the other's [`PlacementGeometry::solid`] surface (its holes capped), or either lies
/// wholly inside the other's closed solid (a vertex inside it by parity), which no edge shows.
pub fn solids_overlap(a: &PlacementGeometry, pa: &Pose, b: &PlacementGeometry, pb: &Pose) -> bool {
    let within = |x: &PlacementGeometry, px: &Pose, y: &PlacementGeometry, py: &Pose| {
        let solid = y.solid();
        solid.closed
            && x.mesh.positions.first().is_some_and(|v| {
                let q = py.inverse().compose(px).apply(*v);
                crate::scene::mesh_depth::inside(&solid.bvh, q)
            })
    };
    spheres_meet(a, pa, b, pb)
        && (edges_cross(a, pa, b, pb, &b.solid().bvh)
            || edges_cross(b, pb, a, pa, &a.solid().bvh)
            || within(a, pa, b, pb)
            || within(b, pb, a, pa))
}

/// Whether the bounding spheres of two posed objects meet.
fn spheres_meet(a: &PlacementGeometry, pa: &Pose, b: &PlacementGeometry, pb: &Pose) -> bool {
    let (ca, cb) = (pa.apply(a.centre), pb.apply(b.centre));
    (ca - cb).length() <= a.radius + b.radius
}

/// Whether any edge of `x` (posed by `px`) crosses the surface `bvh` of `y` (posed by `py`).
fn edges_cross(
    x: &PlacementGeometry,
    px: &Pose,
    y: &PlacementGeometry,
    py: &Pose,
    bvh: &MeshBvh,
) -> bool {
    // x's vertices in y's frame.
    let rel = py.inverse().compose(px);
    let pts: Vec<DVec3> = x.mesh.positions.iter().map(|p| rel.apply(*p)).collect();
    let (lo, hi) = (
        y.centre - DVec3::splat(y.radius),
        y.centre + DVec3::splat(y.radius),
    );
    x.edges.iter().any(|&[i, j]| {
        let (p, q) = (pts[i as usize], pts[j as usize]);
        // Skip edges entirely outside y's bounding box.
        if (p.cmplt(lo) & q.cmplt(lo)).any() || (p.cmpgt(hi) & q.cmpgt(hi)).any() {
            return false;
        }
        bvh.occluded(p, q - p, 0.0, 1.0)
    })
}

/// Draws a resting pose of `g` on the plane at horizontal position `xy` with a random yaw.
pub fn resting_pose(rng: &mut SceneRng, g: &PlacementGeometry, xy: [f64; 2]) -> Pose {
    let yaw = DMat3::from_rotation_z(rng.range([0.0, std::f64::consts::TAU]));
    let rotation = if g.stable.is_empty() {
        DMat3::IDENTITY
    } else {
        let weights: Vec<f64> = g.stable.iter().map(|s| s.probability).collect();
        g.stable[rng.weighted(&weights)].rotation
    };
    let r = yaw * rotation;
    // Centre of mass above (xy); the lowest vertex exactly on z = 0 (the hull was built from support
    // points, so a vertex may lie a hair below its facet).
    let c = r * g.centre;
    Pose::new(r, DVec3::new(xy[0] - c.x, xy[1] - c.y, -g.lowest_z(&r)))
}

/// Places `geoms` one after another: each draws candidate poses with `draw`, up to `attempts` times,
/// until one overlaps none of those placed before it (by `overlap`: [`meshes_intersect`], or the
/// drop's [`solids_overlap`]); an object that finds none is left out. Returns (index into `geoms`,
/// model-to-world pose) of those placed.
pub fn place_without_overlap(
    rng: &mut SceneRng,
    geoms: &[&PlacementGeometry],
    attempts: u32,
    overlap: fn(&PlacementGeometry, &Pose, &PlacementGeometry, &Pose) -> bool,
    mut draw: impl FnMut(&mut SceneRng, &PlacementGeometry) -> Pose,
) -> Vec<(usize, Pose)> {
    let mut placed: Vec<(usize, Pose)> = Vec::new();
    for (k, g) in geoms.iter().enumerate() {
        for _ in 0..attempts {
            let pose = draw(rng, g);
            if placed
                .iter()
                .all(|(j, pj)| !overlap(g, &pose, geoms[*j], pj))
            {
                placed.push((k, pose));
                break;
            }
        }
    }
    placed
}

/// Places objects `order` (indices into `geoms`) on the plane inside a disc of `radius` mm around the
/// origin, each with up to `attempts` tries; an object that finds no free spot is left out. Returns
/// (index into `geoms`, model-to-world pose) of those placed.
pub fn place_on_plane(
    rng: &mut SceneRng,
    geoms: &[&PlacementGeometry],
    radius: f64,
    attempts: u32,
) -> Vec<(usize, Pose)> {
    place_without_overlap(rng, geoms, attempts, meshes_intersect, |rng, g| {
        let (rr, th) = (
            radius * rng.uniform().sqrt(),
            rng.range([0.0, std::f64::consts::TAU]),
        );
        resting_pose(rng, g, [rr * th.cos(), rr * th.sin()])
    })
}

/// Places objects floating with uniform random rotations, centres uniform in a ball of `radius` mm
/// around `(0, 0, height)`, without interpenetration.
pub fn place_floating(
    rng: &mut SceneRng,
    geoms: &[&PlacementGeometry],
    radius: f64,
    height: f64,
    attempts: u32,
) -> Vec<(usize, Pose)> {
    place_without_overlap(rng, geoms, attempts, meshes_intersect, |rng, g| {
        let r = rotation_from_uniforms(rng.uniform(), rng.uniform(), rng.uniform());
        let dir = rotation_from_uniforms(rng.uniform(), rng.uniform(), rng.uniform()) * DVec3::Z;
        let at = DVec3::new(0.0, 0.0, height) + dir * radius * rng.uniform().cbrt();
        Pose::new(r, at - r * g.centre)
    })
}

/// BlenderProc's `sample_poses_on_surface` as `main_lm_upright.py` calls it: each object upright (its
/// model frame's z up) with a random yaw, at a position uniform in the square `[-half, half]²`, lowered
/// onto the plane z = 0, kept when it overlaps none placed before it and its origin lies `spacing`
/// (mm, `[min, max]`) from the nearest placed object's origin (the first has no spacing rule); up to
/// `attempts` tries, after which the object is left out (BlenderProc hides it).
pub fn place_upright(
    rng: &mut SceneRng,
    geoms: &[&PlacementGeometry],
    half: f64,
    spacing: [f64; 2],
    attempts: u32,
) -> Vec<(usize, Pose)> {
    let mut placed: Vec<(usize, Pose)> = Vec::new();
    for (k, g) in geoms.iter().enumerate() {
        for _ in 0..attempts {
            let xy = [rng.range([-half, half]), rng.range([-half, half])];
            let r = DMat3::from_rotation_z(rng.range([0.0, std::f64::consts::TAU]));
            let pose = Pose::new(r, DVec3::new(xy[0], xy[1], -g.lowest_z(&r)));
            let nearest = placed
                .iter()
                .map(|(_, q)| (q.t - pose.t).length())
                .fold(f64::INFINITY, f64::min);
            let spaced = placed.is_empty() || (spacing[0]..=spacing[1]).contains(&nearest);
            if spaced
                && placed
                    .iter()
                    .all(|(j, pj)| !meshes_intersect(g, &pose, geoms[*j], pj))
            {
                placed.push((k, pose));
                break;
            }
        }
    }
    placed
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::Builtin;

    /// A ball of radius 2 mm wholly inside a brick crosses no surface, so the other placements'
    /// edge test passes it; the drop's start test does not, whether the brick is closed or open at
    /// the top (its hole capped), and it sees the ball poking out through the open top.
    #[test]
    fn the_drop_s_start_test_sees_an_object_inside_another_s_solid() {
        let brick = Builtin::Brick.mesh();
        let (lo, hi) = brick.bbox();
        let mut open = brick.clone();
        let top = |t: &[u32; 3]| t.iter().all(|&i| brick.positions[i as usize].z == hi.z);
        open.triangles.retain(|t| !top(t));
        assert!(open.triangles.len() < brick.triangles.len());
        let mut ball = Builtin::Sphere.mesh();
        ball.scale(0.05);
        let ball = PlacementGeometry::new(Arc::new(ball));
        let closed = PlacementGeometry::new(Arc::new(brick.clone()));
        let open = PlacementGeometry::new(Arc::new(open));
        assert!(open.is_closed() && open.solid().holes_capped == 1);
        let at = |p: DVec3| Pose::new(DMat3::IDENTITY, p - ball.centre);
        let centre = 0.5 * (lo + hi);
        let poke = DVec3::new(centre.x, centre.y, hi.z);
        for big in [&closed, &open] {
            let inside = at(centre);
            assert!(!meshes_intersect(&ball, &inside, big, &Pose::IDENTITY));
            assert!(solids_overlap(&ball, &inside, big, &Pose::IDENTITY));
            assert!(solids_overlap(big, &Pose::IDENTITY, &ball, &inside));
            assert!(solids_overlap(&ball, &at(poke), big, &Pose::IDENTITY));
            let away = at(centre + DVec3::new(0.0, 0.0, hi.z - lo.z));
            assert!(!solids_overlap(&ball, &away, big, &Pose::IDENTITY));
        }
        // Through the open top the edge test sees nothing.
        assert!(meshes_intersect(&ball, &at(poke), &closed, &Pose::IDENTITY));
        assert!(!meshes_intersect(&ball, &at(poke), &open, &Pose::IDENTITY));
    }
}
