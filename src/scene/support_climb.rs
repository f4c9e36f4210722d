//! The support point of a convex polyhedron (its farthest vertex along a direction) by climbing its
//! edges instead of scanning every vertex, as parry's `ConvexPolyhedron` does.
//!
//! A linear function on a convex polytope that no edge from a vertex increases is at its maximum
//! there (the simplex method's stopping rule), so a walk that moves along any edge that gains ends at
//! a support point. The walk starts at the best of the vertices farthest along 14 fixed directions,
//! so it takes few steps; a drop's hull parts have some 160 corners on average (up to ~850), and the
//! contact generator asks for a support point many times per part pair and step. Among vertices that
//! tie, the one found may differ from the scan's first.

use rapier3d::parry::math::Vector;
use rapier3d::parry::transformation::try_convex_hull;

/// The edge graph of a convex polyhedron's vertices and the starting vertices of [`SupportClimb`].
#[derive(Debug, Clone, Default)]
pub struct SupportClimb {
    /// Vertex `v`'s neighbours are `next[start[v]..start[v + 1]]`.
    start: Vec<u32>,
    next: Vec<u32>,
    /// The vertices farthest along [`SEED_DIRECTIONS`].
    seeds: Vec<u32>,
}

/// The directions whose farthest vertices the walk may start from: the axes and the diagonals.
const SEED_DIRECTIONS: [[f32; 3]; 14] = [
    [1.0, 0.0, 0.0],
    [-1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, 0.0, 1.0],
    [0.0, 0.0, -1.0],
    [1.0, 1.0, 1.0],
    [1.0, 1.0, -1.0],
    [1.0, -1.0, 1.0],
    [1.0, -1.0, -1.0],
    [-1.0, 1.0, 1.0],
    [-1.0, 1.0, -1.0],
    [-1.0, -1.0, 1.0],
    [-1.0, -1.0, -1.0],
];

/// The triangles of the convex hull of `points` (indices into `points`; none where parry finds no
/// hull). parry's hull may drop points that lie on it without being corners.
pub fn hull_triangles(points: &[Vector]) -> Vec<[u32; 3]> {
    let Ok((kept, triangles)) = try_convex_hull(points) else {
        return Vec::new();
    };
    let index: std::collections::HashMap<[u32; 3], u32> = points
        .iter()
        .enumerate()
        .map(|(i, p)| (p.to_array().map(f32::to_bits), i as u32))
        .collect();
    let of = |k: u32| {
        index
            .get(&kept[k as usize].to_array().map(f32::to_bits))
            .copied()
    };
    triangles
        .iter()
        .filter_map(|t| Some([of(t[0])?, of(t[1])?, of(t[2])?]))
        .collect()
}

/// The index of the first vertex of `points` farthest along `dir` (every vertex looked at).
pub fn scan_support_id(points: &[Vector], dir: Vector) -> usize {
    let mut best = (0, f32::NEG_INFINITY);
    for (i, p) in points.iter().enumerate() {
        let d = p.dot(dir);
        if d > best.1 {
            best = (i, d);
        }
    }
    best.0
}

