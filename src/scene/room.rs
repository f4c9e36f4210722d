//! The room of `scene.placement: "room"`, as BlenderProc's BOP challenge scripts build theirs: a square
//! floor and four walls (open at the top) around the objects and every camera of the scene, an emissive
//! panel under the open top, and a point light at a random place inside. Sized from the scene's cameras
//! and objects, so that the walls enclose them all; textured like the floor (a material set or a
//! procedural texture per wall).

use super::rng::SceneRng;
use super::sample::PlaneTexture;
use crate::geometry::camera::RayRow;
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
    /// The emissive panel's half size (square, mm), height (mm) and radiance, facing down.
    pub panel_half: f64,
    pub panel_height: f64,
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
        panel_height: height - 1.0,
        panel_radiance: panel_colour.map(|c| c * panel_radiance_scale),
        lights: [panel, point],
    }
}

/// A room given in BlenderProc's terms (`scene.room`): its size, and the ranges of its ceiling's
/// emission and its point light in Blender's units, with the factor into this renderer's units.
#[derive(Debug, Clone, PartialEq)]
pub struct RoomLighting {
    pub half_size: f64,
    pub ceiling_strength: [f64; 2],
    pub ceiling_colour: [f64; 2],
    /// Watts.
    pub point_energy: [f64; 2],
    pub point_colour: [f64; 2],
    /// The point light's distance range from the floor's centre (mm).
    pub point_shell_mm: [f64; 2],
    pub exposure: f64,
}

/// Samples a room as BlenderProc's BOP scripts build theirs: a square floor of `2 half_size`, walls as
/// high as the floor is wide, an emissive ceiling plane 1.5 times the floor's width at 2.5 times its
/// width above it (6 m at 10 m for the 4 m room) with strength S and colour c drawn per channel, and a
/// point light of power P on a shell about the floor's centre (elevation 5-89 degrees, any azimuth).
/// Radiance `S c` and radiant intensity `P c / (4 pi)`, times `exposure`; the panel shines as a
/// Lambertian point light of intensity `radiance x area` at its centre.
pub fn sample_room_lit(
    rng: &mut SceneRng,
    l: &RoomLighting,
    mut wall_texture: impl FnMut(&mut SceneRng) -> PlaneTexture,
) -> Room {
    let half_size = l.half_size;
    let height = 2.0 * half_size;
    let walls = [0; 4].map(|_| wall_texture(rng));
    let panel_half = 1.5 * half_size;
    let panel_height = 5.0 * half_size;
    let strength = rng.range(l.ceiling_strength);
    let colour = |rng: &mut SceneRng| [0; 3].map(|_| rng.range(l.ceiling_colour) as f32);
    let panel_colour = colour(rng);
    let radiance = (strength * l.exposure) as f32;
    let area_m2 = (2.0 * panel_half / 1000.0).powi(2);
    let panel = PointLight {
        position: DVec3::new(0.0, 0.0, panel_height),
        colour: panel_colour,
        intensity: radiance * area_m2 as f32,
        downward: true,
    };
    let energy = rng.range(l.point_energy);
    let point_colour = [0; 3].map(|_| rng.range(l.point_colour) as f32);
    let r = rng.range(l.point_shell_mm);
    let el = rng.range([5.0f64, 89.0]).to_radians();
    let az = rng.range([-180.0f64, 180.0]).to_radians();
    let point = PointLight {
        position: r * DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()),
        colour: point_colour,
        intensity: (energy / (4.0 * std::f64::consts::PI) * l.exposure) as f32,
        downward: false,
    };
    Room {
        half_size,
        height,
        walls,
        panel_half,
        panel_height,
        panel_radiance: panel_colour.map(|c| c * radiance),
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
        let (s, z) = (self.panel_half, self.panel_height);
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

    /// Writes into `out` (row-major) `depth` with every pixel whose `ids` entry is 0 replaced by the
    /// camera-frame Z (mm) of the floor or a wall through its centre (0 where the ray leaves through the
    /// open top): the room's part of the depth image.
    pub fn depth_where(
        &self,
        camera: &crate::geometry::Camera,
        world_to_camera: &crate::geometry::Pose,
        ids: &[u32],
        depth: &[f32],
        out: &mut [f32],
    ) {
        camera.ray_depth_where(world_to_camera, ids, depth, out, |rays, ids, depth, out| {
            room_exit_row(rays, self.half_size, self.height, ids, depth, out)
        })
    }
}

