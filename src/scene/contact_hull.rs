//! The drop's collider for one convex part: parry's [`ConvexPolyhedron`] in every query, except for
//! the face it hands rapier's contact generator, and its support points and moved box, which climb the
//! hull's edges ([`SupportClimb`]) where parry scans every corner.
//!
//! parry builds a contact manifold by clipping the two support faces against each other, at most four
//! vertices of each, and takes the first four of a face's contour. On a face of many vertices (a can's
//! lid, a bowl's rim, a hull's flat side) those four are a sliver at one edge of the face: an object
//! resting on it is held at one point, rocks, and sinks into what it lies on. [`ContactHull`] hands
//! the generator the four vertices of each face that span it instead (the farthest from the centroid,
//! the farthest from that, and the farthest on either side of the line between them), in contour order;
//! faces of up to four vertices are unchanged.

use crate::scene::support_climb::{hull_triangles, SupportClimb};
use rapier3d::parry::bounding_volume::Aabb;
use rapier3d::parry::math::{Pose, Real, Vector};
use rapier3d::parry::shape::{
    ConvexPolyhedron, FeatureId, PackedFeatureId, PolygonalFeature, PolygonalFeatureMap, Shape,
    SubShapeId, SupportMap,
};

/// Up to four vertices of a face (indices into the points, in contour order), the edge that follows
/// each in the contour, and how many there are.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Span {
    vertices: [u32; 4],
    edges: [u32; 4],
    len: usize,
}

/// A convex polyhedron whose contact faces span the whole face (see the module doc).
#[derive(Debug, Clone)]
pub struct ContactHull {
    poly: ConvexPolyhedron,
    spans: Vec<Span>,
    /// Support points by climbing the edges (parry scans every vertex).
    climb: SupportClimb,
}

impl ContactHull {
    /// The hull of `points`; `None` where parry finds none (fewer than four points off one plane).
    pub fn from_points(points: &[Vector]) -> Option<ContactHull> {
        ConvexPolyhedron::from_convex_hull(points).map(ContactHull::new)
    }

    pub fn new(poly: ConvexPolyhedron) -> ContactHull {
        let contours = poly.faces().iter().map(|f| {
            let first = f.first_vertex_or_edge as usize;
            &poly.vertices_adj_to_face()[first..first + f.num_vertices_or_edges as usize]
        });
        let triangles = hull_triangles(poly.points());
        let climb = SupportClimb::new(
            poly.points(),
            contours.chain(triangles.iter().map(|t| &t[..])),
        );
        let spans = poly
            .faces()
            .iter()
            .map(|f| {
                let first = f.first_vertex_or_edge as usize;
                let n = f.num_vertices_or_edges as usize;
                let ids = &poly.vertices_adj_to_face()[first..first + n];
                let edges = &poly.edges_adj_to_face()[first..first + n];
                let at: Vec<Vector> = ids.iter().map(|&v| poly.points()[v as usize]).collect();
                let chosen = spanning_four(&at, f.normal);
                let mut span = Span {
                    vertices: [0; 4],
                    edges: [0; 4],
                    len: chosen.len(),
                };
                for (slot, &k) in chosen.iter().enumerate() {
                    span.vertices[slot] = ids[k];
                    span.edges[slot] = edges[k];
                }
                span
            })
            .collect();
        ContactHull { poly, spans, climb }
    }

    pub fn polyhedron(&self) -> &ConvexPolyhedron {
        &self.poly
    }
}

/// Positions (in contour order) of at most four vertices of the convex polygon `at` (normal `normal`)
/// that span it: all of them up to four; else the vertex farthest from the centroid, the one farthest
/// from it, and the farthest on either side of the line through those two, in contour order.
fn spanning_four(at: &[Vector], normal: Vector) -> Vec<usize> {
    if at.len() <= 4 {
        return (0..at.len()).collect();
    }
    let centroid = at.iter().copied().sum::<Vector>() / at.len() as Real;
    let farthest = |key: &dyn Fn(Vector) -> Real| {
        (0..at.len())
            .max_by(|&i, &j| key(at[i]).total_cmp(&key(at[j])))
            .unwrap_or(0)
    };
    let a = farthest(&|p| (p - centroid).length_squared());
    let b = farthest(&|p| (p - at[a]).length_squared());
    let side = |p: Vector| normal.dot((at[b] - at[a]).cross(p - at[a]));
    let c = farthest(&side);
    let d = farthest(&|p| -side(p));
    let mut chosen = vec![a, b, c, d];
    chosen.sort_unstable();
    chosen.dedup();
    if chosen.len() < 3 {
        return (0..4).collect();
    }
    chosen
}

impl SupportMap for ContactHull {
    fn local_support_point(&self, dir: Vector) -> Vector {
        self.poly.points()[self.climb.support_id(self.poly.points(), dir)]
    }
}

