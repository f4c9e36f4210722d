//! 3D convex hull (incremental, f64) of a point set, as outward-oriented triangles.
//!
//! Points are first reduced to the extreme points along 2562 Fibonacci directions plus the axis
//! extremes, which keeps the hull of a 100k-vertex mesh to a few hundred candidate points; the hull of
//! that subset is inside the true hull and touches it at every sampled support point (close enough for
//! resting poses: the support plane of each facet is exact for the points it was built from).

use glam::DVec3;

/// A convex hull: vertices and outward triangles (counter-clockwise seen from outside).
#[derive(Debug, Clone)]
pub struct ConvexHull {
    pub points: Vec<DVec3>,
    pub triangles: Vec<[usize; 3]>,
}

impl ConvexHull {
    /// The outward unit normal and offset `d` (`n . x = d` on the plane) of triangle `t`.
    pub fn plane(&self, t: usize) -> (DVec3, f64) {
        let [a, b, c] = self.triangles[t].map(|i| self.points[i]);
        let n = (b - a).cross(c - a).normalize();
        (n, n.dot(a))
    }

    /// Volume and volume centroid (the centre of mass of the solid hull).
    pub fn volume_centroid(&self) -> (f64, DVec3) {
        let o = self.points.iter().copied().sum::<DVec3>() / self.points.len() as f64;
        let (mut vol, mut c) = (0.0, DVec3::ZERO);
        for t in &self.triangles {
            let [a, b, d] = t.map(|i| self.points[i] - o);
            let v = a.dot(b.cross(d)) / 6.0;
            vol += v;
            c += v * (a + b + d) / 4.0;
        }
        (vol, o + c / vol)
    }
}

fn support_points(points: &[DVec3]) -> Vec<DVec3> {
    let dirs = crate::geometry::sphere::fibonacci_sphere(2562);
    let mut idx: Vec<usize> = dirs
        .iter()
        .chain(&[
            DVec3::X,
            -DVec3::X,
            DVec3::Y,
            -DVec3::Y,
            DVec3::Z,
            -DVec3::Z,
        ])
        .map(|d| {
            let mut best = 0;
            for (i, p) in points.iter().enumerate() {
                if p.dot(*d) > points[best].dot(*d) {
                    best = i;
                }
            }
            best
        })
        .collect();
    idx.sort_unstable();
    idx.dedup();
    idx.into_iter().map(|i| points[i]).collect()
}