impl SupportClimb {
    /// The graph of the polyhedron with vertices `points` and faces `faces` (each a contour of vertex
    /// indices, consecutive ones joined by an edge). Give it the hull's triangles: parry's
    /// `ConvexPolyhedron` merges faces that are nearly coplanar into faces that may bend slightly, and
    /// a walk along their contours alone can stop short.
    pub fn new<'a>(points: &[Vector], faces: impl Iterator<Item = &'a [u32]>) -> SupportClimb {
        let mut edges: Vec<(u32, u32)> = Vec::new();
        for contour in faces {
            for (k, &a) in contour.iter().enumerate() {
                let b = contour[(k + 1) % contour.len()];
                if a != b && (a as usize) < points.len() && (b as usize) < points.len() {
                    edges.extend([(a, b), (b, a)]);
                }
            }
        }
        edges.sort_unstable();
        edges.dedup();
        let mut start = vec![0u32; points.len() + 1];
        for &(a, _) in &edges {
            start[a as usize + 1] += 1;
        }
        for v in 1..start.len() {
            start[v] += start[v - 1];
        }
        let next = edges.iter().map(|&(_, b)| b).collect();
        let seeds = if points.is_empty() {
            Vec::new()
        } else {
            let mut seeds: Vec<u32> = SEED_DIRECTIONS
                .iter()
                .map(|d| scan_support_id(points, Vector::from_array(*d)) as u32)
                .collect();
            seeds.sort_unstable();
            seeds.dedup();
            seeds
        };
        SupportClimb { start, next, seeds }
    }

    fn neighbours(&self, v: usize) -> &[u32] {
        &self.next[self.start[v] as usize..self.start[v + 1] as usize]
    }

    /// The index of a vertex of `points` (those the graph was built on) farthest along `dir`.
    pub fn support_id(&self, points: &[Vector], dir: Vector) -> usize {
        let Some(&first) = self.seeds.first() else {
            return 0;
        };
        let mut at = first as usize;
        let mut best = points[at].dot(dir);
        for &s in &self.seeds[1..] {
            let d = points[s as usize].dot(dir);
            if d > best {
                (at, best) = (s as usize, d);
            }
        }
        if self.neighbours(at).is_empty() {
            // A vertex on no edge (inside a face): no walk from it.
            return scan_support_id(points, dir);
        }
        loop {
            let mut moved = false;
            for &n in self.neighbours(at) {
                let d = points[n as usize].dot(dir);
                if d > best {
                    (at, best, moved) = (n as usize, d, true);
                }
            }
            if !moved {
                debug_assert!(
                    best >= points[scan_support_id(points, dir)].dot(dir)
                        - 1e-4 * best.abs().max(1.0),
                    "the climb stopped short of the support point"
                );
                return at;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rapier3d::parry::shape::ConvexPolyhedron;

    /// Points of a deterministic pseudo-random cloud: `n` on a squashed sphere and `n` inside it.
    fn cloud(n: usize, seed: u64) -> Vec<Vector> {
        let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        };
        (0..2 * n)
            .map(|k| {
                let v = Vector::new(next(), next(), next()).normalize_or(Vector::X);
                let r = if k < n { 1.0 } else { 0.9 * next().abs() };
                v * r * Vector::new(0.05, 0.03, 0.02)
            })
            .collect()
    }

    fn climb_of(poly: &ConvexPolyhedron) -> SupportClimb {
        let triangles = hull_triangles(poly.points());
        SupportClimb::new(poly.points(), triangles.iter().map(|t| &t[..]))
    }

    #[test]
    fn the_climb_finds_the_farthest_vertex_the_scan_finds() {
        let mut directions = 0;
        for (seed, n) in [(1, 40), (2, 300), (3, 900)] {
            let poly = ConvexPolyhedron::from_convex_hull(&cloud(n, seed)).unwrap();
            let climb = climb_of(&poly);
            let pts = poly.points();
            assert!(pts.len() > 30, "{}", pts.len());
            let on_faces = (0..pts.len()).filter(|&v| !climb.neighbours(v).is_empty());
            assert_eq!(on_faces.count(), pts.len(), "{seed}: vertices on no face");
            for k in 0..2000 {
                // Directions of every kind, axis-aligned ones (ties) among them.
                let dir = match k % 4 {
                    0 => Vector::from_array(SEED_DIRECTIONS[k / 4 % 14]),
                    _ => cloud(1, 1000 + k as u64)[0].normalize(),
                };
                let (got, want) = (climb.support_id(pts, dir), scan_support_id(pts, dir));
                let (g, w) = (pts[got].dot(dir), pts[want].dot(dir));
                assert!((g - w).abs() <= 1e-7, "{seed} {k}: {g} vs {w}");
                directions += 1;
            }
        }
        assert_eq!(directions, 6000);
    }

    #[test]
    fn a_cube_climbs_to_its_corners() {
        let corners: Vec<Vector> = (0..8)
            .map(|k| Vector::new((k & 1) as f32, (k >> 1 & 1) as f32, (k >> 2 & 1) as f32))
            .collect();
        let poly = ConvexPolyhedron::from_convex_hull(&corners).unwrap();
        let climb = climb_of(&poly);
        let pts = poly.points();
        // Every corner is joined to its three edges' ends and to the diagonal of each face that the
        // triangulation drew from it: at least three, at most six.
        assert!((0..pts.len()).all(|v| (3..=6).contains(&climb.neighbours(v).len())));
        let dir = Vector::new(1.0, -0.5, 0.25);
        assert_eq!(pts[climb.support_id(pts, dir)], Vector::new(1.0, 0.0, 1.0));
    }
}
