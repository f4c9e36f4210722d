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
    if points.len() > 64 {
        hull_of_all(&support_points(points))
    } else {
        hull_of_all(points)
    }
}

/// The 26 directions of a cube's faces, edges and corners.
pub(crate) fn cube_directions() -> impl Iterator<Item = DVec3> {
    (0..27).filter(|&k| k != 13).map(|k| {
        DVec3::new(
            (k % 3) as f64 - 1.0,
            ((k / 3) % 3) as f64 - 1.0,
            (k / 9) as f64 - 1.0,
        )
    })
}

/// The corners of a convex polytope that approximates the hull of `points` from inside to `tolerance`
/// (mm): no point lies more than `tolerance` outside any of its face planes. Built by farthest-point
/// insertion (quickhull's rule with a stop): from the extreme points along 26 directions, each round adds,
/// per face, the point farthest above it, until none is more than `tolerance` above. Points the polytope
/// holds (to `tolerance`) never come back, since it only grows.
///
/// A mesh's hull has a vertex wherever the mesh has one on it: a tessellated box's hull has hundreds, its
/// flat sides split into many faces. Only its 8 corners shape it; the others cost every support query
/// and leave contact generation (which clips at most four vertices of a face) a sliver of each side.
/// `None` when the points span no volume.
pub fn hull_corners(points: &[DVec3], tolerance: f64) -> Option<Vec<DVec3>> {
    let mut chosen: Vec<DVec3> = cube_directions()
        .map(|d| {
            points
                .iter()
                .copied()
                .max_by(|a, b| a.dot(d).total_cmp(&b.dot(d)))
                .unwrap_or(DVec3::ZERO)
        })
        .collect();
    chosen.sort_by(|a, b| {
        a.to_array()
            .partial_cmp(&b.to_array())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    chosen.dedup();
    // Points on a face are above it by rounding alone: never more than this.
    let scale = points
        .iter()
        .map(|p| p.abs().max_element())
        .fold(0.0, f64::max);
    let tolerance = tolerance.max(1e-9 * scale);
    let mut pending: Vec<DVec3> = points.to_vec();
    // Each round adds at least one point more than the tolerance outside, so it ends; the bound
    // only guards against a hull that drops what was added.
    for _ in 0..=points.len() {
        let hull = hull_of_all(&chosen)?;
        let planes: Vec<(DVec3, f64)> = (0..hull.triangles.len()).map(|t| hull.plane(t)).collect();
        // Per face, the farthest point above it (by more than the tolerance).
        let mut farthest: Vec<Option<(f64, DVec3)>> = vec![None; planes.len()];
        pending.retain(|p| {
            let (face, above) = planes
                .iter()
                .enumerate()
                .map(|(k, (n, d))| (k, n.dot(*p) - d))
                .fold((0, f64::MIN), |a, b| if b.1 > a.1 { b } else { a });
            if above <= tolerance {
                return false;
            }
            if farthest[face].is_none_or(|(best, _)| above > best) {
                farthest[face] = Some((above, *p));
            }
            true
        });
        let added: Vec<DVec3> = farthest.into_iter().flatten().map(|(_, p)| p).collect();
        if added.is_empty() {
            return Some(hull.points);
        }
        chosen = hull.points;
        chosen.extend(added);
    }
    hull_of_all(points).map(|h| h.points)
}

/// The convex hull of every one of `points` (no reduction to support points).
fn hull_of_all(pts: &[DVec3]) -> Option<ConvexHull> {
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
        orient(t, pts);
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
        let visible: Vec<bool> = tris.iter().map(|t| above(t, p, pts)).collect();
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

    /// Farthest-point insertion against an independent check: every point within the tolerance of
    /// every face plane of the corners' hull, the corners a subset of the points, a tessellated box
    /// down to its 8 corners, and with no tolerance the whole hull.
    #[test]
    fn hull_corners_hold_every_point_to_the_tolerance() {
        let mut pts = Vec::new();
        let n = 8;
        for i in 0..=n {
            for j in 0..=n {
                let (u, v) = (
                    2.0 * i as f64 / n as f64 - 1.0,
                    2.0 * j as f64 / n as f64 - 1.0,
                );
                for s in [-1.0, 1.0] {
                    pts.push(DVec3::new(40.0 * s, 25.0 * u, 15.0 * v));
                    pts.push(DVec3::new(40.0 * u, 25.0 * s, 15.0 * v));
                    pts.push(DVec3::new(40.0 * u, 25.0 * v, 15.0 * s));
                }
            }
        }
        let box_corners = hull_corners(&pts, 0.05).unwrap();
        assert_eq!(box_corners.len(), 8);
        assert!(box_corners
            .iter()
            .all(|c| (c.abs() - DVec3::new(40.0, 25.0, 15.0)).length() < 1e-12));
        // An ellipsoid's surface, 2000 points of a Fibonacci sphere stretched.
        let ellipsoid: Vec<DVec3> = crate::geometry::sphere::fibonacci_sphere(2000)
            .iter()
            .map(|d| *d * DVec3::new(50.0, 30.0, 20.0))
            .collect();
        let whole = hull_of_all(&ellipsoid).unwrap().points.len();
        for tolerance in [0.2, 1.0] {
            let c = hull_corners(&ellipsoid, tolerance).unwrap();
            assert!(c.iter().all(|p| ellipsoid.contains(p)));
            let h = hull_of_all(&c).unwrap();
            let worst = ellipsoid
                .iter()
                .map(|p| {
                    (0..h.triangles.len())
                        .map(|t| {
                            let (n, d) = h.plane(t);
                            n.dot(*p) - d
                        })
                        .fold(f64::MIN, f64::max)
                })
                .fold(f64::MIN, f64::max);
            assert!(worst <= tolerance, "{tolerance}: {worst}");
            assert!(c.len() < whole, "{tolerance}: {} of {whole}", c.len());
        }
        assert_eq!(hull_corners(&ellipsoid, 0.0).unwrap().len(), whole);
        assert!(hull_corners(&pts[..3], 0.05).is_none());
    }
}
