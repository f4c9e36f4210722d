//! BOP depth images: 16-bit grey PNGs holding `round(Z / depth_scale)` (0 = no depth).

use crate::util::png_frame::{PngDeflate, PngFrameError};
use std::path::Path;

/// Why a file is not a depth PNG this reader decodes (the message names no file: the caller adds it).
#[derive(Debug, thiserror::Error)]
pub enum DepthPngError {
    /// The OS error is part of the message (not a `source`), so it is printed once.
    #[error("cannot read: {0}")]
    Io(std::io::Error),
    #[error(transparent)]
    Png(#[from] PngFrameError),
    #[error("depth must be a grey PNG, this one is {0:?}")]
    ColourType(png::ColorType),
    #[error("unsupported depth bit depth {0:?}")]
    BitDepth(png::BitDepth),
}

/// A depth image in millimetres (0 = missing).
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    pub width: u32,
    pub height: u32,
    pub mm: Vec<f32>,
}

/// Decodes a 16-bit (or 8-bit) grey depth PNG and scales it by `depth_scale` to millimetres.
pub fn read_depth_png(path: &Path, depth_scale: f64) -> Result<DepthImage, DepthPngError> {
    let bytes = crate::util::bounded_file::read_regular(path).map_err(DepthPngError::Io)?;
    let (info, buf) =
        crate::util::png_frame::decode_png_frame(&bytes, png::Transformations::IDENTITY)?;
    if info.color_type != png::ColorType::Grayscale {
        return Err(DepthPngError::ColourType(info.color_type));
    }
    let (w, h) = (info.width as usize, info.height as usize);
    let mut mm = Vec::with_capacity(w * h);
    for row in buf.chunks_exact(info.line_size).take(h) {
        match info.bit_depth {
            png::BitDepth::Sixteen => mm.extend(
                row.chunks_exact(2)
                    .take(w)
                    .map(|b| (u16::from_be_bytes([b[0], b[1]]) as f64 * depth_scale) as f32),
            ),
            png::BitDepth::Eight => {
                mm.extend(row.iter().take(w).map(|&b| (b as f64 * depth_scale) as f32))
            }
            d => return Err(DepthPngError::BitDepth(d)),
        }
    }
    Ok(DepthImage {
        width: info.width,
        height: info.height,
        mm,
    })
}

/// `round(q)` (halves away from zero) when it lies in [0, 65535], else `None` (NaN included). The
/// same value as `f64::round` without its library call: the integer part by truncation (exact below
/// 2^53), plus one when the fraction, also exact, is at least a half.
#[inline]
pub fn depth_units(q: f64) -> Option<u16> {
    if (0.0..65535.5).contains(&q) {
        let t = q as u32;
        Some((t + (q - t as f64 >= 0.5) as u32) as u16)
    } else if q > -0.5 && q < 0.0 {
        Some(0) // rounds to -0
    } else {
        None
    }
}

/// `depth_units(z / scale)`, mostly without the division: `z * inv_scale` (`inv_scale = 1 / scale`) is
/// within a few ulps of `z / scale`, so it rounds the same way unless it lies within 1e-6 of a
/// half-integer or outside [0, 65535); only those values are divided exactly.
/// (The multiplied rounding and its doubt test are [`units_block_body`]'s, on one value.)
#[inline]
fn depth_units_of(z: f32, scale: f64, inv_scale: f64) -> Option<u16> {
    let mut unit = [0u16];
    if units_block_body(&[z], inv_scale, &mut unit) {
        depth_units(z as f64 / scale)
    } else {
        Some(u16::from_be(unit[0]))
    }
}

/// Pixels per block of [`depth_units_image`]: a block is converted with the multiplication in vector
/// registers, and again exactly, pixel by pixel, when one of its values needs the division.
const UNITS_BLOCK: usize = 16;

/// A depth image in PNG depth units, `round(Z / depth_scale)` (0 = no depth), each held in the byte
/// order of a 16-bit PNG's samples (big-endian), so the PNG encoder reads them in place.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DepthUnits(Vec<u16>);

impl DepthUnits {
    /// Pixel p's value.
    pub fn get(&self, p: usize) -> u16 {
        u16::from_be(self.0[p])
    }

