//! `vapo-synth bench filtering` (issue 18): texture filtering of a textured ground plane seen at grazing
//! angles, measured against a supersampled reference.
//!
//! **Scene.** The ground plane `plane_mesh(20000)` (z = 0, a 40 m square) textured with
//! [`bench_texture`] (512 x 512: a two-colour checker of 8-texel cells plus per-texel noise), one tile per
//! 100 mm of world xy (`world_uv_tile`), white, rough (0.9), not metallic; one key light behind the
//! camera and the procedural sky (no environment map). The camera has Linemod intrinsics scaled to the
//! image size, stands 250 mm above the plane and looks across it `--elevation-deg` (9) down: the horizon
//! is at row `cy - fy tan(9°)` (0.31 H) and every pixel below it sees the plane, from about 0.45 m to
//! 23 m away.
//!
//! **Reference.** The same view at `4W x 4H` with level-0 bilinear sampling only (no mips, anisotropy 1),
//! box-downsampled 4x4. In this crate's convention pixel `i` covers `[i, i+1)` (centre `i + 0.5`), so image
//! coordinates scale as `u' = 4u`: `fx, fy, cx, cy` all x 4, and the 4x4 block of pixel `(i, j)` is centred
//! on its centre (`4 (cx + 0.5) - 0.5` would be right for pixel centres at integers, not here). `--jitter K`
//! (default 8) renders that `K x K` times with the principal point shifted by sub-pixel offsets
//! (`cx' = 4cx + 0.5 - (a + 0.5)/K`): the box filter of a `4K W x 4K H` render, `(4K)²` samples per pixel.
//! 16 samples (`--jitter 1`) leave the reference's own moiré in the far half (10 sRGB units from the
//! 1024-sample one there). The samples are averaged as scene radiance (`--average radiance`): sRGB decoded,
//! the shader's ACES curve inverted, averaged, tone-mapped and encoded again, which is what a sensor
//! integrates and what mips (averaging albedo before shading) aim at; `--average display` averages the
//! tone-mapped display-linear values instead, which reads the tone curve's curvature as texture error.
//!
//! **Metrics**, on the plane's pixels only (pixels whose four corner rays all hit the plane), split in
//! halves by the camera depth Z of the plane at the pixel centre: FAR = Z above the median Z of the plane
//! pixels, NEAR = the rest (the camera has no roll, so that is the same as the rows above / below the
//! median plane row). `mae`: mean absolute error against the reference, sRGB 8-bit units averaged over
//! RGB. `hf_excess`: mean squared high-pass (the image minus its 3x3 box blur, per channel, sRGB units²,
//! on pixels whose 3x3 neighbourhood is plane) of the render minus that of the reference; positive is
//! shimmer, moiré or speckle the true image does not have, negative is blur. `ms_per_frame`: the median
//! of `--frames` renders (with read-back) after one warm-up.

use crate::commands::error::{write_file, CommandError, IoContext, Result};
use crate::geometry::{Camera, Pose};
use crate::objects::builtin::plane_mesh;
use crate::render::gpu::{
    AppearanceDraw, GpuError, GpuRenderer, MipFilter, SceneLighting, TextureFiltering,
};
use crate::render::lighting::{KeyLight, Material, Sky};
use crate::render::mip_chain::srgb_to_linear;
use crate::util::image_file::Rgba8;
use glam::{DVec2, DVec3};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

const PLANE: u64 = 1;
const TEXTURE: u64 = 2;
/// Half-size of the ground plane (mm).
const PLANE_HALF_MM: f64 = 20000.0;
/// World mm per texture tile.
const TILE_MM: f64 = 100.0;
const TEXTURE_SIZE: u32 = 512;
/// Checker cell size (texels).
const CELL: u32 = 8;
/// Height of the camera above the plane (mm).
const CAMERA_HEIGHT_MM: f64 = 250.0;
/// The reference's resolution factor (each side).
const REF_SCALE: u32 = 4;

