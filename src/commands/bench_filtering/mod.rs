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

mod metrics;
mod reference;
mod scene;

use crate::commands::error::{write_file, CommandError, IoContext, Result};
use crate::objects::builtin::plane_mesh;
use crate::render::gpu::{GpuError, GpuRenderer, MipFilter, TextureFiltering};
use glam::DVec3;
use metrics::*;
use reference::*;
use scene::*;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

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
    use crate::geometry::Camera;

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