    /// Whether pixel p holds a depth (a value > 0).
    #[inline]
    pub fn is_set(&self, p: usize) -> bool {
        self.0[p] != 0
    }

    /// The image's rows of big-endian samples.
    pub fn png_samples(&self) -> &[u8] {
        bytemuck::cast_slice(&self.0)
    }
}

/// `depth_units(z / depth_scale)` of every pixel, 0 where it does not fit the 16-bit range (NaN
/// included), and how many did not fit. The same values as [`depth_units_of`] pixel by pixel, computed
/// in blocks: each block's multiplied quotients are rounded without branches, and a block where one of
/// them lies outside [0, 65535) or within 1e-6 of a half-integer is redone with [`depth_units_of`].
pub fn depth_units_image(z_mm: &[f32], depth_scale: f64) -> (DepthUnits, usize) {
    let inv_scale = 1.0 / depth_scale;
    let mut units = vec![0u16; z_mm.len()];
    let mut overflow = 0;
    let exact = |z: &[f32], out: &mut [u16], overflow: &mut usize| {
        for (&z, o) in z.iter().zip(out) {
            let v = depth_units_of(z, depth_scale, inv_scale).unwrap_or_else(|| {
                *overflow += 1;
                0
            });
            *o = v.to_be();
        }
    };
    let mut blocks = z_mm.chunks_exact(UNITS_BLOCK);
    let mut outs = units.chunks_exact_mut(UNITS_BLOCK);
    for (z, out) in (&mut blocks).zip(&mut outs) {
        if units_block(z, inv_scale, out) {
            exact(z, out, &mut overflow);
        }
    }
    exact(blocks.remainder(), outs.into_remainder(), &mut overflow);
    (DepthUnits(units), overflow)
}

/// One block of [`depth_units_image`] by the multiplication, without branches; true when a value is
/// doubtful (outside [0, 65535) or within 1e-6 of a half-integer) and the block must be redone exactly.
#[inline(always)]
fn units_block_body(z: &[f32], inv_scale: f64, out: &mut [u16]) -> bool {
    let mut doubtful = false;
    for (&z, o) in z.iter().zip(out.iter_mut()) {
        let q = z as f64 * inv_scale;
        // Clamped first (`max` turns NaN into 0, which `clamp` would keep), so the conversion is exact
        // and needs no saturation.
        #[allow(clippy::manual_clamp)]
        let c = q.max(0.0).min(65535.0);
        // SAFETY: `c` is finite and in [0, 65535], which i32 holds.
        let t = unsafe { c.to_int_unchecked::<i32>() };
        let frac = c - t as f64;
        doubtful |= !(0.0..65535.0).contains(&q) | ((frac - 0.5).abs() <= 1e-6);
        *o = ((t + (frac > 0.5) as i32) as u16).to_be();
    }
    doubtful
}

crate::avx2_kernel!(
    /// [`units_block_body`], vectorised as wide as the CPU allows (the same roundings on every CPU).
    fn units_block(z: &[f32], inv_scale: f64, out: &mut [u16]) -> bool => units_block_body
);

/// A 16-bit grey PNG of depth units, compressed with zlib at level 1 ([`PngDeflate::ZlibLevel1`]).
pub fn encode_depth_units_png(width: u32, height: u32, units: &DepthUnits) -> Vec<u8> {
    crate::util::png_frame::encode_png_with(
        width,
        height,
        png::ColorType::Grayscale,
        png::BitDepth::Sixteen,
        units.png_samples(),
        PngDeflate::ZlibLevel1,
    )
}

