//! The room of `scene.placement: "room"`, as BlenderProc's BOP challenge scripts build theirs: a square
//! floor and four walls (open at the top) around the objects and every camera of the scene, an emissive
//! panel under the open top, and a point light at a random place inside. Sized from the scene's cameras
//! and objects, so that the walls enclose them all; textured like the floor (a material set or a
//! procedural texture per wall).

use super::rng::SceneRng;
use super::sample::PlaneTexture;
pub use crate::render::lighting::PointLight;
use glam::DVec3;

/// Texture coordinates of walls: one tile per this many mm (as the floor's).
pub const WALL_TILE_MM: f64 = 250.0;

/// One scene's room.
#[derive(Debug, Clone, PartialEq)]
pub struct Room {
    /// The walls stand at x = ±half_size and y = ±half_size (mm).
    pub half_size: f64,
    /// Their height (mm); the top is open.
    pub height: f64,
    /// Textures of the walls at +x, -x, +y, -y.
    pub walls: [PlaneTexture; 4],
    /// The emissive panel's half size (square, mm) and radiance, at `height` facing down.
    pub panel_half: f64,
    pub panel_radiance: [f32; 3],
    /// The panel's light and the random point light.
    pub lights: [PointLight; 2],
}

/// Room sizes relative to what they must enclose.
const MARGIN_MM: f64 = 150.0;

/// Samples the room of a scene whose cameras stand at `eyes` and whose objects lie within `extent` mm
/// of the origin: the walls stand beyond both by a random factor, the panel's light and a random point
/// light shine inside. `wall_texture` draws each wall's texture.
pub fn sample_room(
    rng: &mut SceneRng,
    eyes: &[DVec3],
    extent: f64,
    intensity: [f64; 2],
    mut wall_texture: impl FnMut(&mut SceneRng) -> PlaneTexture,
) -> Room {
    let reach = eyes
        .iter()
        .map(|e| e.x.abs().max(e.y.abs()))
        .fold(extent, f64::max);
    let top = eyes.iter().map(|e| e.z).fold(extent, f64::max);
    let half_size = reach * rng.range([1.1, 1.5]) + MARGIN_MM;
    let height = top * rng.range([1.1, 1.4]) + MARGIN_MM;
    let walls = [0; 4].map(|_| wall_texture(rng));
    let panel_half = half_size * rng.range([0.2, 0.4]);
    let warm = |rng: &mut SceneRng| {
        [
            1.0,
            rng.range([0.9, 1.0]) as f32,
            rng.range([0.8, 1.0]) as f32,
        ]
    };
    let panel_colour = warm(rng);
    // Irradiance at the floor's centre about the spec's key light intensity (per light).
    let e_panel = rng.range(intensity) as f32 * 0.5;
    let panel_radiance_scale = rng.range([1.0, 3.0]) as f32;
    let d_panel = (height / 1000.0) as f32;
    let panel = PointLight {
        position: DVec3::new(0.0, 0.0, height - 1.0),
        colour: panel_colour,
        intensity: e_panel * d_panel * d_panel,
        downward: true,
    };
    let p = DVec3::new(
        rng.range([-0.7, 0.7]) * half_size,
        rng.range([-0.7, 0.7]) * half_size,
        rng.range([0.5, 0.9]) * height,
    );
    let d_point = (p.length() / 1000.0) as f32;
    let point = PointLight {
        position: p,
        colour: warm(rng),
        intensity: rng.range(intensity) as f32 * 0.5 * d_point * d_point,
        downward: false,
    };
    Room {
        half_size,
        height,
        walls,
        panel_half,
        panel_radiance: panel_colour.map(|c| c * panel_radiance_scale),
        lights: [panel, point],
    }
}

/// A wall or panel mesh: positions, triangles, normals, texture coordinates.
pub struct RoomMesh {
    pub positions: Vec<DVec3>,
    pub triangles: Vec<[u32; 3]>,
    pub normals: Vec<DVec3>,
    pub uvs: Vec<[f32; 2]>,
}

impl Room {
    /// Whether `p` lies strictly inside the walls, above the floor and below the top.
    pub fn encloses(&self, p: DVec3) -> bool {
        p.x.abs() < self.half_size && p.y.abs() < self.half_size && p.z > 0.0 && p.z < self.height
    }

    /// Wall `k` (at +x, -x, +y, -y), facing into the room; u along the wall, v down from its top, one
    /// tile per [`WALL_TILE_MM`].
    pub fn wall(&self, k: usize) -> RoomMesh {
        let (h, z) = (self.half_size, self.height);
        // Corners along the wall (a, b) seen from inside, left to right, and the inward normal.
        let (a, b, n) = match k {
            0 => (DVec3::new(h, -h, 0.0), DVec3::new(h, h, 0.0), -DVec3::X),
            1 => (DVec3::new(-h, h, 0.0), DVec3::new(-h, -h, 0.0), DVec3::X),
            2 => (DVec3::new(h, h, 0.0), DVec3::new(-h, h, 0.0), -DVec3::Y),
            _ => (DVec3::new(-h, -h, 0.0), DVec3::new(h, -h, 0.0), DVec3::Y),
        };
        let up = DVec3::new(0.0, 0.0, z);
        let (u1, v1) = ((2.0 * h / WALL_TILE_MM) as f32, (z / WALL_TILE_MM) as f32);
        RoomMesh {
            positions: vec![a, b, b + up, a + up],
            // Counter-clockwise seen from inside (along -n).
            triangles: vec![[0, 2, 1], [0, 3, 2]],
            normals: vec![n; 4],
            uvs: vec![[0.0, v1], [u1, v1], [u1, 0.0], [0.0, 0.0]],
        }
    }

