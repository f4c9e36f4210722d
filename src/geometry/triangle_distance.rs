//! The point of a triangle nearest a given point.

use glam::DVec3;

/// The point of the triangle `abc` nearest `p`, by Voronoi regions (Ericson, *Real-Time Collision
/// Detection*, 5.1.5).
pub fn closest_point_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return b + (c - b) * w;
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against a brute force over a fine grid of the triangle's barycentric coordinates, for points
    /// in every Voronoi region (over the face, beyond each edge, beyond each corner).
    #[test]
    fn the_nearest_point_is_no_farther_than_any_point_of_the_triangle() {
        let (a, b, c) = (
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(4.0, 0.5, 0.2),
            DVec3::new(1.0, 3.0, -0.4),
        );
        let n = 200;
        let grid: Vec<DVec3> = (0..=n)
            .flat_map(|i| (0..=n - i).map(move |j| (i, j)))
            .map(|(i, j)| {
                let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                a + (b - a) * u + (c - a) * v
            })
            .collect();
        for p in [
            DVec3::new(1.5, 1.0, 2.0),
            DVec3::new(-1.0, -1.0, 0.0),
            DVec3::new(6.0, 0.0, 1.0),
            DVec3::new(1.0, 5.0, 0.0),
            DVec3::new(2.0, -2.0, -1.0),
            DVec3::new(3.5, 2.5, 0.0),
            DVec3::new(-2.0, 1.5, 0.5),
        ] {
            let q = closest_point_on_triangle(p, a, b, c);
            let brute = grid
                .iter()
                .map(|g| (*g - p).length())
                .fold(f64::INFINITY, f64::min);
            let got = (q - p).length();
            assert!(got <= brute + 1e-12, "{p:?}: {got} > {brute}");
            assert!(
                brute - got < 0.03,
                "{p:?}: {got} far below the grid's {brute}"
            );
            // q lies on the triangle: its barycentric coordinates are in [0, 1].
            let n = (b - a).cross(c - a);
            assert!((q - a).dot(n).abs() < 1e-9);
        }
    }
}
