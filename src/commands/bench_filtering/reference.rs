//! The reference of `bench filtering`: the view supersampled with jittered principal points, averaged
//! as radiance (the tone curve inverted) or as display values.

use super::*;
use crate::commands::error::Result;
use crate::geometry::Camera;
use crate::render::gpu::GpuRenderer;
use crate::render::mip_chain::srgb_to_linear;
use std::time::Instant;

/// sRGB encoding of linear light, as a real number in [0, 255].
pub(super) fn encode_srgb(l: f64) -> f32 {
    let l = l.clamp(0.0, 1.0);
    let c = if l <= 0.0031308 {
        12.92 * l
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    };
    (c * 255.0) as f32
}

/// The ACES fit of `shaders/pbr.wgsl` (`aces`, Narkowicz), clamped to [0, 1]: exposed radiance to
/// display-linear.
pub(super) fn aces(x: f64) -> f64 {
    ((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)).clamp(0.0, 1.0)
}

/// The inverse of [`aces`] on [0, 1]: the positive root of `(2.43y - 2.51)x² + (0.59y - 0.03)x + 0.14y`.
pub(super) fn aces_inverse(y: f64) -> f64 {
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
pub(super) fn reference(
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
