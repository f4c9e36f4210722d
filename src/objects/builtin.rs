//! Built-in procedural objects with exact symmetries: the embedded default for the demo and the core tests;
//! and the ground plane's geometry ([`plane_mesh`]).
//!
//! | id | name   | shape                                   | symmetry                                   |
//! |----|--------|-----------------------------------------|--------------------------------------------|
//! | 1  | mug    | cup with a handle (non-convex)          | none                                       |
//! | 2  | can    | cylinder with a recessed lid            | continuous about z                         |
//! | 3  | brick  | 80 x 50 x 30 mm box                     | discrete: 180° about x, y and z            |
//! | 4  | sphere | icosphere, r = 40 mm                    | SO(3): continuous about z and y            |
//! | 5  | rock   | lumpy, irregular blob                   | none                                       |
//! | 6  | spool  | flanged cylinder                        | continuous about z + discrete 180° about x |

use super::mesh::Mesh;
use super::model_info::ModelInfo;
use crate::geometry::{ContinuousSymmetry, DiscreteSymmetry, Symmetries};
use glam::{DMat3, DVec3};
use std::f64::consts::PI;

/// The built-in objects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Builtin {
    Mug,
    Can,
    Brick,
    Sphere,
    Rock,
    Spool,
}

impl Builtin {
    pub const ALL: [Builtin; 6] = [
        Builtin::Mug,
        Builtin::Can,
        Builtin::Brick,
        Builtin::Sphere,
        Builtin::Rock,
        Builtin::Spool,
    ];

    pub const fn id(self) -> u32 {
        match self {
            Builtin::Mug => 1,
            Builtin::Can => 2,
            Builtin::Brick => 3,
            Builtin::Sphere => 4,
            Builtin::Rock => 5,
            Builtin::Spool => 6,
        }
    }

    pub const fn name(self) -> &'static str {
        match self {
            Builtin::Mug => "mug",
            Builtin::Can => "can",
            Builtin::Brick => "brick",
            Builtin::Sphere => "sphere",
            Builtin::Rock => "rock",
            Builtin::Spool => "spool",
        }
    }

    pub fn from_name(name: &str) -> Option<Builtin> {
        Builtin::ALL.into_iter().find(|b| b.name() == name)
    }

    pub fn from_id(id: u32) -> Option<Builtin> {
        Builtin::ALL.into_iter().find(|b| b.id() == id)
    }

    /// The mesh, in millimetres, with analytic normals where the surface is smooth.
    pub fn mesh(self) -> Mesh {
        let (mut mesh, color) = match self {
            Builtin::Mug => (mug(), [0.85, 0.32, 0.18, 1.0]),
            Builtin::Can => (
                lathe(
                    &[
                        (0.0, -60.0),
                        (33.0, -60.0),
                        (33.0, 54.0),
                        (31.0, 60.0),
                        (27.0, 60.0),
                        (27.0, 57.0),
                        (0.0, 57.0),
                    ],
                    64,
                    6.0,
                ),
                [0.75, 0.1, 0.12, 1.0],
            ),
            Builtin::Brick => (
                brick(DVec3::new(40.0, 25.0, 15.0), 10),
                [0.7, 0.45, 0.3, 1.0],
            ),
            Builtin::Sphere => {
                let mut m = icosphere(3);
                for p in &mut m.positions {
                    *p *= 40.0;
                }
                (m, [0.2, 0.4, 0.8, 1.0])
            }
            Builtin::Rock => (rock(), [0.5, 0.5, 0.45, 1.0]),
            Builtin::Spool => (
                lathe(
                    &[
                        (0.0, -40.0),
                        (30.0, -40.0),
                        (30.0, -32.0),
                        (15.0, -32.0),
                        (15.0, 32.0),
                        (30.0, 32.0),
                        (30.0, 40.0),
                        (0.0, 40.0),
                    ],
                    64,
                    6.0,
                ),
                [0.9, 0.8, 0.3, 1.0],
            ),
        };
        mesh.colors = Some(vec![color; mesh.positions.len()]);
        orient_triangles_to_normals(&mut mesh);
        mesh.finish(std::path::Path::new(self.name()))
            .expect("built-in meshes are valid");
        mesh
    }

    /// Exact symmetries of the built-in shape.
    pub fn symmetries(self) -> Symmetries {
        let half_turn = |axis: DVec3| DiscreteSymmetry {
            r: DMat3::from_axis_angle(axis, PI),
            t: DVec3::ZERO,
        };
        let z_axis = ContinuousSymmetry {
            axis: DVec3::Z,
            offset: DVec3::ZERO,
        };
        match self {
            Builtin::Mug | Builtin::Rock => Symmetries::none(),
            Builtin::Can => Symmetries {
                discrete: vec![],
                continuous: vec![z_axis],
            },
            Builtin::Brick => Symmetries {
                discrete: vec![
                    half_turn(DVec3::X),
                    half_turn(DVec3::Y),
                    half_turn(DVec3::Z),
                ],
                continuous: vec![],
            },
            Builtin::Sphere => Symmetries {
                discrete: vec![],
                continuous: vec![
                    z_axis,
                    ContinuousSymmetry {
                        axis: DVec3::Y,
                        offset: DVec3::ZERO,
                    },
                ],
            },
            Builtin::Spool => Symmetries {
                discrete: vec![half_turn(DVec3::X)],
                continuous: vec![z_axis],
            },
        }
    }

    /// Model info computed from the mesh, with the exact symmetries.
    pub fn model_info(self, mesh: &Mesh) -> ModelInfo {
        let mut info = ModelInfo::compute(&mesh.positions);
        info.symmetries = self.symmetries();
        info
    }
}