    /// The emissive panel: a square at the walls' top, facing down.
    pub fn panel(&self) -> RoomMesh {
        let (s, z) = (self.panel_half, self.height - 1.0);
        RoomMesh {
            positions: vec![
                DVec3::new(-s, -s, z),
                DVec3::new(s, -s, z),
                DVec3::new(s, s, z),
                DVec3::new(-s, s, z),
            ],
            triangles: vec![[0, 2, 1], [0, 3, 2]],
            normals: vec![-DVec3::Z; 4],
            uvs: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
        }
    }

    /// The camera-frame Z (mm) of the floor or a wall through each pixel's centre (0 where the ray
    /// leaves through the open top): the room's part of the depth image, row-major. Only pixels `p`
    /// with `want(p)` are computed; the others are 0.
    pub fn depth(
        &self,
        camera: &crate::geometry::Camera,
        world_to_camera: &crate::geometry::Pose,
        want: impl Fn(usize) -> bool,
    ) -> Vec<f32> {
        camera.ray_depth(world_to_camera, want, |eye, d| self.exit(eye, d))
    }

    /// The parameter at which the ray `eye + t d` (from inside) meets the floor or a wall below the
    /// top.
    fn exit(&self, eye: DVec3, d: DVec3) -> Option<f64> {
        let mut best = f64::INFINITY;
        for (axis, bound) in [
            (0, self.half_size),
            (0, -self.half_size),
            (1, self.half_size),
            (1, -self.half_size),
            (2, 0.0),
        ] {
            let (o, v) = (eye[axis], d[axis]);
            if v == 0.0 {
                continue;
            }
            let t = (bound - o) / v;
            if t > 0.0 && t < best {
                best = t;
            }
        }
        let hit = eye + best * d;
        (best.is_finite() && hit.z <= self.height).then_some(best)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Camera, Pose};

    fn room(rng: &mut SceneRng, eyes: &[DVec3]) -> Room {
        sample_room(rng, eyes, 120.0, [2.0, 4.0], |rng| {
            PlaneTexture::Procedural {
                seed: rng.next_u64(),
            }
        })
    }

    #[test]
    fn the_walls_enclose_every_camera_object_and_light() {
        for seed in 0..50u64 {
            let mut rng = SceneRng::new(seed, 0);
            let eyes: Vec<DVec3> = (0..5)
                .map(|_| {
                    let v = crate::scene::views::sample_view(
                        &mut rng,
                        DVec3::ZERO,
                        [450.0, 1000.0],
                        [5.0, 89.0],
                        [0.0, 0.0],
                    );
                    v.camera_centre_in_model()
                })
                .collect();
            let r = room(&mut rng, &eyes);
            for e in &eyes {
                assert!(r.encloses(*e), "seed {seed}: camera {e} outside {r:?}");
            }
            // The objects' bounding sphere (120 mm about the origin, on the floor).
            for p in [DVec3::new(120.0, 0.0, 1.0), DVec3::new(0.0, -120.0, 120.0)] {
                assert!(r.encloses(p));
            }
            for l in &r.lights {
                assert!(r.encloses(l.position), "{l:?}");
            }
        }
    }

    #[test]
    fn walls_face_inwards_and_the_depth_image_meets_them_where_a_ray_does() {
        let mut rng = SceneRng::new(3, 1);
        let r = room(&mut rng, &[DVec3::new(400.0, 300.0, 500.0)]);
        for k in 0..4 {
            let m = r.wall(k);
            let [a, b, c] = m.triangles[0].map(|i| m.positions[i as usize]);
            // The winding's normal agrees with the stored (inward) normal: towards the origin.
            let wn = (b - a).cross(c - a).normalize();
            assert!(wn.dot(m.normals[0]) > 0.99, "wall {k}");
            assert!(m.normals[0].dot(-a) > 0.0);
        }
        // A camera at the centre looking along +x, level: the middle pixel's depth is the wall's
        // distance; pixels looking up over the top see nothing.
        let cam = Camera {
            fx: 100.0,
            fy: 100.0,
            cx: 50.0,
            cy: 50.0,
            width: 100,
            height: 100,
        };
        let eye = DVec3::new(0.0, 0.0, r.height * 0.5);
        let view = Pose::look_at(eye, eye + DVec3::X, DVec3::Z);
        let depth = r.depth(&cam, &view, |_| true);
        assert!((depth[50 * 100 + 50] as f64 - r.half_size).abs() < 1e-3 * r.half_size);
        // The bottom row meets the floor or the wall, never nothing.
        assert!(depth[99 * 100..].iter().all(|&z| z > 0.0));
    }
}