/// Encodes `round(Z / depth_scale)` as a 16-bit grey PNG; values that do not fit are written 0 and
/// counted (the second value).
pub fn encode_depth_png(
    width: u32,
    height: u32,
    z_mm: &[f32],
    depth_scale: f64,
) -> (Vec<u8>, usize) {
    let (units, overflow) = depth_units_image(z_mm, depth_scale);
    (encode_depth_units_png(width, height, &units), overflow)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_units_round_as_f64_round_does() {
        use rand_chacha::rand_core::{RngCore, SeedableRng};
        let reference = |q: f64| {
            let r = q.round();
            (0.0..=65535.0).contains(&r).then_some(r as u16)
        };
        let mut edges = vec![
            f64::NAN,
            f64::INFINITY,
            -f64::INFINITY,
            -0.0,
            0.0,
            65535.5,
            65536.0,
        ];
        for k in [0.0, 1.0, 2.0, 65534.0, 65535.0] {
            for d in [
                -0.5,
                0.5,
                0.49999999999999994,
                -0.49999999999999994,
                0.5000000000000001,
            ] {
                edges.push(k + d);
            }
            edges.push(f64::from_bits((k + 0.5).to_bits() - 1));
            edges.push(f64::from_bits((k + 0.5).to_bits() + 1));
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let random = (0..200_000).map(|_| {
            let z = (rng.next_u32() as f64 / u32::MAX as f64) * 7000.0 - 5.0;
            (z as f32) as f64 / 0.1
        });
        for q in edges.into_iter().chain(random) {
            assert_eq!(depth_units(q), reference(q), "{q:?}");
        }
    }

    #[test]
    fn the_multiplied_depth_rounds_as_the_divided_one() {
        use rand_chacha::rand_core::{RngCore, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for scale in [0.1, 1.0, 0.05, 0.25, 1.0 / 3.0] {
            let inv = 1.0 / scale;
            let mut zs: Vec<f32> = vec![0.0, -0.0, f32::NAN, f32::INFINITY, -1.0, 1e9];
            for _ in 0..100_000 {
                zs.push((rng.next_u32() as f64 / u32::MAX as f64 * 7000.0) as f32);
                // Depths whose quotient lies at or next to a half-integer.
                let k = (rng.next_u32() % 65600) as f64 + 0.5;
                let z = (k * scale) as f32;
                zs.extend([
                    z,
                    f32::from_bits(z.to_bits() + 1),
                    f32::from_bits(z.to_bits() - 1),
                ]);
            }
            for z in zs {
                assert_eq!(
                    depth_units_of(z, scale, inv),
                    depth_units(z as f64 / scale),
                    "z {z:?} scale {scale}"
                );
            }
        }
    }

    #[test]
    fn the_image_conversion_equals_the_pixel_one() {
        use rand_chacha::rand_core::{RngCore, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for scale in [0.1, 1.0, 1.0 / 3.0] {
            // Smooth depths (whole blocks on the fast path), with special and half-integer values
            // scattered through them (their blocks on the exact one), and a length that leaves a
            // remainder.
            let mut zs: Vec<f32> = (0..40_003)
                .map(|i| 400.0 + (i as f32) * 0.037 + (rng.next_u32() % 7) as f32)
                .collect();
            for _ in 0..300 {
                let i = rng.next_u32() as usize % zs.len();
                let k = (rng.next_u32() % 65600) as f64 + 0.5;
                zs[i] = match rng.next_u32() % 5 {
                    0 => f32::NAN,
                    1 => -3.0,
                    2 => 1e9,
                    3 => f32::INFINITY,
                    _ => (k * scale) as f32,
                };
            }
            let (units, overflow) = depth_units_image(&zs, scale);
            let mut want_overflow = 0;
            for (p, z) in zs.iter().enumerate() {
                let want = depth_units(*z as f64 / scale).unwrap_or_else(|| {
                    want_overflow += 1;
                    0
                });
                assert_eq!(units.get(p), want, "z {z:?} scale {scale}");
                assert_eq!(units.is_set(p), want > 0);
                assert_eq!(units.png_samples()[2 * p..2 * p + 2], want.to_be_bytes());
            }
            assert_eq!(overflow, want_overflow);
            assert!(overflow > 0);
        }
    }

    #[test]
    fn depth_round_trip_and_overflow() {
        let z = [0.0f32, 100.04, 6553.5, 7000.0];
        let (png, overflow) = encode_depth_png(2, 2, &z, 0.1);
        assert_eq!(overflow, 1);
        let dir = std::env::temp_dir().join(format!("vapo-depth-{}.png", std::process::id()));
        std::fs::write(&dir, &png).unwrap();
        let d = read_depth_png(&dir, 0.1).unwrap();
        std::fs::remove_file(&dir).unwrap();
        assert_eq!(d.mm, vec![0.0, 100.0, 6553.5, 0.0]);
    }
}
