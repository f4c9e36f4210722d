//! Area-uniform surface samples of a mesh (the point sets the Chamfer distance of DESIGN section 11 is
//! taken between), from a seeded ChaCha8 stream so that reports are reproducible.

use super::mesh::Mesh;
use glam::DVec3;
use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Samples per side of the Chamfer distance (DESIGN section 11).
pub const CHAMFER_SAMPLES: usize = 10_000;

fn uniform(rng: &mut ChaCha8Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// `n` points uniformly distributed over the surface area of `mesh`: a triangle with probability
/// proportional to its area (inverse CDF), then a uniform point in it (`sqrt` barycentric warp).
/// Empty when the mesh has no area.
pub fn area_uniform_samples(mesh: &Mesh, n: usize, seed: u64) -> Vec<DVec3> {
    area_uniform_samples_on_faces(mesh, n, seed)
        .into_iter()
        .map(|(p, _)| p)
        .collect()
}

/// [`area_uniform_samples`] with the index (into `mesh.triangles`) of the triangle each point lies in:
/// the same points from the same seed, so the two functions agree point for point. A zero-area triangle
/// is never chosen unless it ends the list and the uniform draw rounds up to the total area.
pub fn area_uniform_samples_on_faces(mesh: &Mesh, n: usize, seed: u64) -> Vec<(DVec3, usize)> {
    let tri = |t: &[u32; 3]| t.map(|v| mesh.positions[v as usize]);
    let mut cdf = Vec::with_capacity(mesh.triangles.len());
    let mut total = 0.0;
    for t in &mesh.triangles {
        let [a, b, c] = tri(t);
        total += 0.5 * (b - a).cross(c - a).length();
        cdf.push(total);
    }
    if total.is_nan() || total <= 0.0 {
        return Vec::new();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let x = uniform(&mut rng) * total;
            let k = cdf.partition_point(|&c| c <= x).min(cdf.len() - 1);
            let [a, b, c] = tri(&mesh.triangles[k]);
            let (r1, r2) = (uniform(&mut rng).sqrt(), uniform(&mut rng));
            ((1.0 - r1) * a + r1 * (1.0 - r2) * b + r1 * r2 * c, k)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_lie_on_the_surface_in_proportion_to_area() {
        // Two squares in z = 0 and z = 10, the second 3x the area of the first.
        let mut m = Mesh::default();
        let sq = |m: &mut Mesh, s: f64, z: f64| {
            let b = m.positions.len() as u32;
            m.positions.extend([
                DVec3::new(0.0, 0.0, z),
                DVec3::new(s, 0.0, z),
                DVec3::new(s, s, z),
                DVec3::new(0.0, s, z),
            ]);
            m.triangles.extend([[b, b + 1, b + 2], [b, b + 2, b + 3]]);
        };
        sq(&mut m, 1.0, 0.0);
        sq(&mut m, 3f64.sqrt(), 10.0);
        let s = area_uniform_samples(&m, 20_000, 7);
        let top = s.iter().filter(|p| p.z > 5.0).count() as f64 / s.len() as f64;
        assert!((top - 0.75).abs() < 0.02, "{top}");
        assert!(s
            .iter()
            .all(|p| p.z.abs() < 1e-12 || (p.z - 10.0).abs() < 1e-12));
        // Uniform within a square: the mean is its centre.
        let low: Vec<&DVec3> = s.iter().filter(|p| p.z < 5.0).collect();
        let mean = low.iter().fold(DVec3::ZERO, |a, p| a + **p) / low.len() as f64;
        assert!((mean - DVec3::new(0.5, 0.5, 0.0)).length() < 0.02, "{mean}");
        assert_eq!(s, area_uniform_samples(&m, 20_000, 7));
        // The variant with faces gives the same points, each in the triangle it names.
        let f = area_uniform_samples_on_faces(&m, 20_000, 7);
        assert_eq!(f.iter().map(|(p, _)| *p).collect::<Vec<_>>(), s);
        for (p, k) in &f {
            // Barycentric coordinates in the face's plane: all three >= 0 and in the plane.
            let [a, b, c] = m.triangles[*k].map(|v| m.positions[v as usize]);
            let nrm = (b - a).cross(c - a);
            let w = [
                (c - b).cross(*p - b),
                (a - c).cross(*p - c),
                (b - a).cross(*p - a),
            ]
            .map(|e| e.dot(nrm) / nrm.length_squared());
            assert!(w.iter().all(|&x| x > -1e-12), "{p} not in face {k}: {w:?}");
            assert!(
                (*p - a).dot(nrm).abs() < 1e-9,
                "{p} not in the plane of face {k}"
            );
        }
        assert!(f.iter().any(|(_, k)| *k < 2) && f.iter().any(|(_, k)| *k >= 2));
    }
}