/// Flips triangles whose geometric normal disagrees with their vertices' normals.
fn orient_triangles_to_normals(mesh: &mut Mesh) {
    if mesh.normals.len() != mesh.positions.len() {
        return;
    }
    for t in &mut mesh.triangles {
        let [a, b, c] = t.map(|i| i as usize);
        let g =
            (mesh.positions[b] - mesh.positions[a]).cross(mesh.positions[c] - mesh.positions[a]);
        let n = mesh.normals[a] + mesh.normals[b] + mesh.normals[c];
        if g.dot(n) < 0.0 {
            t.swap(1, 2);
        }
    }
}

/// A surface of revolution about z from a profile of (radius, z) points, `segments` around. Each profile
/// segment gets its own rings (sharp creases keep their normals), subdivided every `step` mm. The
/// normal of a segment (dr, dz) is (dz, -dr) in the (r, z) plane: traverse the profile bottom → top.
pub(crate) fn lathe(profile: &[(f64, f64)], segments: usize, step: f64) -> Mesh {
    let mut m = Mesh::default();
    for w in profile.windows(2) {
        let ((r0, z0), (r1, z1)) = (w[0], w[1]);
        let (dr, dz) = (r1 - r0, z1 - z0);
        let len = (dr * dr + dz * dz).sqrt();
        let (nr, nz) = (dz / len, -dr / len);
        let rings = ((len / step).ceil() as usize).max(1);
        let first = m.positions.len() as u32;
        for k in 0..=rings {
            let s = k as f64 / rings as f64;
            let (r, z) = (r0 + s * dr, z0 + s * dz);
            for j in 0..segments {
                let phi = 2.0 * PI * j as f64 / segments as f64;
                let (sn, cs) = phi.sin_cos();
                m.positions.push(DVec3::new(r * cs, r * sn, z));
                m.normals.push(DVec3::new(nr * cs, nr * sn, nz));
            }
        }
        let s = segments as u32;
        for k in 0..rings as u32 {
            for j in 0..s {
                let a0 = first + k * s + j;
                let a1 = first + k * s + (j + 1) % s;
                let b0 = a0 + s;
                let b1 = a1 + s;
                m.triangles.push([a0, a1, b1]);
                m.triangles.push([a0, b1, b0]);
            }
        }
    }
    m
}