/// Arguments of `bench filtering`.
#[derive(clap::Args, Debug)]
pub struct FilteringArgs {
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Timed frames per configuration (after one warm-up); the median is reported.
    #[arg(long, default_value_t = 5)]
    pub frames: usize,
    /// The reference is rendered jitter x jitter times at 4W x 4H with sub-pixel offsets:
    /// (4 jitter)² samples per pixel.
    #[arg(long, default_value_t = 8)]
    pub jitter: u32,
    /// How far the optical axis points below the horizon (degrees).
    #[arg(long, default_value_t = 9.0)]
    pub elevation_deg: f64,
    /// How the reference's samples are averaged.
    #[arg(long, value_enum, default_value_t = Average::Radiance)]
    pub average: Average,
    /// Writes reference.png and <config>.png into this folder.
    #[arg(long)]
    pub write_png: Option<PathBuf>,
}

/// The texture filterings compared, by name.
const CONFIGS: [(&str, TextureFiltering); 5] = [
    ("before", TextureFiltering::BEFORE),
    (
        "linear-aniso1",
        TextureFiltering {
            mips: MipFilter::Linear,
            anisotropy: 1,
        },
    ),
    (
        "linear-aniso4",
        TextureFiltering {
            mips: MipFilter::Linear,
            anisotropy: 4,
        },
    ),
    ("full", TextureFiltering::FULL),
    (
        "no-mips",
        TextureFiltering {
            mips: MipFilter::None,
            anisotropy: 1,
        },
    ),
];

/// Level 0 only, bilinear: what the reference samples with.
const LEVEL_ZERO: TextureFiltering = TextureFiltering {
    mips: MipFilter::None,
    anisotropy: 1,
};

fn gpu_error(e: GpuError) -> CommandError {
    CommandError::invalid(format!("bench filtering: {e}"))
}

fn mips_name(m: MipFilter) -> &'static str {
    match m {
        MipFilter::None => "none",
        MipFilter::SrgbBytes => "srgb-bytes",
        MipFilter::Linear => "linear",
    }
}