/// The convex hull of `points`; `None` when they are (nearly) coplanar or fewer than 4.
pub fn convex_hull(points: &[DVec3]) -> Option<ConvexHull> {
    let pts = if points.len() > 64 {
        support_points(points)
    } else {
        points.to_vec()
    };
    if pts.len() < 4 {
        return None;
    }
    let scale = pts
        .iter()
        .map(|p| p.abs().max_element())
        .fold(0.0, f64::max)
        .max(1e-12);
    let eps = 1e-9 * scale;
    // Initial tetrahedron: two far-apart points, the farthest from their line, the farthest from that plane.
    let i0 = 0;
    let i1 = (0..pts.len()).max_by(|&a, &b| {
        (pts[a] - pts[i0])
            .length_squared()
            .total_cmp(&(pts[b] - pts[i0]).length_squared())
    })?;
    let line = (pts[i1] - pts[i0]).normalize_or_zero();
    let dist_line = |p: DVec3| (p - pts[i0]).reject_from_normalized(line).length();
    let i2 = (0..pts.len()).max_by(|&a, &b| dist_line(pts[a]).total_cmp(&dist_line(pts[b])))?;
    if dist_line(pts[i2]) <= eps {
        return None;
    }
    let n = (pts[i1] - pts[i0]).cross(pts[i2] - pts[i0]).normalize();
    let i3 = (0..pts.len()).max_by(|&a, &b| {
        n.dot(pts[a] - pts[i0])
            .abs()
            .total_cmp(&n.dot(pts[b] - pts[i0]).abs())
    })?;
    if n.dot(pts[i3] - pts[i0]).abs() <= eps {
        return None;
    }
    let mut tris: Vec<[usize; 3]> = vec![[i0, i1, i2], [i0, i2, i3], [i0, i3, i1], [i1, i3, i2]];
    let centre = (pts[i0] + pts[i1] + pts[i2] + pts[i3]) / 4.0;
    let orient = |t: &mut [usize; 3], pts: &[DVec3]| {
        let [a, b, c] = t.map(|i| pts[i]);
        if (b - a).cross(c - a).dot(a - centre) < 0.0 {
            t.swap(1, 2);
        }
    };
    for t in tris.iter_mut() {
        orient(t, &pts);
    }
    let above = |t: &[usize; 3], p: DVec3, pts: &[DVec3]| {
        let [a, b, c] = t.map(|i| pts[i]);
        let nn = (b - a).cross(c - a);
        let len = nn.length();
        len > 0.0 && nn.dot(p - a) / len > eps
    };
    for (pi, &p) in pts.iter().enumerate() {
        if [i0, i1, i2, i3].contains(&pi) {
            continue;
        }
        let visible: Vec<bool> = tris.iter().map(|t| above(t, p, &pts)).collect();
        if !visible.iter().any(|&v| v) {
            continue;
        }
        // Horizon: directed edges of visible faces whose reverse belongs to no visible face (an ordered
        // set, so that the hull, and every draw made from it, does not depend on hashing).
        let mut edges = std::collections::BTreeSet::new();
        for (t, &v) in tris.iter().zip(&visible) {
            if v {
                for k in 0..3 {
                    edges.insert((t[k], t[(k + 1) % 3]));
                }
            }
        }
        let horizon: Vec<(usize, usize)> = edges
            .iter()
            .copied()
            .filter(|&(a, b)| !edges.contains(&(b, a)))
            .collect();
        let mut kept: Vec<[usize; 3]> = tris
            .iter()
            .zip(&visible)
            .filter(|(_, &v)| !v)
            .map(|(t, _)| *t)
            .collect();
        for (a, b) in horizon {
            kept.push([a, b, pi]);
        }
        tris = kept;
    }
    // Keep only the points used.
    let mut map = vec![usize::MAX; pts.len()];
    let mut points = Vec::new();
    for t in &tris {
        for &i in t {
            if map[i] == usize::MAX {
                map[i] = points.len();
                points.push(pts[i]);
            }
        }
    }
    let mut triangles: Vec<[usize; 3]> = tris.iter().map(|t| t.map(|i| map[i])).collect();
    triangles.sort_unstable();
    Some(ConvexHull { points, triangles })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_a_cube_with_inner_points() {
        let mut pts = Vec::new();
        for c in 0..8 {
            pts.push(DVec3::new(
                if c & 1 == 0 { -1.0 } else { 1.0 },
                if c & 2 == 0 { -2.0 } else { 2.0 },
                if c & 4 == 0 { -3.0 } else { 3.0 },
            ));
        }
        for i in 0..200 {
            let f = i as f64 / 200.0;
            pts.push(DVec3::new(
                0.9 * (f * 7.0).sin(),
                1.8 * (f * 5.0).cos(),
                2.7 * (2.0 * f - 1.0),
            ));
        }
        let h = convex_hull(&pts).unwrap();
        assert_eq!(h.points.len(), 8);
        assert_eq!(h.triangles.len(), 12);
        let (vol, c) = h.volume_centroid();
        assert!((vol - 48.0).abs() < 1e-9, "{vol}");
        assert!(c.length() < 1e-9);
        // Every input point is inside every face plane.
        for t in 0..h.triangles.len() {
            let (n, d) = h.plane(t);
            for p in &pts {
                assert!(n.dot(*p) <= d + 1e-9);
            }
        }
        assert!(convex_hull(&pts[..3]).is_none());
    }
}
