//! The scene of `bench filtering`: the textured ground plane, its benchmark texture, the camera and
//! its view across the plane.

use super::*;
use crate::commands::error::Result;
use crate::geometry::{Camera, Pose};
use crate::render::gpu::{AppearanceDraw, GpuRenderer, SceneLighting, TextureFiltering};
use crate::render::lighting::{KeyLight, Material, Sky};
use crate::util::image_file::Rgba8;
use glam::DVec3;

pub(super) const PLANE: u64 = 1;
pub(super) const TEXTURE: u64 = 2;
/// Half-size of the ground plane (mm).
pub(super) const PLANE_HALF_MM: f64 = 20000.0;
/// World mm per texture tile.
pub(super) const TILE_MM: f64 = 100.0;
pub(super) const TEXTURE_SIZE: u32 = 512;
/// Checker cell size (texels).
pub(super) const CELL: u32 = 8;
/// Height of the camera above the plane (mm).
pub(super) const CAMERA_HEIGHT_MM: f64 = 250.0;

/// SplitMix64: the noise of the benchmark texture.
pub(super) fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The benchmark's tileable texture: `size x size` sRGB, a checker of `cell`-texel cells in a light
/// (232, 226, 212) and a dark (34, 36, 42) colour, each texel's three channels offset by the same
/// uniform noise in [-24, 24] (SplitMix64 of the texel index).
pub fn bench_texture(size: u32, cell: u32) -> Rgba8 {
    const LIGHT: [i32; 3] = [232, 226, 212];
    const DARK: [i32; 3] = [34, 36, 42];
    let mut data = Vec::with_capacity((size * size * 4) as usize);
    for y in 0..size {
        for x in 0..size {
            let base = if (x / cell + y / cell).is_multiple_of(2) {
                LIGHT
            } else {
                DARK
            };
            let noise = (splitmix64((y * size + x) as u64) % 49) as i32 - 24;
            for c in base {
                data.push((c + noise).clamp(0, 255) as u8);
            }
            data.push(255);
        }
    }
    Rgba8 {
        width: size,
        height: size,
        data,
    }
}

/// The scene: the plane's draw, the lighting, the view and the texture.
pub(super) struct Scene {
    pub(super) draws: Vec<AppearanceDraw>,
    pub(super) lighting: SceneLighting,
    pub(super) view: Pose,
    pub(super) texture: Rgba8,
}

pub(super) fn scene(elevation_deg: f64) -> Scene {
    let azimuth = 30f64.to_radians();
    let el = elevation_deg.to_radians();
    let ahead = DVec3::new(azimuth.cos(), azimuth.sin(), 0.0);
    let eye = DVec3::new(0.0, 0.0, CAMERA_HEIGHT_MM);
    let look = ahead * el.cos() - DVec3::Z * el.sin();
    let view = Pose::look_at(eye, eye + 1000.0 * look, DVec3::Z);
    // The key light behind the camera and to its side, 45 degrees up (no glare at grazing angles).
    let (light_az, light_el) = ((30f64 + 180.0 + 35.0).to_radians(), 45f64.to_radians());
    let light = DVec3::new(
        light_el.cos() * light_az.cos(),
        light_el.cos() * light_az.sin(),
        light_el.sin(),
    );
    let draws = vec![AppearanceDraw {
        mesh: PLANE,
        model_to_world: Pose::IDENTITY,
        material: Material {
            base_color: [1.0; 3],
            roughness: 0.9,
            metallic: 0.0,
        },
        texture: Some(TEXTURE),
        world_uv_tile: Some(TILE_MM),
        casts_shadow: false,
        emission: None,
    }];
    let lighting = SceneLighting {
        lights: vec![KeyLight {
            direction: light,
            colour: [1.0, 0.97, 0.92],
            intensity: 2.5,
        }],
        sky: Sky {
            zenith: [0.35, 0.5, 0.8],
            horizon: [0.85, 0.85, 0.82],
            ground: [0.3, 0.27, 0.24],
            intensity: 0.6,
        },
        environment: None,
        environment_yaw: 0.0,
        point_lights: Vec::new(),
        centre: DVec3::ZERO,
        radius: 1000.0,
    };
    Scene {
        draws,
        lighting,
        view,
        texture: bench_texture(TEXTURE_SIZE, CELL),
    }
}

/// Linemod intrinsics scaled to `w x h`.
pub(super) fn camera(w: u32, h: u32) -> Camera {
    let l = Camera::LINEMOD;
    let (sx, sy) = (w as f64 / l.width as f64, h as f64 / l.height as f64);
    Camera {
        fx: l.fx * sx,
        fy: l.fy * sy,
        cx: l.cx * sx,
        cy: l.cy * sy,
        width: w,
        height: h,
    }
}

/// Where the ray through image point `(u, v)` hits the plane square (world), if it does.
pub(super) fn plane_hit(cam: &Camera, view: &Pose, u: f64, v: f64) -> Option<DVec3> {
    let rt = view.r.transpose();
    let centre = view.camera_centre_in_model();
    let d = rt * DVec3::new((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0);
    if d.z >= 0.0 || centre.z <= 0.0 {
        return None;
    }
    let x = centre + (-centre.z / d.z) * d;
    (x.x.abs() <= PLANE_HALF_MM && x.y.abs() <= PLANE_HALF_MM).then_some(x)
}

/// Uploads the texture with `filtering` and begins the scene.
pub(super) fn prepare(
    gpu: &mut GpuRenderer,
    scene: &Scene,
    filtering: TextureFiltering,
) -> Result<()> {
    gpu.set_texture_filtering(filtering);
    gpu.upload_texture(TEXTURE, &scene.texture)
        .map_err(gpu_error)?;
    gpu.begin_scene(&scene.lighting, &scene.draws)
        .map_err(gpu_error)
}