/// SplitMix64: the noise of the benchmark texture.
fn splitmix64(mut z: u64) -> u64 {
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
struct Scene {
    draws: Vec<AppearanceDraw>,
    lighting: SceneLighting,
    view: Pose,
    texture: Rgba8,
}

fn scene(elevation_deg: f64) -> Scene {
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
fn camera(w: u32, h: u32) -> Camera {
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
fn plane_hit(cam: &Camera, view: &Pose, u: f64, v: f64) -> Option<DVec3> {
    let rt = view.r.transpose();
    let centre = view.camera_centre_in_model();
    let d = rt * DVec3::new((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0);
    if d.z >= 0.0 || centre.z <= 0.0 {
        return None;
    }
    let x = centre + (-centre.z / d.z) * d;
    (x.x.abs() <= PLANE_HALF_MM && x.y.abs() <= PLANE_HALF_MM).then_some(x)
}

/// Which half of the plane a pixel is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Region {
    Off,
    Near,
    Far,
}

/// The plane's pixels, split into near and far, and the texture footprint at each.
struct Regions {
    w: usize,
    h: usize,
    region: Vec<Region>,
    /// The 3x3 neighbourhood is all plane (where the high-pass is measured).
    interior: Vec<bool>,
    /// Per plane pixel: the footprint's longer and shorter axis in level-0 texels (one pixel step).
    footprint: Vec<(f64, f64)>,
    median_z: f64,
}

fn regions(cam: &Camera, view: &Pose) -> Regions {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let texels = |p: DVec3| DVec2::new(p.x, p.y) * (TEXTURE_SIZE as f64 / TILE_MM);
    let mut on = vec![false; w * h];
    let mut z = vec![0.0; w * h];
    let mut footprint = vec![(0.0, 0.0); w * h];
    for j in 0..h {
        for i in 0..w {
            let (u, v) = (i as f64, j as f64);
            let corners = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)];
            if !corners
                .iter()
                .all(|(du, dv)| plane_hit(cam, view, u + du, v + dv).is_some())
            {
                continue;
            }
            let Some(c) = plane_hit(cam, view, u + 0.5, v + 0.5) else {
                continue;
            };
            on[j * w + i] = true;
            z[j * w + i] = view.apply(c).z;
            let at =
                |du: f64, dv: f64| plane_hit(cam, view, u + 0.5 + du, v + 0.5 + dv).map(texels);
            // Central differences over one pixel (the rays at +-0.5 px hit: they are the corners' rows).
            let (Some(xa), Some(xb), Some(ya), Some(yb)) =
                (at(-0.5, 0.0), at(0.5, 0.0), at(0.0, -0.5), at(0.0, 0.5))
            else {
                continue;
            };
            let (dx, dy) = ((xb - xa).length(), (yb - ya).length());
            footprint[j * w + i] = (dx.max(dy), dx.min(dy));
        }
    }
    let mut zs: Vec<f64> = (0..w * h).filter(|&p| on[p]).map(|p| z[p]).collect();
    zs.sort_by(|a, b| a.total_cmp(b));
    let median_z = zs.get(zs.len() / 2).copied().unwrap_or(0.0);
    let region: Vec<Region> = (0..w * h)
        .map(|p| match (on[p], z[p] > median_z) {
            (false, _) => Region::Off,
            (true, true) => Region::Far,
            (true, false) => Region::Near,
        })
        .collect();
    let interior = (0..w * h)
        .map(|p| {
            let (i, j) = (p % w, p / w);
            i > 0
                && j > 0
                && i + 1 < w
                && j + 1 < h
                && (j - 1..=j + 1).all(|y| (i - 1..=i + 1).all(|x| on[y * w + x]))
        })
        .collect();
    Regions {
        w,
        h,
        region,
        interior,
        footprint,
        median_z,
    }
}

/// sRGB encoding of linear light, as a real number in [0, 255].
fn encode_srgb(l: f64) -> f32 {
    let l = l.clamp(0.0, 1.0);
    let c = if l <= 0.0031308 {
        12.92 * l
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    };
    (c * 255.0) as f32
}

/// Uploads the texture with `filtering` and begins the scene.
fn prepare(gpu: &mut GpuRenderer, scene: &Scene, filtering: TextureFiltering) -> Result<()> {
    gpu.set_texture_filtering(filtering);
    gpu.upload_texture(TEXTURE, &scene.texture)
        .map_err(gpu_error)?;
    gpu.begin_scene(&scene.lighting, &scene.draws)
        .map_err(gpu_error)
}

/// The ACES fit of `shaders/pbr.wgsl` (`aces`, Narkowicz), clamped to [0, 1]: exposed radiance to
/// display-linear.
fn aces(x: f64) -> f64 {
    ((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)).clamp(0.0, 1.0)
}

/// The inverse of [`aces`] on [0, 1]: the positive root of `(2.43y - 2.51)x² + (0.59y - 0.03)x + 0.14y`.
fn aces_inverse(y: f64) -> f64 {
    let y = y.clamp(0.0, 1.0);
    let (a, b, c) = (2.43 * y - 2.51, 0.59 * y - 0.03, 0.14 * y);
    (-b - (b * b - 4.0 * a * c).sqrt()) / (2.0 * a)
}

/// What the reference's samples are averaged as.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Average {
    /// Scene radiance (what a camera sensor integrates): each sample's sRGB decoded and the shader's
    /// ACES curve inverted, the mean tone-mapped again. What the renderer's mips approximate, since
    /// they average albedo before shading and tone mapping.
    Radiance,
    /// Display-linear light: each sample's sRGB decoded and the mean encoded (tone mapping left in).
    Display,
}

