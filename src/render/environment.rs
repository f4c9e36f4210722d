//! Image-based lighting (CPU side), from the procedural sky or an HDR environment map: the radiance in a
//! direction, the 9 spherical-harmonics coefficients of the irradiance it gives (diffuse), and an
//! equirectangular map prefiltered with the GGX lobe at several roughness levels (specular, split sum),
//! stored as RGBA16F. World frame: z up.

use crate::render::environment_map::EquirectMap;
use crate::render::lighting::Sky;
use glam::DVec3;

/// What the appearance pass takes from the environment: irradiance SH (diffuse), the prefiltered map
/// (specular) and, for a map, the map itself as the background. Computed once per map, or per scene for
/// the procedural sky (whose colours are drawn per scene).
#[derive(Debug, Clone)]
pub struct EnvironmentLighting {
    pub sh: [[f32; 3]; 9],
    /// [`prefiltered_specular`]'s layers.
    pub prefiltered: Vec<u8>,
    /// The map seen behind the scene as an RGBA16F mip chain (level 0 first, linear 2x2 box filter);
    /// `None`: the procedural sky's gradient.
    pub background: Option<Vec<HalfImage>>,
}

/// An RGBA16F image (little-endian half floats, row-major).
#[derive(Debug, Clone, PartialEq)]
pub struct HalfImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl EnvironmentLighting {
    /// The procedural sky's lighting.
    pub fn from_sky(sky: &Sky) -> EnvironmentLighting {
        let env = Environment::Sky(sky);
        EnvironmentLighting {
            sh: irradiance_sh(env),
            prefiltered: prefiltered_specular(env),
            background: None,
        }
    }

    /// A map's lighting: `lighting` for the SH and prefiltered terms (the map with its extracted light
    /// removed, [`crate::render::sun_extraction`]), `background` (the whole map) for what the camera sees.
    pub fn from_map(lighting: &EquirectMap, background: &EquirectMap) -> EnvironmentLighting {
        let env = Environment::Map(lighting);
        EnvironmentLighting {
            sh: irradiance_sh(env),
            prefiltered: prefiltered_specular(env),
            background: Some(float_mip_chain(background)),
        }
    }
}

/// The mip chain of a float map (level 0 first), each level a 2x2 box filter of the previous one in
/// linear radiance, stored as RGBA16F.
pub fn float_mip_chain(map: &EquirectMap) -> Vec<HalfImage> {
    let (mut w, mut h, mut px) = (map.width, map.height, map.rgb.clone());
    let mut out = Vec::new();
    loop {
        let data = px
            .iter()
            .flat_map(|c| [c[0], c[1], c[2], 1.0])
            .flat_map(|v| f32_to_f16(v).to_le_bytes())
            .collect();
        out.push(HalfImage {
            width: w,
            height: h,
            data,
        });
        if w == 1 && h == 1 {
            return out;
        }
        let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
        let mut next = Vec::with_capacity((nw * nh) as usize);
        for y in 0..nh {
            for x in 0..nw {
                let mut acc = [0f32; 3];
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let c = px[((2 * y + dy).min(h - 1) * w + (2 * x + dx).min(w - 1)) as usize];
                    for k in 0..3 {
                        acc[k] += 0.25 * c[k];
                    }
                }
                next.push(acc);
            }
        }
        (w, h, px) = (nw, nh, next);
    }
}

/// Where the environment's radiance comes from.
#[derive(Clone, Copy)]
pub enum Environment<'a> {
    Sky(&'a Sky),
    Map(&'a EquirectMap),
}

impl Environment<'_> {
    /// Radiance (before the intensity scale) in direction `d` (unit, world).
    pub fn radiance(&self, d: DVec3) -> [f64; 3] {
        match self {
            Environment::Sky(s) => sky_radiance(s, d),
            Environment::Map(m) => m.sample(d),
        }
    }
}

/// IEEE half-precision bits of `v` (round to nearest even; overflow to infinity, tiny values to zero).
pub fn f32_to_f16(v: f32) -> u16 {
    let b = v.to_bits();
    let sign = ((b >> 16) & 0x8000) as u16;
    let exp = ((b >> 23) & 0xff) as i32;
    let man = b & 0x7f_ffff;
    if exp == 0xff {
        return sign | 0x7c00 | if man != 0 { 0x200 } else { 0 };
    }
    let e = exp - 127 + 15;
    if e >= 0x1f {
        return sign | 0x7c00;
    }
    if e <= 0 {
        if e < -10 {
            return sign;
        }
        let m = (man | 0x80_0000) >> (1 - e);
        let round = (m >> 13)
            + (((m & 0x1fff) > 0x1000 || ((m & 0x1fff) == 0x1000 && (m >> 13) & 1 == 1)) as u32);
        return sign | round as u16;
    }
    let mut h = ((e as u32) << 10) | (man >> 13);
    let rest = man & 0x1fff;
    if rest > 0x1000 || (rest == 0x1000 && h & 1 == 1) {
        h += 1;
    }
    sign | h as u16
}

