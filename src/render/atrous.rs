//! The edge-aware à-trous filter of issue 30's `render.denoise: "atrous"` (Dammertz, Sewtz, Hanika and
//! Lensch, "Edge-Avoiding À-Trous Wavelet Transform for fast Global Illumination Filtering", HPG 2010):
//! a path-traced image's noise filtered with guides that the geometry pass renders without noise.
//!
//! - The colour is first divided by the albedo (clamped below by [`ALBEDO_FLOOR`]) and multiplied back
//!   afterwards, so texture detail is never blurred: only the lighting is filtered.
//! - Each of the `iterations` passes convolves with the B3-spline kernel `[1, 4, 6, 4, 1] / 16` in x and
//!   y with holes of `2^i` pixels between taps (5 x 5 taps whatever the footprint), and weighs each tap by
//!   the guides: `exp(-|c_p - c_q|^2 / (sigma_colour^2 2^-i))` on the current (demodulated) colour,
//!   `max(0, n_p . n_q)^sigma_normal` on the normals and `exp(-|z_p - z_q| / (sigma_depth z_p))` on the
//!   depth (relative, so the tolerance grows with distance as a pixel's footprint does).
//! - Background pixels (depth 0) are left as they are and never used by a covered pixel.
//!
//! A pure function on plain images: the CPU side of the denoiser, run on each image after readback.

/// The albedo below which demodulation stops dividing (dark materials keep their noise scale).
pub const ALBEDO_FLOOR: f32 = 0.01;

/// The guide images: per pixel the albedo (linear RGB), the unit normal and the depth (camera Z, mm;
/// 0 for background), row-major, `width x height`.
#[derive(Debug, Clone, Copy)]
pub struct Guides<'a> {
    pub albedo: &'a [[f32; 3]],
    pub normal: &'a [[f32; 3]],
    pub depth: &'a [f32],
}

/// The filter's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AtrousParams {
    /// Passes, the last with taps `2^(iterations - 1)` pixels apart (5: a 61-pixel footprint).
    pub iterations: u32,
    pub sigma_colour: f32,
    pub sigma_normal: f32,
    pub sigma_depth: f32,
}

impl AtrousParams {
    /// Dammertz et al.'s five passes, with guide tolerances for images in linear radiance around 1.
    pub const DEFAULT: AtrousParams = AtrousParams {
        iterations: 5,
        sigma_colour: 0.6,
        sigma_normal: 64.0,
        sigma_depth: 0.02,
    };
}

/// Images whose sizes do not agree.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("à-trous filter: {what} has {got} pixels, expected {want} ({width} x {height})")]
pub struct AtrousSizeError {
    pub what: &'static str,
    pub got: usize,
    pub want: usize,
    pub width: u32,
    pub height: u32,
}

const KERNEL: [f32; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];

fn dot3(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn check(what: &'static str, got: usize, width: u32, height: u32) -> Result<(), AtrousSizeError> {
    let want = width as usize * height as usize;
    if got == want {
        Ok(())
    } else {
        Err(AtrousSizeError {
            what,
            got,
            want,
            width,
            height,
        })
    }
}

/// One pass with taps `step` pixels apart over the demodulated colour `c`.
fn pass(
    c: &[[f32; 3]],
    g: &Guides,
    width: usize,
    height: usize,
    step: usize,
    sigma_c2: f32,
    p: &AtrousParams,
) -> Vec<[f32; 3]> {
    let mut out = c.to_vec();
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            let zp = g.depth[i];
            if zp <= 0.0 {
                continue;
            }
            let (cp, np) = (c[i], g.normal[i]);
            let mut sum = [0.0f32; 3];
            let mut weights = 0.0f32;
            for (ky, hy) in KERNEL.iter().enumerate() {
                let qy = y as isize + (ky as isize - 2) * step as isize;
                if qy < 0 || qy >= height as isize {
                    continue;
                }
                for (kx, hx) in KERNEL.iter().enumerate() {
                    let qx = x as isize + (kx as isize - 2) * step as isize;
                    if qx < 0 || qx >= width as isize {
                        continue;
                    }
                    let q = qy as usize * width + qx as usize;
                    let zq = g.depth[q];
                    if zq <= 0.0 {
                        continue;
                    }
                    let cq = c[q];
                    let dc = [cp[0] - cq[0], cp[1] - cq[1], cp[2] - cq[2]];
                    let w_c = (-dot3(dc, dc) / sigma_c2).exp();
                    let w_n = dot3(np, g.normal[q]).max(0.0).powf(p.sigma_normal);
                    let w_z = (-(zp - zq).abs() / (p.sigma_depth * zp)).exp();
                    let w = hx * hy * w_c * w_n * w_z;
                    for k in 0..3 {
                        sum[k] += w * cq[k];
                    }
                    weights += w;
                }
            }
            // The centre tap has every guide weight 1, so `weights` is at least 36/256.
            out[i] = sum.map(|s| s / weights);
        }
    }
    out
}