/// The reference image (sRGB, real-valued, RGB row-major), the milliseconds its renders took and the
/// fraction of samples at 255 (where the tone curve's inverse is not known).
fn reference(
    gpu: &mut GpuRenderer,
    scene: &Scene,
    cam: &Camera,
    jitter: u32,
    average: Average,
) -> Result<(Vec<f32>, f64, f64)> {
    prepare(gpu, scene, LEVEL_ZERO)?;
    let lut: Vec<f64> = (0..=255u8)
        .map(|b| {
            let l = srgb_to_linear(b) as f64;
            match average {
                Average::Radiance => aces_inverse(l),
                Average::Display => l,
            }
        })
        .collect();
    let (w, h, s) = (cam.width as usize, cam.height as usize, REF_SCALE as usize);
    let mut acc = vec![0f64; w * h * 3];
    let mut saturated = 0usize;
    let offset = |a: u32| 0.5 - (a as f64 + 0.5) / jitter as f64;
    let t0 = Instant::now();
    for b in 0..jitter {
        for a in 0..jitter {
            let big = Camera {
                fx: cam.fx * s as f64,
                fy: cam.fy * s as f64,
                cx: cam.cx * s as f64 + offset(a),
                cy: cam.cy * s as f64 + offset(b),
                width: cam.width * REF_SCALE,
                height: cam.height * REF_SCALE,
            };
            let rgb = gpu
                .render_appearance(&big, &scene.view, &scene.draws, None)
                .map_err(gpu_error)?;
            saturated += rgb.iter().filter(|&&v| v == 255).count();
            for (row, line) in rgb.chunks_exact(w * s * 3).enumerate() {
                let base = (row / s) * w * 3;
                for (col, px) in line.chunks_exact(3).enumerate() {
                    let o = base + (col / s) * 3;
                    for k in 0..3 {
                        acc[o + k] += lut[px[k] as usize];
                    }
                }
            }
        }
    }
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    let n = (s * s) as f64 * (jitter * jitter) as f64;
    let image = acc
        .iter()
        .map(|&v| {
            let mean = v / n;
            encode_srgb(match average {
                Average::Radiance => aces(mean),
                Average::Display => mean,
            })
        })
        .collect();
    Ok((image, ms, saturated as f64 / (acc.len() as f64 * n)))
}

/// Mean squared high-pass (image minus its 3x3 box blur), averaged over RGB, at interior pixel `p`.
fn high_pass(img: &[f32], w: usize, p: usize) -> f64 {
    let (i, j) = (p % w, p / w);
    let mut e = 0.0;
    for k in 0..3 {
        let mut sum = 0.0;
        for y in j - 1..=j + 1 {
            for x in i - 1..=i + 1 {
                sum += img[(y * w + x) * 3 + k] as f64;
            }
        }
        let d = img[p * 3 + k] as f64 - sum / 9.0;
        e += d * d;
    }
    e / 3.0
}

/// One region's error against the reference.
#[derive(Debug, Clone, Copy, Default)]
struct RegionMetrics {
    mae: f64,
    hf: f64,
    hf_reference: f64,
}

impl RegionMetrics {
    fn hf_excess(&self) -> f64 {
        self.hf - self.hf_reference
    }
}

/// `(far, near)` metrics of `render` (RGB8) against `reference`.
fn measure(render: &[u8], reference: &[f32], r: &Regions) -> (RegionMetrics, RegionMetrics) {
    let img: Vec<f32> = render.iter().map(|&b| b as f32).collect();
    let of = |want: Region| {
        let (mut abs, mut n, mut hf, mut hf_ref, mut m) = (0.0, 0usize, 0.0, 0.0, 0usize);
        for p in 0..r.w * r.h {
            if r.region[p] != want {
                continue;
            }
            for k in 0..3 {
                abs += (img[p * 3 + k] - reference[p * 3 + k]).abs() as f64;
            }
            n += 3;
            if r.interior[p] {
                hf += high_pass(&img, r.w, p);
                hf_ref += high_pass(reference, r.w, p);
                m += 1;
            }
        }
        RegionMetrics {
            mae: abs / n.max(1) as f64,
            hf: hf / m.max(1) as f64,
            hf_reference: hf_ref / m.max(1) as f64,
        }
    };
    (of(Region::Far), of(Region::Near))
}

/// The median of `xs` (not empty).
fn median(xs: &mut [f64]) -> f64 {
    xs.sort_by(|a, b| a.total_cmp(b));
    xs[xs.len() / 2]
}

/// Per region: the median isotropic mip level `log2(longer axis)`, the median anisotropy
/// `longer / shorter`, and the fraction of pixels whose isotropic level is the last (1x1) one.
fn footprint_summary(r: &Regions, want: Region) -> (f64, f64, f64) {
    let last = (TEXTURE_SIZE as f64).log2();
    let (mut lod, mut ratio) = (Vec::new(), Vec::new());
    for p in 0..r.w * r.h {
        if r.region[p] == want {
            let (major, minor) = r.footprint[p];
            lod.push(major.max(1e-9).log2().clamp(0.0, last));
            ratio.push(major / minor.max(1e-9));
        }
    }
    if lod.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    let at_last = lod.iter().filter(|&&l| l >= last).count() as f64 / lod.len() as f64;
    (median(&mut lod), median(&mut ratio), at_last)
}