/// A box with half extents `h`, each face a (n+1) x (n+1) grid of its own vertices.
fn brick(h: DVec3, n: usize) -> Mesh {
    let mut m = Mesh::default();
    for axis in 0..3 {
        for sign in [-1.0, 1.0] {
            let mut normal = DVec3::ZERO;
            normal[axis] = sign;
            let (ua, va) = ((axis + 1) % 3, (axis + 2) % 3);
            let first = m.positions.len() as u32;
            for i in 0..=n {
                for j in 0..=n {
                    let mut p = DVec3::ZERO;
                    p[axis] = sign * h[axis];
                    p[ua] = h[ua] * (2.0 * i as f64 / n as f64 - 1.0);
                    p[va] = h[va] * (2.0 * j as f64 / n as f64 - 1.0);
                    m.positions.push(p);
                    m.normals.push(normal);
                }
            }
            let w = n as u32 + 1;
            for i in 0..n as u32 {
                for j in 0..n as u32 {
                    let a = first + i * w + j;
                    m.triangles.push([a, a + w, a + w + 1]);
                    m.triangles.push([a, a + w + 1, a + 1]);
                }
            }
        }
    }
    m
}

/// A unit icosphere with `levels` subdivisions (normals = positions).
pub fn icosphere(levels: usize) -> Mesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut pos: Vec<DVec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| DVec3::new(x, y, z).normalize())
    .collect();
    let mut tris: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid = std::collections::HashMap::new();
        let mut next = Vec::with_capacity(tris.len() * 4);
        let mut midpoint = |a: u32, b: u32, pos: &mut Vec<DVec3>| -> u32 {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                pos.push(((pos[a as usize] + pos[b as usize]) * 0.5).normalize());
                pos.len() as u32 - 1
            })
        };
        for [a, b, c] in tris {
            let ab = midpoint(a, b, &mut pos);
            let bc = midpoint(b, c, &mut pos);
            let ca = midpoint(c, a, &mut pos);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        tris = next;
    }
    Mesh {
        normals: pos.clone(),
        positions: pos,
        triangles: tris,
        ..Mesh::default()
    }
}

/// A lumpy, asymmetric blob: an icosphere displaced by a smooth, non-symmetric radius field.
fn rock() -> Mesh {
    let mut m = icosphere(3);
    for p in &mut m.positions {
        let d = *p;
        let f = 0.28 * (3.0 * d.z + 1.0).sin()
            + 0.22 * (2.0 * d.x + 0.5).cos() * d.y
            + 0.18 * d.x * d.y
            + 0.12 * (5.0 * d.y - 0.3).sin();
        *p = d * 38.0 * (1.0 + f) * DVec3::new(1.15, 0.85, 1.0);
    }
    m.normals.clear(); // computed (area-weighted) by `finish`
    m
}

/// A mug: a lathed cup (outer wall, rim, inner wall, inner bottom) and a tube handle on the +x side.
fn mug() -> Mesh {
    let (r, h, wall, floor) = (40.0, 95.0, 4.0, 6.0);
    let z0 = -h / 2.0;
    let mut m = lathe(
        &[
            (0.0, z0),
            (r, z0),
            (r, z0 + h),
            (r - wall, z0 + h),
            (r - wall, z0 + floor),
            (0.0, z0 + floor),
        ],
        64,
        6.0,
    );
    // Handle: a tube of radius 6 along an arc of radius 26 about (r, 0, 0) in the x-z plane.
    let (ra, rt) = (26.0, 6.0);
    let centre = DVec3::new(r, 0.0, 0.0);
    let (na, nb) = (32usize, 16usize);
    let (a0, a1) = (-0.5 * PI - 0.12, 0.5 * PI + 0.12);
    let first = m.positions.len() as u32;
    for i in 0..=na {
        let a = a0 + (a1 - a0) * i as f64 / na as f64;
        let n1 = DVec3::new(a.cos(), 0.0, a.sin());
        let path = centre + ra * n1;
        for j in 0..nb {
            let b = 2.0 * PI * j as f64 / nb as f64;
            let n = b.cos() * n1 + b.sin() * DVec3::Y;
            m.positions.push(path + rt * n);
            m.normals.push(n);
        }
    }
    let s = nb as u32;
    for i in 0..na as u32 {
        for j in 0..s {
            let a = first + i * s + j;
            let b = first + i * s + (j + 1) % s;
            m.triangles.push([a, b, b + s]);
            m.triangles.push([a, b + s, a + s]);
        }
    }
    m
}