/// [`Room::depth_where`]'s row kernel: the parameter at which each ray (from inside) meets the floor or
/// a wall below the top (`height`). Branch-free, so the loop vectorises: a zero direction component
/// gives an infinite or NaN `t`, which the comparisons reject, as skipping that plane would.
#[inline(always)]
fn room_exit_row_body(
    rays: RayRow<'_>,
    half_size: f64,
    height: f64,
    ids: &[u32],
    depth: &[f32],
    out: &mut [f32],
) {
    let n = out.len();
    let (ids, depth, rays) = (&ids[..n], &depth[..n], rays.first(n));
    let e = rays.centre;
    for i in 0..n {
        let d = rays.ray(i);
        let mut best = f64::INFINITY;
        for (axis, bound) in [
            (0, half_size),
            (0, -half_size),
            (1, half_size),
            (1, -half_size),
            (2, 0.0),
        ] {
            let t = (bound - e[axis]) / d[axis];
            best = if (t > 0.0) & (t < best) { t } else { best };
        }
        let hit = best.is_finite() & (e[2] + best * d[2] <= height);
        let v = if hit { best as f32 } else { 0.0 };
        out[i] = if ids[i] == 0 { v } else { depth[i] };
    }
}

crate::avx2_kernel!(
    /// [`room_exit_row_body`], vectorised as wide as the CPU allows (the same roundings on every CPU).
    fn room_exit_row(rays: RayRow<'_>, half_size: f64, height: f64, ids: &[u32], depth: &[f32], out: &mut [f32]) => room_exit_row_body
);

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
        // Pixels with an object id keep their value.
        let ids: Vec<u32> = (0..100 * 100).map(|p| (p % 7 == 0) as u32).collect();
        let mut depth = vec![0.0f32; 100 * 100];
        r.depth_where(&cam, &view, &ids, &vec![-1.0f32; 100 * 100], &mut depth);
        assert!((depth[50 * 100 + 50 + 1] as f64 - r.half_size).abs() < 1e-3 * r.half_size);
        // The bottom row meets the floor or the wall, never nothing.
        assert!(depth[99 * 100 + 1..].iter().step_by(7).all(|&z| z > 0.0));
        // Every pixel as an independent ray-box exit (world-frame ray, nearest plane ahead, hit below
        // the top): the same Z to f32 precision; 0 only where the ray leaves through the top.
        let rt = view.r.transpose();
        let centre = -(rt * view.t);
        let mut open = 0;
        for p in 0..100 * 100 {
            if ids[p] != 0 {
                assert_eq!(depth[p], -1.0);
                continue;
            }
            let d = rt * cam.pixel_centre_ray((p % 100) as u32, (p / 100) as u32);
            let mut t_min = f64::INFINITY;
            for (axis, bound) in [
                (0, r.half_size),
                (0, -r.half_size),
                (1, r.half_size),
                (1, -r.half_size),
                (2, 0.0),
            ] {
                if d[axis] != 0.0 {
                    let t = (bound - centre[axis]) / d[axis];
                    if t > 0.0 {
                        t_min = t_min.min(t);
                    }
                }
            }
            let want = if (centre + t_min * d).z <= r.height {
                t_min
            } else {
                0.0
            };
            open += (want == 0.0) as u32;
            assert!(
                (depth[p] as f64 - want).abs() <= 1e-6 * want.max(1.0),
                "pixel {p}: {} vs {want}",
                depth[p]
            );
        }
        assert!(open < 5000, "{open}");
    }
}