/// Roughness levels of the prefiltered map (layer i has roughness i / (LEVELS - 1)).
pub const LEVELS: usize = 6;
/// Size of each prefiltered layer (equirectangular).
pub const ENV_WIDTH: u32 = 64;
pub const ENV_HEIGHT: u32 = 32;

/// Sky radiance (before the sky's intensity scale) in direction `d` (unit, world).
pub fn sky_radiance(sky: &Sky, d: DVec3) -> [f64; 3] {
    let z = d.z.clamp(-1.0, 1.0);
    let mix = |a: [f32; 3], b: [f32; 3], t: f64| {
        [0, 1, 2].map(|k| a[k] as f64 * (1.0 - t) + b[k] as f64 * t)
    };
    if z >= 0.0 {
        // Horizon to zenith, a little brighter just above the horizon.
        mix(sky.horizon, sky.zenith, z.sqrt())
    } else {
        mix(sky.horizon, sky.ground, (-z * 4.0).min(1.0))
    }
}

/// The real SH basis (bands 0-2) at unit direction `d`.
fn sh_basis(d: DVec3) -> [f64; 9] {
    let (x, y, z) = (d.x, d.y, d.z);
    [
        0.282095,
        0.488603 * y,
        0.488603 * z,
        0.488603 * x,
        1.092548 * x * y,
        1.092548 * y * z,
        0.315392 * (3.0 * z * z - 1.0),
        1.092548 * x * z,
        0.546274 * (x * x - y * y),
    ]
}

/// Irradiance SH coefficients: `E(n) = sum_i c_i Y_i(n)` (radiance projected on SH and convolved with the
/// clamped cosine: bands scaled by pi, 2pi/3, pi/4). Lambertian diffuse is `albedo E(n) / pi`.
pub fn irradiance_sh(env: Environment) -> [[f32; 3]; 9] {
    let dirs = crate::geometry::sphere::fibonacci_sphere(4096);
    let mut c = [[0f64; 3]; 9];
    for d in &dirs {
        let l = env.radiance(*d);
        for (ci, y) in c.iter_mut().zip(sh_basis(*d)) {
            for k in 0..3 {
                ci[k] += l[k] * y;
            }
        }
    }
    let w = 4.0 * std::f64::consts::PI / dirs.len() as f64;
    let band = [
        std::f64::consts::PI,
        2.0 * std::f64::consts::PI / 3.0,
        std::f64::consts::PI / 4.0,
    ];
    let mut out = [[0f32; 3]; 9];
    for (i, ci) in c.iter().enumerate() {
        let a = band[if i == 0 {
            0
        } else if i < 4 {
            1
        } else {
            2
        }];
        out[i] = ci.map(|v| (v * w * a) as f32);
    }
    out
}

/// Evaluates irradiance SH at `n` (the tests' CPU check of the shader's SH).
#[cfg(test)]
pub fn eval_sh(c: &[[f32; 3]; 9], n: DVec3) -> [f64; 3] {
    let y = sh_basis(n);
    [0, 1, 2].map(|k| (0..9).map(|i| c[i][k] as f64 * y[i]).sum())
}

fn equirect_dir(u: f64, v: f64) -> DVec3 {
    // u in [0, 1) azimuth, v in [0, 1] from zenith (v = 0) to nadir (v = 1).
    let phi = u * std::f64::consts::TAU;
    let theta = v * std::f64::consts::PI;
    DVec3::new(
        theta.sin() * phi.cos(),
        theta.sin() * phi.sin(),
        theta.cos(),
    )
}

/// The GGX samples of one roughness level in the texel's frame (tangent, bitangent, normal
/// components of the half vector): the same for every texel, so computed once per level.
fn ggx_samples(level: usize) -> Vec<[f64; 3]> {
    let rough = (level as f64 / (LEVELS - 1) as f64).max(0.02);
    let a = rough * rough;
    (0..PREFILTER_SAMPLES)
        .map(|s| {
            let e1 = (s as f64 + 0.5) / PREFILTER_SAMPLES as f64;
            let e2 = (s.reverse_bits() as f64) / 4294967296.0;
            let phi = std::f64::consts::TAU * e2;
            let cos_t = ((1.0 - e1) / (1.0 + (a * a - 1.0) * e1)).sqrt();
            let sin_t = (1.0 - cos_t * cos_t).sqrt();
            [sin_t * phi.cos(), sin_t * phi.sin(), cos_t]
        })
        .collect()
}