/// Filters `colour` (linear RGB, `width x height`) with the guides (see the module documentation).
pub fn atrous_denoise(
    colour: &[[f32; 3]],
    guides: &Guides,
    width: u32,
    height: u32,
    params: &AtrousParams,
) -> Result<Vec<[f32; 3]>, AtrousSizeError> {
    check("colour", colour.len(), width, height)?;
    check("albedo", guides.albedo.len(), width, height)?;
    check("normal", guides.normal.len(), width, height)?;
    check("depth", guides.depth.len(), width, height)?;
    let floor = |a: [f32; 3]| a.map(|v| v.max(ALBEDO_FLOOR));
    let mut c: Vec<[f32; 3]> = colour
        .iter()
        .zip(guides.albedo)
        .map(|(c, a)| {
            let a = floor(*a);
            [c[0] / a[0], c[1] / a[1], c[2] / a[2]]
        })
        .collect();
    let (w, h) = (width as usize, height as usize);
    for i in 0..params.iterations {
        let sigma_c2 = params.sigma_colour * params.sigma_colour * 0.5f32.powi(i as i32);
        c = pass(&c, guides, w, h, 1 << i, sigma_c2, params);
    }
    Ok(c.iter()
        .zip(guides.albedo)
        .zip(colour)
        .zip(guides.depth)
        .map(|(((c, a), original), &z)| {
            if z <= 0.0 {
                *original
            } else {
                let a = floor(*a);
                [c[0] * a[0], c[1] * a[1], c[2] * a[2]]
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A standard normal sample (Box–Muller).
    fn standard_normal(rng: &mut impl Rng) -> f32 {
        let u: f32 = rng.random_range(f32::EPSILON..1.0);
        let v: f32 = rng.random();
        (-2.0 * u.ln()).sqrt() * (std::f32::consts::TAU * v).cos()
    }

    const W: u32 = 96;
    const H: u32 = 64;

    /// The truth and a noisy copy (Gaussian, `sigma` relative to the value) of an image.
    fn noisy(truth: &[[f32; 3]], sigma: f32, seed: u64) -> Vec<[f32; 3]> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        truth
            .iter()
            .map(|t| t.map(|v| v * (1.0 + sigma * standard_normal(&mut rng))))
            .collect()
    }

    fn rmse(a: &[[f32; 3]], b: &[[f32; 3]], pixels: impl Iterator<Item = usize> + Clone) -> f32 {
        let n = pixels.clone().count() as f32;
        let s: f32 = pixels
            .map(|i| (0..3).map(|k| (a[i][k] - b[i][k]).powi(2)).sum::<f32>())
            .sum();
        (s / (3.0 * n)).sqrt()
    }

    /// The true image and its guides: albedo, normals, depth.
    type Scene = (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<f32>);

    /// Two planes meeting at x = W/2 (normals apart by 90 degrees), lit 0.2 and 0.8, a checker albedo.
    fn scene() -> Scene {
        let n = (W * H) as usize;
        let (mut truth, mut albedo, mut normal, mut depth) =
            (Vec::with_capacity(n), Vec::new(), Vec::new(), Vec::new());
        for y in 0..H {
            for x in 0..W {
                let left = x < W / 2;
                let a = if (x / 4 + y / 4) % 2 == 0 { 0.9 } else { 0.3 };
                let light = if left { 0.2 } else { 0.8 };
                truth.push([a * light; 3]);
                albedo.push([a; 3]);
                normal.push(if left {
                    [1.0, 0.0, 0.0]
                } else {
                    [0.0, 0.0, 1.0]
                });
                depth.push(500.0 + x as f32);
            }
        }
        (truth, albedo, normal, depth)
    }

    #[test]
    fn noise_falls_while_edges_and_texture_stay() {
        let (truth, albedo, normal, depth) = scene();
        let input = noisy(&truth, 0.3, 1);
        let g = Guides {
            albedo: &albedo,
            normal: &normal,
            depth: &depth,
        };
        let out = atrous_denoise(&input, &g, W, H, &AtrousParams::DEFAULT).unwrap();
        let all = 0..(W * H) as usize;
        let (before, after) = (rmse(&input, &truth, all.clone()), rmse(&out, &truth, all));
        assert!(after * 4.0 < before, "rmse {before} -> {after}");
        // Within 2 pixels of the crease: no light bleeds across it.
        let edge =
            (0..(W * H) as usize).filter(|i| ((i % W as usize) as i32 - (W / 2) as i32).abs() <= 2);
        let near = rmse(&out, &truth, edge.clone());
        assert!(near < 0.05, "rmse {near} at the crease");
        // The same filter without the normal guide blurs across it.
        let flat = vec![[0.0, 0.0, 1.0]; (W * H) as usize];
        let blind = Guides {
            albedo: &albedo,
            normal: &flat,
            depth: &depth,
        };
        let params = AtrousParams {
            sigma_colour: 100.0,
            sigma_depth: 1e6,
            ..AtrousParams::DEFAULT
        };
        let blurred = atrous_denoise(&input, &blind, W, H, &params).unwrap();
        let bleed = rmse(&blurred, &truth, edge);
        eprintln!("rmse {before} -> {after}; at the crease {near}, unguided {bleed}");
        assert!(
            bleed > 2.0 * near.max(0.02),
            "unguided {bleed} vs guided {near}"
        );
    }

    #[test]
    fn background_stays_and_sizes_are_checked() {
        let (truth, albedo, normal, mut depth) = scene();
        for d in depth.iter_mut().take(W as usize * 8) {
            *d = 0.0;
        }
        let input = noisy(&truth, 0.3, 2);
        let g = Guides {
            albedo: &albedo,
            normal: &normal,
            depth: &depth,
        };
        let out = atrous_denoise(&input, &g, W, H, &AtrousParams::DEFAULT).unwrap();
        assert_eq!(&out[..W as usize * 8], &input[..W as usize * 8]);
        let e = atrous_denoise(&input[1..], &g, W, H, &AtrousParams::DEFAULT).unwrap_err();
        assert_eq!(e.what, "colour");
        assert!(
            e.to_string()
                .contains("6143 pixels, expected 6144 (96 x 64)"),
            "{e}"
        );
    }
}
