//! Resting poses of a rigid object on a horizontal plane, from its convex hull: a hull facet is a resting
//! face when the centre of mass projects inside it; its probability is the solid angle the facet subtends
//! from the centre of mass (the chance a random drop lands on it), renormalised over the stable facets.

use super::hull::ConvexHull;
use glam::{DMat3, DQuat, DVec3};

/// A resting pose: `rotation` takes the model frame to a world frame with z up so that the facet faces
/// down (-z); the facet then lies at world height `-offset`, so translating by `+offset` in z puts it on
/// the plane z = 0 with the whole object above it.
#[derive(Debug, Clone, Copy)]
pub struct StablePose {
    pub rotation: DMat3,
    pub offset: f64,
    pub probability: f64,
}

/// Solid angle of triangle (a, b, c) seen from the origin (Van Oosterom & Strackee).
fn solid_angle(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let num = a.dot(b.cross(c));
    let den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    2.0 * num.atan2(den).abs()
}

fn inside_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3, n: DVec3) -> bool {
    let e = |u: DVec3, v: DVec3| (v - u).cross(p - u).dot(n);
    e(a, b) >= 0.0 && e(b, c) >= 0.0 && e(c, a) >= 0.0
}

/// The stable resting poses of a hull around centre of mass `com`, most probable first.
pub fn stable_poses(hull: &ConvexHull, com: DVec3) -> Vec<StablePose> {
    let scale = hull
        .points
        .iter()
        .map(|p| (*p - com).length())
        .fold(0.0, f64::max)
        .max(1e-12);
    // Group coplanar triangles into facets.
    let mut facets: Vec<(DVec3, f64, Vec<usize>)> = Vec::new();
    for t in 0..hull.triangles.len() {
        let (n, d) = hull.plane(t);
        match facets
            .iter_mut()
            .find(|f| f.0.dot(n) > 1.0 - 1e-9 && (f.1 - d).abs() < 1e-9 * scale)
        {
            Some(f) => f.2.push(t),
            None => facets.push((n, d, vec![t])),
        }
    }
    let mut poses = Vec::new();
    for (n, d, tris) in &facets {
        let q = com - (n.dot(com) - d) * *n;
        let tri = |t: usize| hull.triangles[t].map(|i| hull.points[i]);
        if !tris.iter().any(|&t| {
            let [a, b, c] = tri(t);
            inside_triangle(q, a, b, c, *n)
        }) {
            continue;
        }
        let omega: f64 = tris
            .iter()
            .map(|&t| {
                let [a, b, c] = tri(t);
                solid_angle(a - com, b - com, c - com)
            })
            .sum();
        let rotation = DMat3::from_quat(DQuat::from_rotation_arc(*n, -DVec3::Z));
        poses.push(StablePose {
            rotation,
            offset: *d,
            probability: omega,
        });
    }
    let total: f64 = poses.iter().map(|p| p.probability).sum();
    for p in &mut poses {
        p.probability /= total;
    }
    poses.sort_by(|a, b| b.probability.total_cmp(&a.probability));
    poses
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::hull::convex_hull;

    #[test]
    fn a_box_rests_on_its_six_faces_the_large_ones_most_often() {
        let mut pts = Vec::new();
        for c in 0..8 {
            pts.push(DVec3::new(
                if c & 1 == 0 { -1.0 } else { 1.0 },
                if c & 2 == 0 { -2.0 } else { 2.0 },
                if c & 4 == 0 { -4.0 } else { 4.0 },
            ));
        }
        let h = convex_hull(&pts).unwrap();
        let poses = stable_poses(&h, DVec3::ZERO);
        assert_eq!(poses.len(), 6);
        let total: f64 = poses.iter().map(|p| p.probability).sum();
        assert!((total - 1.0).abs() < 1e-12);
        // The two largest faces (4 x 2 at x = +-1, normal along x) are the likeliest.
        for p in &poses[..2] {
            assert!((p.offset - 1.0).abs() < 1e-12);
            let world_down_model = p.rotation.transpose() * -DVec3::Z;
            assert!(world_down_model.x.abs() > 1.0 - 1e-12);
        }
        // Resting: every hull point is at or above the plane after translating by the offset.
        for p in &poses {
            for x in &pts {
                assert!((p.rotation * *x).z + p.offset >= -1e-12);
            }
        }
    }

    #[test]
    fn a_leaning_prism_cannot_rest_on_its_narrow_overhanging_face() {
        // An obtuse triangle A(0,0) B(10,0) C(11,1) in the xz-plane, extruded 1 mm along y. Its centre of
        // mass (7, 0.5, 1/3) projects outside the narrow face BC, onto the other four faces.
        let mut pts = Vec::new();
        for y in [0.0, 1.0] {
            for (x, z) in [(0.0, 0.0), (10.0, 0.0), (11.0, 1.0)] {
                pts.push(DVec3::new(x, y, z));
            }
        }
        let h = convex_hull(&pts).unwrap();
        let (vol, com) = h.volume_centroid();
        assert!((vol - 5.0).abs() < 1e-9, "{vol}");
        assert!(
            (com - DVec3::new(7.0, 0.5, 1.0 / 3.0)).length() < 1e-9,
            "{com}"
        );
        let poses = stable_poses(&h, com);
        assert_eq!(poses.len(), 4);
        let bc_normal = DVec3::new(1.0, 0.0, -1.0).normalize();
        for p in &poses {
            let down = p.rotation.transpose() * -DVec3::Z;
            assert!(down.dot(bc_normal) < 0.99, "rests on BC");
        }
    }
}