/// Samples per texel of the prefiltered specular map (Hammersley points).
const PREFILTER_SAMPLES: u32 = 256;

/// One texel of the prefiltered specular map: the environment around the direction of texel `(i, j)`
/// convolved with the GGX lobe of its level's roughness (N = V = R), by [`ggx_samples`] of that level.
fn prefiltered_texel(env: Environment, samples: &[[f64; 3]], i: u32, j: u32) -> [f64; 3] {
    let n = equirect_dir(
        (i as f64 + 0.5) / ENV_WIDTH as f64,
        (j as f64 + 0.5) / ENV_HEIGHT as f64,
    );
    let up = if n.z.abs() < 0.999 {
        DVec3::Z
    } else {
        DVec3::X
    };
    let tx = up.cross(n).normalize();
    let ty = n.cross(tx);
    let (mut acc, mut wsum) = ([0f64; 3], 0f64);
    for &[hx, hy, hz] in samples {
        let h = tx * hx + ty * hy + n * hz;
        let l = 2.0 * n.dot(h) * h - n;
        let nl = n.dot(l);
        if nl > 0.0 {
            let r = env.radiance(l);
            for k in 0..3 {
                acc[k] += r[k] * nl;
            }
            wsum += nl;
        }
    }
    acc.map(|v| v / wsum.max(1e-12))
}