fn write_png(dir: &Path, name: &str, w: u32, h: u32, rgb: &[u8]) -> Result<()> {
    let png =
        crate::util::png_frame::encode_png(w, h, png::ColorType::Rgb, png::BitDepth::Eight, rgb);
    write_file(&dir.join(format!("{name}.png")), &png)
}

/// Runs `bench filtering`: one JSON line per configuration on stdout, a table on stderr.
pub fn run(a: FilteringArgs) -> Result<()> {
    if !(16..=2048).contains(&a.width) || !(16..=2048).contains(&a.height) {
        return Err(CommandError::argument(
            "--width/--height",
            format!("must be 16 to 2048 (got {}x{})", a.width, a.height),
        ));
    }
    if !(1..=100).contains(&a.frames) {
        return Err(CommandError::argument("--frames", "must be 1 to 100"));
    }
    if !(1..=8).contains(&a.jitter) {
        return Err(CommandError::argument("--jitter", "must be 1 to 8"));
    }
    if !(a.elevation_deg.is_finite() && (1.0..=60.0).contains(&a.elevation_deg)) {
        return Err(CommandError::argument(
            "--elevation-deg",
            "must be 1 to 60 degrees",
        ));
    }
    if let Some(dir) = &a.write_png {
        std::fs::create_dir_all(dir).at("creating", dir)?;
    }
    let scene = scene(a.elevation_deg);
    let cam = camera(a.width, a.height);
    let mut gpu = GpuRenderer::new().map_err(gpu_error)?;
    let adapter = gpu.adapter().to_string();
    let (pp, pt) = plane_mesh(PLANE_HALF_MM);
    gpu.upload_mesh(PLANE, &pp, &pt).map_err(gpu_error)?;
    gpu.upload_mesh_attributes(PLANE, &[DVec3::Z; 4], None, None, None)
        .map_err(gpu_error)?;

    let regions = regions(&cam, &scene.view);
    let count = |want| regions.region.iter().filter(|&&r| r == want).count();
    eprintln!(
        "bench filtering: {}x{} on {adapter}; plane pixels: {} far + {} near (split at camera Z = {:.0} mm)",
        a.width,
        a.height,
        count(Region::Far),
        count(Region::Near),
        regions.median_z
    );
    for (name, want) in [("far", Region::Far), ("near", Region::Near)] {
        let (lod, ratio, at_last) = footprint_summary(&regions, want);
        eprintln!(
            "  {name:4}: median isotropic mip level {lod:.1} (of 0-{}), median anisotropy {ratio:.1}:1, \
             {:.0}% of pixels at the 1x1 level without anisotropy",
            TEXTURE_SIZE.ilog2(),
            100.0 * at_last
        );
    }

    let (reference, ref_ms, saturated) = reference(&mut gpu, &scene, &cam, a.jitter, a.average)?;
    let spp = (REF_SCALE * a.jitter).pow(2);
    eprintln!(
        "  reference: {}x{} level-0 bilinear, {} render(s), {spp} samples per pixel averaged as {:?}, \
         {:.4}% of samples at 255, {ref_ms:.0} ms",
        a.width * REF_SCALE,
        a.height * REF_SCALE,
        a.jitter * a.jitter,
        a.average,
        100.0 * saturated
    );
    if let Some(dir) = &a.write_png {
        let bytes: Vec<u8> = reference.iter().map(|&v| v.round() as u8).collect();
        write_png(dir, "reference", a.width, a.height, &bytes)?;
    }

    let mut rows = Vec::new();
    let mut aniso1: Option<Vec<u8>> = None;
    for (name, filtering) in CONFIGS {
        prepare(&mut gpu, &scene, filtering)?;
        let mut image = gpu
            .render_appearance(&cam, &scene.view, &scene.draws, None)
            .map_err(gpu_error)?;
        let mut times = Vec::with_capacity(a.frames);
        for _ in 0..a.frames {
            let t0 = Instant::now();
            image = gpu
                .render_appearance(&cam, &scene.view, &scene.draws, None)
                .map_err(gpu_error)?;
            times.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        let ms = median(&mut times);
        let (far, near) = measure(&image, &reference, &regions);
        // Plane pixels that differ (any channel by more than 1) from linear-aniso1: whether the
        // anisotropy setting changes anything on this adapter.
        let differing = aniso1.as_ref().map(|base| {
            (0..regions.w * regions.h)
                .filter(|&p| regions.region[p] != Region::Off)
                .filter(|&p| (0..3).any(|k| image[p * 3 + k].abs_diff(base[p * 3 + k]) > 1))
                .count()
        });
        if name == "linear-aniso1" {
            aniso1 = Some(image.clone());
        }
        if let Some(dir) = &a.write_png {
            write_png(dir, name, a.width, a.height, &image)?;
        }
        println!(
            "{}",
            json!({
                "impl": "vapo-synth", "bench": "filtering", "config": name,
                "mips": mips_name(filtering.mips), "anisotropy": filtering.anisotropy,
                "far_mae": far.mae, "near_mae": near.mae,
                "far_hf_excess": far.hf_excess(), "near_hf_excess": near.hf_excess(),
                "ms_per_frame": ms, "adapter": adapter,
                "width": a.width, "height": a.height, "reference_spp": spp,
                "reference_average": format!("{:?}", a.average).to_lowercase(),
                "far_hf_reference": far.hf_reference, "near_hf_reference": near.hf_reference,
            })
        );
        rows.push((name, filtering, far, near, ms, differing));
    }
    eprintln!(
        "  {:14} {:10} {:>5} {:>8} {:>8} {:>12} {:>12} {:>9} {:>14}",
        "config",
        "mips",
        "aniso",
        "far_mae",
        "near_mae",
        "far_hf_exc",
        "near_hf_exc",
        "ms/frame",
        "px != aniso1"
    );
    for (name, f, far, near, ms, differing) in rows {
        eprintln!(
            "  {:14} {:10} {:>5} {:>8.2} {:>8.2} {:>12.1} {:>12.1} {:>9.1} {:>14}",
            name,
            mips_name(f.mips),
            f.anisotropy,
            far.mae,
            near.mae,
            far.hf_excess(),
            near.hf_excess(),
            ms,
            differing.map_or("-".to_string(), |d| d.to_string())
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tone_curve_inverts() {
        for i in 0..=100 {
            let y = i as f64 / 100.0;
            assert!((aces(aces_inverse(y)) - y).abs() < 1e-9, "{y}");
        }
        assert!(aces_inverse(0.0).abs() < 1e-12);
    }

    #[test]
    fn the_texture_is_a_noisy_checker() {
        let t = bench_texture(64, 8);
        assert_eq!(t.data.len(), 64 * 64 * 4);
        let at = |x: u32, y: u32| t.data[((y * 64 + x) * 4) as usize] as i32;
        assert!((at(0, 0) - 232).abs() <= 24 && (at(8, 0) - 34).abs() <= 24);
        assert!((at(8, 8) - 232).abs() <= 24 && (at(0, 8) - 34).abs() <= 24);
    }

    /// The reference camera's 4x4 blocks are centred on the low-resolution pixels (cx' = 4 cx).
    #[test]
    fn reference_blocks_are_centred_on_the_pixels() {
        let cam = camera(640, 480);
        let view = scene(9.0).view;
        let c = plane_hit(&cam, &view, 100.5, 400.5).expect("plane");
        let s = REF_SCALE as f64;
        let big = Camera {
            fx: cam.fx * s,
            fy: cam.fy * s,
            cx: cam.cx * s,
            cy: cam.cy * s,
            width: cam.width * REF_SCALE,
            height: cam.height * REF_SCALE,
        };
        // The centre of the block of pixel (100, 400) is between big pixels 401, 402 and 1601, 1602.
        let b = plane_hit(&big, &view, 402.0, 1602.0).expect("plane");
        assert!((b - c).length() < 1e-6, "{b} {c}");
    }
}
