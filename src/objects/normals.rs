//! Vertex normals for meshes that have none.

use glam::DVec3;

/// Area-weighted vertex normals: the sum of the (unnormalised) cross products of incident triangles,
/// normalised. Vertices on no triangle get a zero normal.
pub fn area_weighted_vertex_normals(positions: &[DVec3], triangles: &[[u32; 3]]) -> Vec<DVec3> {
    let mut acc = vec![DVec3::ZERO; positions.len()];
    for &[a, b, c] in triangles {
        let (pa, pb, pc) = (
            positions[a as usize],
            positions[b as usize],
            positions[c as usize],
        );
        // |cross| is twice the area, so this weights each face by its area.
        let n = (pb - pa).cross(pc - pa);
        acc[a as usize] += n;
        acc[b as usize] += n;
        acc[c as usize] += n;
    }
    acc.into_iter()
        .map(|n| {
            let l = n.length();
            if l > 0.0 {
                n / l
            } else {
                DVec3::ZERO
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_by_area() {
        // Vertex 0 is shared by a large triangle facing +z and a small one facing +x.
        let p = vec![
            DVec3::ZERO,
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(0.0, 2.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
            DVec3::new(0.0, 0.0, 1.0),
        ];
        let n = area_weighted_vertex_normals(&p, &[[0, 1, 2], [0, 3, 4]]);
        // Areas 2 and 0.5: normal ∝ (0.5*2, 0, 2*2)/2 → (1, 0, 4) normalised.
        let expected = DVec3::new(1.0, 0.0, 4.0).normalize();
        assert!((n[0] - expected).length() < 1e-12, "{}", n[0]);
        assert!((n[1] - DVec3::Z).length() < 1e-12);
        assert!((n[4] - DVec3::X).length() < 1e-12);
    }
}