/// The prefiltered specular map: `LEVELS` RGBA16F layers of `ENV_WIDTH x ENV_HEIGHT` (little-endian
/// bytes), texel by texel as `prefiltered_texel`. The procedural sky depends on elevation only, and the
/// sample frame turns with the texel's azimuth, so one texel per row gives the whole row.
pub fn prefiltered_specular(env: Environment) -> Vec<u8> {
    use rayon::prelude::*;
    let rows: Vec<(usize, u32)> = (0..LEVELS)
        .flat_map(|l| (0..ENV_HEIGHT).map(move |j| (l, j)))
        .collect();
    let samples: Vec<Vec<[f64; 3]>> = (0..LEVELS).map(ggx_samples).collect();
    let rows: Vec<Vec<u8>> = rows
        .par_iter()
        .map(|&(level, j)| {
            let mut out = Vec::with_capacity((ENV_WIDTH * 8) as usize);
            let samples = &samples[level];
            let row_value = match env {
                Environment::Sky(_) => Some(prefiltered_texel(env, samples, 0, j)),
                Environment::Map(_) => None,
            };
            for i in 0..ENV_WIDTH {
                let c = row_value.unwrap_or_else(|| prefiltered_texel(env, samples, i, j));
                for v in c {
                    out.extend_from_slice(&f32_to_f16(v as f32).to_le_bytes());
                }
                out.extend_from_slice(&f32_to_f16(1.0).to_le_bytes());
            }
            out
        })
        .collect();
    rows.concat()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sky() -> Sky {
        Sky {
            zenith: [0.3, 0.5, 0.9],
            horizon: [0.9, 0.9, 0.8],
            ground: [0.2, 0.2, 0.2],
            intensity: 1.0,
        }
    }

    #[test]
    fn sh_irradiance_matches_brute_force_cosine_integration() {
        let s = sky();
        let c = irradiance_sh(Environment::Sky(&s));
        let dirs = crate::geometry::sphere::fibonacci_sphere(20000);
        for n in [
            DVec3::Z,
            -DVec3::Z,
            DVec3::X,
            DVec3::new(0.3, -0.5, 0.8).normalize(),
        ] {
            let mut e = [0f64; 3];
            for d in &dirs {
                let cos = d.dot(n);
                if cos > 0.0 {
                    let l = sky_radiance(&s, *d);
                    for k in 0..3 {
                        e[k] += l[k] * cos;
                    }
                }
            }
            let w = 4.0 * std::f64::consts::PI / dirs.len() as f64;
            let got = eval_sh(&c, n);
            for k in 0..3 {
                // Order-2 SH of the sky (with its sharp horizon): within 10% of the exact irradiance
                // (a wrong band constant would be off by 30% or more).
                let exact = e[k] * w;
                assert!(
                    (got[k] - exact).abs() <= 0.1 * exact,
                    "{n}: {got:?} vs {exact}"
                );
            }
        }
    }

    fn f16_to_f32(h: u16) -> f32 {
        let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
        let e = ((h >> 10) & 0x1f) as i32;
        let m = (h & 0x3ff) as f32;
        sign * match e {
            0 => m / 1024.0 * 2f32.powi(-14),
            31 => f32::INFINITY,
            _ => (1.0 + m / 1024.0) * 2f32.powi(e - 15),
        }
    }

    #[test]
    fn half_floats_round_to_nearest() {
        for v in [0.0f32, 1.0, -2.5, 0.1, 65504.0, 6.1e-5, 3.0e-6, 1234.567] {
            let back = f16_to_f32(f32_to_f16(v));
            assert!((back - v).abs() <= v.abs() * 1e-3 + 6e-8, "{v} -> {back}");
        }
        assert_eq!(f32_to_f16(1.0), 0x3c00);
        assert_eq!(f32_to_f16(1e6), 0x7c00);
    }

    #[test]
    fn an_hdr_map_of_a_constant_sky_lights_like_it() {
        let map = EquirectMap {
            width: 8,
            height: 4,
            rgb: vec![[2.0, 1.0, 0.5]; 32],
        };
        let c = irradiance_sh(Environment::Map(&map));
        // Constant radiance L gives irradiance pi L in every direction.
        for n in [DVec3::Z, -DVec3::X] {
            let e = eval_sh(&c, n);
            assert!((e[0] - 2.0 * std::f64::consts::PI).abs() < 0.05, "{e:?}");
        }
    }

    #[test]
    fn prefiltered_layer_0_is_the_sky_and_rough_layers_are_smoother() {
        let s = sky();
        let bytes = prefiltered_specular(Environment::Sky(&s));
        let half = |b: &[u8]| f16_to_f32(u16::from_le_bytes([b[0], b[1]]));
        let env: Vec<f32> = bytes.chunks_exact(2).map(half).collect();
        let layer = (ENV_WIDTH * ENV_HEIGHT * 4) as usize;
        assert_eq!(env.len(), LEVELS * layer);
        // Top row, layer 0: close to the zenith colour.
        let z = sky_radiance(&s, DVec3::Z);
        assert!((env[2] as f64 - z[2]).abs() < 0.06);
        // The range (sum of RGB, down the first column: zenith, bright horizon, ground) shrinks with
        // roughness: the lobe averages over more of the sky.
        let contrast = |l: usize| {
            let sums: Vec<f32> = (0..ENV_HEIGHT as usize)
                .map(|row| {
                    let o = l * layer + row * 4 * ENV_WIDTH as usize;
                    env[o..o + 3].iter().sum()
                })
                .collect();
            sums.iter().copied().fold(f32::MIN, f32::max)
                - sums.iter().copied().fold(f32::MAX, f32::min)
        };
        assert!(contrast(LEVELS - 1) < contrast(0));
    }

    #[test]
    fn a_sky_row_is_one_value_as_the_full_integration_gives_it() {
        let sky = sky();
        let env = Environment::Sky(&sky);
        for (level, j) in [(0, 3), (2, 15), (5, 30)] {
            let samples = ggx_samples(level);
            let row = prefiltered_texel(env, &samples, 0, j);
            for i in [1, 17, 40, 63] {
                let full = prefiltered_texel(env, &samples, i, j);
                for k in 0..3 {
                    assert!((full[k] - row[k]).abs() <= 1e-9 * row[k].abs().max(1.0));
                }
            }
        }
    }

    #[test]
    fn rough_specular_is_close_to_the_sh_irradiance() {
        // The shader uses E(r) / pi for the specular environment above roughness 0.8 (shaders/pbr.wgsl,
        // ROUGH_ENV): compare with the prefiltered map it replaces, at the plane's roughness 0.85
        // (4.25 levels: a quarter of the way from level 4 to level 5), down the sky's elevations.
        let s = sky();
        let env = Environment::Sky(&s);
        let c = irradiance_sh(env);
        let mut worst = 0.0f64;
        for j in 0..ENV_HEIGHT {
            let (l4, l5) = (
                prefiltered_texel(env, &ggx_samples(4), 0, j),
                prefiltered_texel(env, &ggx_samples(5), 0, j),
            );
            let d = equirect_dir(0.5 / ENV_WIDTH as f64, (j as f64 + 0.5) / ENV_HEIGHT as f64);
            let e = eval_sh(&c, d);
            for k in 0..3 {
                let want = l4[k] + 0.25 * (l5[k] - l4[k]);
                let got = e[k] / std::f64::consts::PI;
                worst = worst.max((got - want).abs() / want.abs().max(1e-6));
            }
        }
        eprintln!("worst relative difference {worst:.3}");
        assert!(worst < 0.15, "{worst}");
    }
}
