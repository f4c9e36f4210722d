//! Ray-triangle intersection in f64 (Möller–Trumbore, two-sided) and brute-force references.

use glam::DVec3;

/// The distance `t` along `dir` (not necessarily unit) at which the ray `origin + t dir` meets the triangle
/// `(a, b, c)`, if `t_min < t < t_max`. Two-sided; edges count as inside (barycentrics `>= 0`), so a ray
/// through a shared edge hits at least one of its triangles.
#[inline]
pub fn intersect_triangle(
    origin: DVec3,
    dir: DVec3,
    a: DVec3,
    b: DVec3,
    c: DVec3,
    t_min: f64,
    t_max: f64,
) -> Option<f64> {
    intersect_triangle_edges(origin, dir, a, b - a, c - a, t_min, t_max)
}

/// [`intersect_triangle`] for a triangle given as a corner and its two edges `e1 = b - a`, `e2 = c - a`
/// (the same arithmetic, so the same result bit for bit).
#[inline(always)]
pub fn intersect_triangle_edges(
    origin: DVec3,
    dir: DVec3,
    a: DVec3,
    e1: DVec3,
    e2: DVec3,
    t_min: f64,
    t_max: f64,
) -> Option<f64> {
    let p = dir.cross(e2);
    let det = e1.dot(p);
    if det == 0.0 {
        return None;
    }
    let inv = 1.0 / det;
    let s = origin - a;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = dir.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(q) * inv;
    (t > t_min && t < t_max).then_some(t)
}

/// The corners of triangle `t`.
#[inline]
fn corners(positions: &[DVec3], t: [u32; 3]) -> [DVec3; 3] {
    t.map(|i| positions[i as usize])
}

/// Whether any triangle meets the open segment `t_min < t < t_max` (brute force over all triangles).
pub fn occluded_brute_force(
    positions: &[DVec3],
    triangles: &[[u32; 3]],
    origin: DVec3,
    dir: DVec3,
    t_min: f64,
    t_max: f64,
) -> bool {
    triangles.iter().any(|&t| {
        let [a, b, c] = corners(positions, t);
        intersect_triangle(origin, dir, a, b, c, t_min, t_max).is_some()
    })
}

/// The closest hit `(t, triangle index)` with `t > t_min` (brute force; lowest index on exact ties).
pub fn closest_brute_force(
    positions: &[DVec3],
    triangles: &[[u32; 3]],
    origin: DVec3,
    dir: DVec3,
    t_min: f64,
) -> Option<(f64, u32)> {
    let mut best: Option<(f64, u32)> = None;
    for (i, &tri) in triangles.iter().enumerate() {
        let t_max = best.map_or(f64::INFINITY, |b| b.0);
        let [a, b, c] = corners(positions, tri);
        if let Some(t) = intersect_triangle(origin, dir, a, b, c, t_min, t_max) {
            best = Some((t, i as u32));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hits_inside_misses_outside_both_sides() {
        let (a, b, c) = (DVec3::ZERO, DVec3::X, DVec3::Y);
        let d = DVec3::new(0.0, 0.0, -2.0);
        let o = DVec3::new(0.25, 0.25, 1.0);
        assert_eq!(intersect_triangle(o, d, a, b, c, 0.0, 10.0), Some(0.5));
        // From the back side.
        assert_eq!(
            intersect_triangle(DVec3::new(0.25, 0.25, -1.0), -d, a, b, c, 0.0, 10.0),
            Some(0.5)
        );
        assert_eq!(
            intersect_triangle(DVec3::new(0.8, 0.8, 1.0), d, a, b, c, 0.0, 10.0),
            None
        );
        // Segment too short.
        assert_eq!(intersect_triangle(o, d, a, b, c, 0.0, 0.4), None);
    }
}
