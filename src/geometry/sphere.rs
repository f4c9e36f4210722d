//! Fibonacci-sphere directions (DESIGN sections 4 and 9).

use glam::DVec3;
use std::f64::consts::PI;

/// The `n` unit directions of the Fibonacci sphere: point `i` has polar angle `acos(1 - 2(i+0.5)/n)` and
/// azimuth `pi (1 + sqrt 5) (i + 0.5)`.
pub fn fibonacci_sphere(n: usize) -> Vec<DVec3> {
    let golden = PI * (1.0 + 5f64.sqrt());
    (0..n)
        .map(|i| {
            let k = i as f64 + 0.5;
            let polar = (1.0 - 2.0 * k / n as f64).acos();
            let az = golden * k;
            DVec3::new(polar.sin() * az.cos(), polar.sin() * az.sin(), polar.cos())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fibonacci_points_are_unit_and_balanced() {
        let pts = fibonacci_sphere(2562);
        assert_eq!(pts.len(), 2562);
        let mean = pts.iter().fold(DVec3::ZERO, |a, p| a + *p) / pts.len() as f64;
        assert!(mean.length() < 1e-3, "mean {mean}");
        for p in &pts {
            assert!((p.length() - 1.0).abs() < 1e-12);
        }
        // The first point sits near the north pole, the last near the south pole.
        assert!(pts[0].z > 0.999 && pts[2561].z < -0.999);
    }
}