impl PolygonalFeatureMap for ContactHull {
    fn local_support_feature(&self, dir: Vector, out: &mut PolygonalFeature) {
        let faces = self.poly.faces();
        let best = (0..faces.len())
            .max_by(|&i, &j| {
                faces[i]
                    .normal
                    .dot(dir)
                    .total_cmp(&faces[j].normal.dot(dir))
                    // The first of equals, as parry picks.
                    .then(j.cmp(&i))
            })
            .unwrap_or(0);
        let span = &self.spans[best];
        for k in 0..span.len {
            out.vertices[k] = self.poly.points()[span.vertices[k] as usize];
            out.vids[k] = PackedFeatureId::vertex(span.vertices[k]);
            out.eids[k] = PackedFeatureId::edge(span.edges[k]);
        }
        out.fid = PackedFeatureId::face(best as u32);
        out.num_vertices = span.len;
    }
}

crate::scene::shape_delegation::delegate_ray_and_point_queries!(ContactHull, poly);

impl Shape for ContactHull {
    crate::scene::shape_delegation::delegate_shape_geometry!(poly);

    /// The box around the moved corners, from the support points along the six axes turned back
    /// into the hull's frame (the corners the box touches; parry moves every corner).
    fn compute_aabb(&self, position: &Pose) -> Aabb {
        let pts = self.poly.points();
        let extreme = |axis: Vector| {
            let local = position.rotation.inverse() * axis;
            position.transform_point(pts[self.climb.support_id(pts, local)])
        };
        let (mut lo, mut hi) = (Vector::ZERO, Vector::ZERO);
        for (k, axis) in [Vector::X, Vector::Y, Vector::Z].into_iter().enumerate() {
            hi[k] = extreme(axis)[k];
            lo[k] = extreme(-axis)[k];
        }
        Aabb::new(lo, hi)
    }

    fn scale_dyn(&self, scale: Vector, _num_subdivisions: u32) -> Option<Box<dyn Shape>> {
        Some(Box::new(ContactHull::new(self.poly.clone().scaled(scale)?)))
    }

    fn is_convex(&self) -> bool {
        true
    }

    fn as_support_map(&self) -> Option<&dyn SupportMap> {
        Some(self as &dyn SupportMap)
    }

    fn as_polygonal_feature_map(&self) -> Option<(&dyn PolygonalFeatureMap, Real)> {
        Some((self as &dyn PolygonalFeatureMap, 0.0))
    }

    fn feature_normal_at_point(
        &self,
        subshape: SubShapeId,
        feature: FeatureId,
        point: Vector,
    ) -> Option<Vector> {
        self.poly.feature_normal_at_point(subshape, feature, point)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A regular `n`-gon of radius 1 in the plane z = 0.
    fn polygon(n: usize) -> Vec<Vector> {
        (0..n)
            .map(|k| {
                let a = std::f32::consts::TAU * k as f32 / n as f32;
                Vector::new(a.cos(), a.sin(), 0.0)
            })
            .collect()
    }

    /// Twice the area of the convex polygon `p` (in order) in the plane z = 0.
    fn area2(p: &[Vector]) -> f32 {
        (0..p.len())
            .map(|k| p[k].cross(p[(k + 1) % p.len()]).z)
            .sum::<f32>()
            .abs()
    }

    #[test]
    fn four_spanning_vertices_cover_most_of_a_many_sided_face() {
        let p = polygon(64);
        let chosen = spanning_four(&p, Vector::Z);
        assert_eq!(chosen.len(), 4);
        assert!(chosen.windows(2).all(|w| w[0] < w[1]));
        let quad: Vec<Vector> = chosen.iter().map(|&k| p[k]).collect();
        // The largest square in the unit disc has 2 / pi of its area; the first four of the contour
        // (parry's choice) have under 1%.
        let ratio = area2(&quad) / area2(&p);
        assert!(ratio > 0.6, "{ratio}");
        assert!(area2(&p[..4]) / area2(&p) < 0.01);
        assert_eq!(spanning_four(&p[..4], Vector::Z), vec![0, 1, 2, 3]);
    }

    #[test]
    fn a_prism_lid_hands_the_contact_generator_its_spanning_quad() {
        // A 32-sided prism: its lids have 32 vertices.
        let mut pts = polygon(32);
        let top: Vec<Vector> = pts.iter().map(|p| *p + Vector::Z).collect();
        pts.extend(top);
        let hull = ContactHull::from_points(&pts).unwrap();
        let mut f = PolygonalFeature::default();
        hull.local_support_feature(Vector::Z, &mut f);
        assert_eq!(f.num_vertices, 4);
        let quad = &f.vertices[..4];
        assert!(quad.iter().all(|v| (v.z - 1.0).abs() < 1e-5));
        assert!(area2(quad) / area2(&polygon(32)) > 0.6);
        // A side (four vertices) comes back as parry gives it.
        let mut g = PolygonalFeature::default();
        let side = Vector::new(1.0, 0.05, 0.0).normalize();
        hull.local_support_feature(side, &mut g);
        let mut h = PolygonalFeature::default();
        hull.polyhedron().local_support_feature(side, &mut h);
        assert_eq!(g.num_vertices, h.num_vertices);
        assert_eq!(g.vertices, h.vertices);
        assert_eq!(g.fid, h.fid);
        // Every other query is the polyhedron's.
        assert_eq!(
            hull.mass_properties(2.0).mass(),
            hull.polyhedron().mass_properties(2.0).mass()
        );
    }
}
