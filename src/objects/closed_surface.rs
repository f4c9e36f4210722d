//! Whether a mesh is a closed, consistently oriented surface, and which way its triangles face: what
//! decides if a renderer may cull back faces without changing the image.

use glam::DVec3;
use std::collections::HashMap;

/// Which side of a closed surface its counter-clockwise triangles face.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SurfaceOrientation {
    /// Counter-clockwise seen from outside (positive enclosed volume): the usual convention.
    Outward,
    /// Counter-clockwise seen from inside (the mesh is inside out).
    Inward,
}

/// The orientation of a closed surface, or `None` when the mesh is not one: after welding vertices at
/// identical positions, every directed edge must occur exactly once and its reverse exactly once (each
/// edge between two triangles that traverse it in opposite directions), no triangle may be degenerate,
/// and every connected component must enclose a volume (divergence theorem) clearly away from zero, all
/// of the same sign. A mesh with one part inside out is therefore not one surface of one orientation.
///
/// For such a surface seen from outside every part, the first surface a viewing ray meets is one it
/// enters, so it is front-facing, and culling back faces leaves the image unchanged. That assumes the
/// surface does not intersect itself so as to turn a region inside out, and that the camera and its near
/// plane are outside the solid (true of the scenes `render` samples, whose objects are far from the camera).
pub fn closed_orientation(
    positions: &[DVec3],
    triangles: &[[u32; 3]],
) -> Option<SurfaceOrientation> {
    if triangles.is_empty() {
        return None;
    }
    // Weld: every vertex to the first at the same position (`+ 0.0` makes -0 and +0 one key).
    let mut first: HashMap<[u64; 3], u32> = HashMap::with_capacity(positions.len());
    let weld: Vec<u32> = positions
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let key = p.to_array().map(|x| (x + 0.0).to_bits());
            *first.entry(key).or_insert(i as u32)
        })
        .collect();
    let mut edges: HashMap<(u32, u32), u32> = HashMap::with_capacity(3 * triangles.len());
    let mut parts = Components::new(positions.len());
    let mut welded = Vec::with_capacity(triangles.len());
    for t in triangles {
        let [a, b, c] = t.map(|i| weld.get(i as usize).copied());
        let (Some(a), Some(b), Some(c)) = (a, b, c) else {
            return None;
        };
        if a == b || b == c || a == c {
            return None;
        }
        for e in [(a, b), (b, c), (c, a)] {
            let n = edges.entry(e).or_insert(0);
            *n += 1;
            if *n > 1 {
                return None;
            }
        }
        parts.join(a, b);
        parts.join(b, c);
        welded.push([a, b, c]);
    }
    if edges.keys().any(|&(a, b)| !edges.contains_key(&(b, a))) {
        return None;
    }
    // Per component: six times the signed volume, and the sum of its terms' magnitudes (its rounding
    // scale).
    let mut volume: HashMap<u32, (f64, f64)> = HashMap::new();
    for [a, b, c] in welded {
        let [pa, pb, pc] = [a, b, c].map(|i| positions[i as usize]);
        let term = pa.dot(pb.cross(pc));
        let v = volume.entry(parts.root(a)).or_insert((0.0, 0.0));
        v.0 += term;
        v.1 += term.abs();
    }
    let mut sign = 0.0;
    for (v, scale) in volume.values() {
        if v.abs() <= 1e-9 * scale {
            return None;
        }
        if sign * v < 0.0 {
            return None;
        }
        sign = v.signum();
    }
    Some(if sign > 0.0 {
        SurfaceOrientation::Outward
    } else {
        SurfaceOrientation::Inward
    })
}

/// Connected components of vertices (union-find with path halving).
struct Components {
    parent: Vec<u32>,
}

impl Components {
    fn new(n: usize) -> Components {
        Components {
            parent: (0..n as u32).collect(),
        }
    }

    fn root(&mut self, mut i: u32) -> u32 {
        while self.parent[i as usize] != i {
            let up = self.parent[self.parent[i as usize] as usize];
            self.parent[i as usize] = up;
            i = up;
        }
        i
    }