/// The ground plane: a square of half-size `half` mm at z = 0, normal +z.
pub fn plane_mesh(half: f64) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    (
        vec![
            DVec3::new(-half, -half, 0.0),
            DVec3::new(half, -half, 0.0),
            DVec3::new(half, half, 0.0),
            DVec3::new(-half, half, 0.0),
        ],
        vec![[0, 1, 2], [0, 2, 3]],
    )
}

/// A torus about z: a tube of radius `tube` around a circle of radius `ring` (mm), `na` segments
/// around the ring and `nb` around the tube. For tests: a closed mesh with a hole a hull would fill.
#[cfg(test)]
pub(crate) fn torus(ring: f64, tube: f64, na: usize, nb: usize) -> Mesh {
    let mut m = Mesh::default();
    for i in 0..na {
        let a = 2.0 * PI * i as f64 / na as f64;
        let radial = DVec3::new(a.cos(), a.sin(), 0.0);
        for j in 0..nb {
            let b = 2.0 * PI * j as f64 / nb as f64;
            let n = b.cos() * radial + b.sin() * DVec3::Z;
            m.positions.push(ring * radial + tube * n);
            m.normals.push(n);
        }
    }
    let (sa, sb) = (na as u32, nb as u32);
    for i in 0..sa {
        for j in 0..sb {
            let a = i * sb + j;
            let b = i * sb + (j + 1) % sb;
            let c = ((i + 1) % sa) * sb + (j + 1) % sb;
            let d = ((i + 1) % sa) * sb + j;
            m.triangles.push([a, d, c]);
            m.triangles.push([a, c, b]);
        }
    }
    orient_triangles_to_normals(&mut m);
    m
}

/// A bowl (closed: outer wall, rim, inner wall, inner bottom) of outer radius `r` and height `h` (mm)
/// with walls `wall` thick. For tests: a concave support a hull would cover with a lid.
#[cfg(test)]
pub(crate) fn bowl(r: f64, h: f64, wall: f64) -> Mesh {
    let foot = 0.45 * r;
    let mut m = lathe(
        &[
            (0.0, 0.0),
            (foot, 0.0),
            (r, h),
            (r - wall, h),
            (foot - wall, wall),
            (0.0, wall),
        ],
        48,
        5.0,
    );
    orient_triangles_to_normals(&mut m);
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn meshes_are_valid_and_outward() {
        for b in Builtin::ALL {
            let m = b.mesh();
            assert!(
                m.positions.len() >= 600,
                "{} has {} vertices",
                b.name(),
                m.positions.len()
            );
            // Triangle winding agrees with the normals (checked after orientation).
            let bad = m
                .triangles
                .iter()
                .filter(|t| {
                    let [a, bb, c] = t.map(|i| i as usize);
                    let g =
                        (m.positions[bb] - m.positions[a]).cross(m.positions[c] - m.positions[a]);
                    g.dot(m.normals[a] + m.normals[bb] + m.normals[c]) < 0.0
                })
                .count();
            assert_eq!(bad, 0, "{}", b.name());
            for n in &m.normals {
                assert!((n.length() - 1.0).abs() < 1e-9, "{}", b.name());
            }
        }
    }

    #[test]
    fn symmetries_map_the_vertex_set_onto_itself() {
        for b in [
            Builtin::Brick,
            Builtin::Spool,
            Builtin::Can,
            Builtin::Sphere,
        ] {
            let m = b.mesh();
            let syms = b.symmetries();
            let mut checks: Vec<DiscreteSymmetry> = syms.discrete.clone();
            // Continuous symmetries: the lathe's own angular step is an exact symmetry of the vertex set.
            for c in &syms.continuous {
                if b != Builtin::Sphere {
                    checks.push(c.at_angle(2.0 * PI / 64.0));
                }
            }
            for s in checks {
                for p in &m.positions {
                    let q = s.r * *p + s.t;
                    let nearest = m
                        .positions
                        .iter()
                        .map(|x| (*x - q).length())
                        .fold(f64::INFINITY, f64::min);
                    assert!(
                        nearest < 1e-9,
                        "{}: {p} maps to {q}, nearest {nearest}",
                        b.name()
                    );
                }
            }
        }
    }
}