    fn join(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.root(a), self.root(b));
        if ra != rb {
            self.parent[ra.max(rb) as usize] = ra.min(rb);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::Builtin;

    /// A unit cube with outward counter-clockwise faces, its 8 corners shared.
    fn cube() -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let p: Vec<DVec3> = (0..8)
            .map(|i| DVec3::new((i & 1) as f64, (i >> 1 & 1) as f64, (i >> 2 & 1) as f64))
            .collect();
        let quads = [
            [0, 2, 3, 1], // z = 0, seen from -z
            [4, 5, 7, 6], // z = 1
            [0, 1, 5, 4], // y = 0
            [2, 6, 7, 3], // y = 1
            [0, 4, 6, 2], // x = 0
            [1, 3, 7, 5], // x = 1
        ];
        let t = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        (p, t)
    }

    #[test]
    fn a_cube_is_outward_and_inside_out_when_flipped() {
        let (p, t) = cube();
        assert_eq!(
            closed_orientation(&p, &t),
            Some(SurfaceOrientation::Outward)
        );
        let flipped: Vec<[u32; 3]> = t.iter().map(|&[a, b, c]| [a, c, b]).collect();
        assert_eq!(
            closed_orientation(&p, &flipped),
            Some(SurfaceOrientation::Inward)
        );
    }

    #[test]
    fn open_inconsistent_or_nonmanifold_meshes_are_not_closed() {
        let (p, t) = cube();
        // A missing face: open.
        assert_eq!(closed_orientation(&p, &t[..11]), None);
        // One triangle wound the wrong way: inconsistent.
        let mut bad = t.clone();
        bad[3] = [bad[3][0], bad[3][2], bad[3][1]];
        assert_eq!(closed_orientation(&p, &bad), None);
        // A triangle twice: an edge used by more than two triangles.
        let mut twice = t.clone();
        twice.push(t[0]);
        assert_eq!(closed_orientation(&p, &twice), None);
        // Degenerate and out-of-range triangles.
        assert_eq!(closed_orientation(&p, &[[0, 0, 1]]), None);
        assert_eq!(closed_orientation(&p, &[[0, 1, 99]]), None);
        assert_eq!(closed_orientation(&p, &[]), None);
    }

    /// Two cubes, one of them inside out: each part is closed, the total volume is positive, but the
    /// parts disagree, so the mesh is not one orientation (culling would show the inverted cube's inside).
    #[test]
    fn parts_of_opposite_orientation_are_not_one_surface() {
        let (p, t) = cube();
        let big: Vec<DVec3> = p.iter().map(|v| 3.0 * *v + DVec3::X * 10.0).collect();
        let mut q = p.clone();
        q.extend(&big);
        let n = p.len() as u32;
        let both_out: Vec<[u32; 3]> = t
            .iter()
            .copied()
            .chain(t.iter().map(|&[a, b, c]| [a + n, b + n, c + n]))
            .collect();
        assert_eq!(
            closed_orientation(&q, &both_out),
            Some(SurfaceOrientation::Outward)
        );
        let mixed: Vec<[u32; 3]> = t
            .iter()
            .map(|&[a, b, c]| [a, c, b])
            .chain(t.iter().map(|&[a, b, c]| [a + n, b + n, c + n]))
            .collect();
        assert_eq!(closed_orientation(&q, &mixed), None);
    }

    #[test]
    fn duplicated_seam_vertices_are_welded() {
        // Each face with its own four corners (as a mesh with per-face normals or uvs has).
        let (p, t) = cube();
        let mut q = Vec::new();
        let mut u = Vec::new();
        for tri in &t {
            let base = q.len() as u32;
            q.extend(tri.iter().map(|&i| p[i as usize]));
            u.push([base, base + 1, base + 2]);
        }
        assert_eq!(
            closed_orientation(&q, &u),
            Some(SurfaceOrientation::Outward)
        );
    }

    /// The built-in objects are closed and outward, except the mug: its handle is a tube whose open ends
    /// sit inside the body wall.
    #[test]
    fn builtin_objects_are_closed_and_outward_but_the_mug() {
        for b in Builtin::ALL {
            let m = b.mesh();
            let want = (b != Builtin::Mug).then_some(SurfaceOrientation::Outward);
            assert_eq!(
                closed_orientation(&m.positions, &m.triangles),
                want,
                "{b:?}"
            );
        }
    }
}
