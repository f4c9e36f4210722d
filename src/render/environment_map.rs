//! Equirectangular environment maps: readers of OpenEXR (the `exr` crate) and Radiance HDR (the
//! `image` crate) bounded by the process's read limits, a Radiance writer (for tests and fixtures),
//! direction look-ups and the luminance normalisation of DESIGN section 7.
//!
//! Map convention (world z up): column u = azimuth `atan2(y, x) / 2pi` (wrapping), row v = polar angle
//! from +z (`acos(z) / pi`), so the image's top row is the zenith (Poly Haven's and Blender's layout).

use crate::util::read_limits::{LimitError, ReadLimits, ReadPolicy};
use glam::DVec3;
use std::path::{Path, PathBuf};

/// Most decoded pixels per byte of a compressed EXR (deflate's ratio is at most ~1032:1 and a pixel of
/// half RGB is 6 bytes): a header declaring more than the bytes present could hold is refused before the
/// pixels are allocated.
const EXR_PIXELS_PER_BYTE: u64 = 1024;

/// A float RGB image, row-major, top row = zenith.
#[derive(Debug, Clone, PartialEq)]
pub struct EquirectMap {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<[f32; 3]>,
}

/// Why bytes are not an environment map these readers decode.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MapDecodeError {
    #[error(
        "not an OpenEXR (.exr) or Radiance HDR (.hdr) file (expected the EXR magic number or a \
         #?RADIANCE header)"
    )]
    UnknownFormat,
    /// The declared size is beyond the process's read limits.
    #[error(transparent)]
    Limit(#[from] LimitError),
    /// More pixels declared than the bytes present can hold.
    #[error(
        "the header declares {width}x{height} pixels but only {bytes} bytes of pixel data follow \
         (truncated?)"
    )]
    DeclaredSize {
        width: u32,
        height: u32,
        bytes: usize,
    },
    /// The `exr` crate refused the file (its message).
    #[error("OpenEXR: {0}")]
    Exr(String),
    /// An EXR without the three colour channels.
    #[error("OpenEXR: expected channels R, G and B (found {found})")]
    ExrChannels { found: String },
    /// The `image` crate's Radiance decoder refused the file (its message).
    #[error("Radiance HDR: {0}")]
    Hdr(String),
}

/// Why an environment map file cannot be read; the message starts with the file's path.
#[derive(Debug, thiserror::Error)]
pub enum ReadMapError {
    /// The OS error is part of the message (not a `source`), so it is printed once.
    #[error("{path}: cannot read: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{path}: {error}")]
    Decode {
        path: PathBuf,
        error: MapDecodeError,
    },
}

/// Decodes an OpenEXR or Radiance HDR map (by its magic bytes) under the process's read limits.
/// Non-finite and negative values (lossy codecs, broken captures) read as 0.
pub fn decode_environment_map(bytes: &[u8]) -> Result<EquirectMap, MapDecodeError> {
    let limits = ReadPolicy::current().limits;
    if bytes.starts_with(&[0x76, 0x2f, 0x31, 0x01]) {
        decode_exr(bytes, &limits)
    } else if bytes.starts_with(b"#?RADIANCE") || bytes.starts_with(b"#?RGBE") {
        decode_hdr(bytes, &limits)
    } else {
        Err(MapDecodeError::UnknownFormat)
    }
}

/// Reads an environment map file (`.exr` or `.hdr`).
pub fn read_environment_map(path: &Path) -> Result<EquirectMap, ReadMapError> {
    let bytes =
        crate::util::bounded_file::read_regular(path).map_err(|error| ReadMapError::Io {
            path: path.to_path_buf(),
            error,
        })?;
    decode_environment_map(&bytes).map_err(|error| ReadMapError::Decode {
        path: path.to_path_buf(),
        error,
    })
}

fn clean(v: f32) -> f32 {
    if v.is_finite() && v > 0.0 {
        v
    } else {
        0.0
    }
}

/// The first layer's R, G, B channels, converted to f32 by the `exr` crate.
fn decode_exr(bytes: &[u8], limits: &ReadLimits) -> Result<EquirectMap, MapDecodeError> {
    use exr::prelude::*;
    let exr_error = |e: exr::error::Error| MapDecodeError::Exr(e.to_string());
    let meta =
        MetaData::read_from_buffered(std::io::Cursor::new(bytes), false).map_err(exr_error)?;
    let header = meta
        .headers
        .first()
        .ok_or_else(|| MapDecodeError::Exr("no layers".into()))?;
    let size = header.layer_size;
    let (w, h) = (size.width() as u64, size.height() as u64);
    limits.check_image(w, h)?;
    if w * h > (bytes.len() as u64).saturating_mul(EXR_PIXELS_PER_BYTE) {
        return Err(MapDecodeError::DeclaredSize {
            width: w as u32,
            height: h as u32,
            bytes: bytes.len(),
        });
    }
    let names: Vec<String> = header
        .channels
        .list
        .iter()
        .map(|c| c.name.to_string())
        .collect();
    if !["R", "G", "B"].iter().all(|n| names.iter().any(|c| c == n)) {
        return Err(MapDecodeError::ExrChannels {
            found: names.join(", "),
        });
    }
    // The `exr` crate has no unsafe code but may panic on input it does not expect: a panic is a
    // refusal here, never the process's end.
    let read = std::panic::catch_unwind(|| {
        read()
            .no_deep_data()
            .largest_resolution_level()
            .rgb_channels(
                |res, _| {
                    (
                        res.width() as u32,
                        vec![[0f32; 3]; res.width() * res.height()],
                    )
                },
                |(w, px): &mut (u32, Vec<[f32; 3]>), pos, (r, g, b): (f32, f32, f32)| {
                    px[pos.y() * *w as usize + pos.x()] = [clean(r), clean(g), clean(b)];
                },
            )
            .first_valid_layer()
            .all_attributes()
            .from_buffered(std::io::Cursor::new(bytes))
    });
    let image = match read {
        Ok(r) => r.map_err(exr_error)?,
        Err(_) => {
            return Err(MapDecodeError::Exr(
                "the decoder failed on this file".into(),
            ))
        }
    };
    let (width, rgb) = image.layer_data.channel_data.pixels;
    Ok(EquirectMap {
        width,
        height: (rgb.len() / width.max(1) as usize) as u32,
        rgb,
    })
}

/// A Radiance HDR file through the `image` crate's decoder.
fn decode_hdr(bytes: &[u8], limits: &ReadLimits) -> Result<EquirectMap, MapDecodeError> {
    use image::ImageDecoder;
    let hdr_error = |e: image::ImageError| MapDecodeError::Hdr(e.to_string());
    let decoder =
        image::codecs::hdr::HdrDecoder::new(std::io::Cursor::new(bytes)).map_err(hdr_error)?;
    let (w, h) = decoder.dimensions();
    limits.check_image(w as u64, h as u64)?;
    // Every scanline takes at least 4 bytes per pixel flat, or the run-length header plus runs of at
    // most 127 per channel: a header that declares more rows than the data can hold is refused before
    // the pixels are allocated.
    let min_row = (4 + 8 * (w as u64).div_ceil(127)).min(4 * w as u64);
    if (h as u64).saturating_mul(min_row) > bytes.len() as u64 {
        return Err(MapDecodeError::DeclaredSize {
            width: w,
            height: h,
            bytes: bytes.len(),
        });
    }
    let mut buf = vec![0u8; decoder.total_bytes() as usize];
    decoder.read_image(&mut buf).map_err(hdr_error)?;
    let rgb = buf
        .chunks_exact(12)
        .map(|p| {
            let f = |k: usize| clean(f32::from_ne_bytes([p[k], p[k + 1], p[k + 2], p[k + 3]]));
            [f(0), f(4), f(8)]
        })
        .collect();
    Ok(EquirectMap {
        width: w,
        height: h,
        rgb,
    })
}

/// Encodes a map as Radiance HDR (the `image` crate's encoder): test fixtures and hand-made maps.
pub fn encode_hdr(map: &EquirectMap) -> Vec<u8> {
    let pixels: Vec<image::Rgb<f32>> = map.rgb.iter().map(|c| image::Rgb(*c)).collect();
    let mut out = Vec::new();
    image::codecs::hdr::HdrEncoder::new(&mut out)
        .encode(&pixels, map.width as usize, map.height as usize)
        .expect("writing to a Vec does not fail");
    out
}

/// Rec. 709 luminance of linear RGB.
pub fn luminance(c: [f32; 3]) -> f64 {
    0.2126 * c[0] as f64 + 0.7152 * c[1] as f64 + 0.0722 * c[2] as f64
}

impl EquirectMap {
    /// The direction (unit, world z up) of the centre of pixel `(x, y)`.
    pub fn direction(&self, x: u32, y: u32) -> DVec3 {
        let phi = (x as f64 + 0.5) / self.width as f64 * std::f64::consts::TAU;
        let theta = (y as f64 + 0.5) / self.height as f64 * std::f64::consts::PI;
        DVec3::new(
            theta.sin() * phi.cos(),
            theta.sin() * phi.sin(),
            theta.cos(),
        )
    }

    /// The solid angle (sr) of a pixel of row `y`.
    pub fn pixel_solid_angle(&self, y: u32) -> f64 {
        let dtheta = std::f64::consts::PI / self.height as f64;
        let dphi = std::f64::consts::TAU / self.width as f64;
        let theta = (y as f64 + 0.5) * dtheta;
        // Exact for the row's band: 2 sin(theta) sin(dtheta / 2) dphi.
        2.0 * theta.sin() * (0.5 * dtheta).sin() * dphi
    }

    /// The mean luminance over the sphere (solid-angle weighted).
    pub fn mean_luminance(&self) -> f64 {
        let mut acc = 0.0;
        for y in 0..self.height {
            let row = &self.rgb[(y * self.width) as usize..((y + 1) * self.width) as usize];
            acc += self.pixel_solid_angle(y) * row.iter().map(|c| luminance(*c)).sum::<f64>();
        }
        acc / (4.0 * std::f64::consts::PI)
    }

    /// The map scaled to mean luminance `target` (unchanged when it is black).
    pub fn normalised(mut self, target: f64) -> EquirectMap {
        let mean = self.mean_luminance();
        if mean > 0.0 {
            let s = (target / mean) as f32;
            for c in &mut self.rgb {
                *c = c.map(|v| v * s);
            }
        }
        self
    }

    /// Bilinear radiance in direction `d` (unit, world z up).
    pub fn sample(&self, d: DVec3) -> [f64; 3] {
        // `atan2 / TAU` lies in [-0.5, 0.5], so `rem_euclid(1.0)` is this one addition (the same value).
        let turn = d.y.atan2(d.x) / std::f64::consts::TAU;
        let turn = if turn < 0.0 { turn + 1.0 } else { turn };
        let u = turn * self.width as f64 - 0.5;
        let v = (d.z.clamp(-1.0, 1.0).acos() / std::f64::consts::PI) * self.height as f64 - 0.5;
        let (x0, y0) = (u.floor(), v.floor());
        let (fx, fy) = (u - x0, v - y0);
        let w = self.width as i64;
        // Columns x0 and x0 + 1 lie in [-1, w]: one wrap instead of `rem_euclid`'s division.
        let at = |x: i64, y: i64| {
            let x = if x < 0 {
                x + w
            } else if x >= w {
                x - w
            } else {
                x
            };
            let y = y.clamp(0, self.height as i64 - 1);
            self.rgb[(y * w + x) as usize]
        };
        let (x0, y0) = (x0 as i64, y0 as i64);
        let mut out = [0.0; 3];
        for (k, o) in out.iter_mut().enumerate() {
            let top = at(x0, y0)[k] as f64 * (1.0 - fx) + at(x0 + 1, y0)[k] as f64 * fx;
            let bottom = at(x0, y0 + 1)[k] as f64 * (1.0 - fx) + at(x0 + 1, y0 + 1)[k] as f64 * fx;
            *o = top * (1.0 - fy) + bottom * fy;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Flat RGBE scanlines written by hand (the format's definition, independent of any decoder).
    fn flat_rgbe(w: u32, h: u32, px: &[[u8; 4]]) -> Vec<u8> {
        let mut f = format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n").into_bytes();
        for p in px {
            f.extend_from_slice(p);
        }
        f
    }

    #[test]
    fn radiance_pixels_decode_to_their_rgbe_values() {
        let (w, h) = (4u32, 2u32);
        let px: Vec<[u8; 4]> = (0..8u8).map(|i| [10 + i, 200 - i, 128, 120 + i]).collect();
        let m = decode_environment_map(&flat_rgbe(w, h, &px)).unwrap();
        assert_eq!((m.width, m.height), (w, h));
        for (p, c) in px.iter().zip(&m.rgb) {
            // RGBE: value = (mantissa + 0.5) * 2^(e - 136), as Greg Ward's reference decoder (and
            // the `image` crate) reads it; within one mantissa step of mantissa * 2^(e - 136).
            let f = 2f64.powi(p[3] as i32 - 136);
            for k in 0..3 {
                let lo = p[k] as f64 * f;
                assert!(
                    (c[k] as f64) >= lo - 1e-9 && (c[k] as f64) <= lo + f,
                    "{p:?} {c:?}"
                );
            }
        }
    }

    #[test]
    fn run_length_encoded_scanlines_decode() {
        // One 8-pixel scanline: each channel a run of 8 (128 + 8) of one value.
        let mut f = b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1 +X 8\n".to_vec();
        f.extend_from_slice(&[2, 2, 0, 8]);
        for v in [128u8, 64, 32, 129] {
            f.extend_from_slice(&[136, v]);
        }
        let m = decode_environment_map(&f).unwrap();
        assert_eq!(m.rgb.len(), 8);
        let f = 2f32.powi(129 - 136);
        assert!((m.rgb[5][0] - 128.0 * f).abs() <= f);
        assert!((m.rgb[5][2] - 32.0 * f).abs() <= f);
    }

    #[test]
    fn the_writer_round_trips_and_direction_lookups_follow_the_convention() {
        let (w, h) = (16u32, 8u32);
        let rgb: Vec<[f32; 3]> = (0..w * h)
            .map(|p| {
                let (x, y) = (p % w, p / w);
                [
                    0.1 + x as f32,
                    4.0 * (y as f32 + 1.0),
                    0.001 + (x * y) as f32 * 0.5,
                ]
            })
            .collect();
        let map = EquirectMap {
            width: w,
            height: h,
            rgb,
        };
        let back = decode_environment_map(&encode_hdr(&map)).unwrap();
        assert_eq!((back.width, back.height), (w, h));
        for (a, b) in map.rgb.iter().zip(&back.rgb) {
            let m = a[0].max(a[1]).max(a[2]);
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() <= m / 64.0, "{a:?} {b:?}");
            }
        }
        // The zenith is the top row.
        assert!((map.sample(DVec3::Z)[1] - 4.0).abs() < 1e-6);
        // Pixel (x, y)'s direction samples pixel (x, y).
        let d = map.direction(5, 3);
        let s = map.sample(d);
        assert!((s[0] - map.rgb[3 * 16 + 5][0] as f64).abs() < 1e-4);
        assert!(decode_environment_map(b"P6 not a map").is_err());
        assert!(decode_environment_map(&encode_hdr(&map)[..60]).is_err());
    }

    #[test]
    fn solid_angles_sum_to_the_sphere_and_normalising_sets_the_mean() {
        let map = EquirectMap {
            width: 32,
            height: 16,
            rgb: (0..512).map(|i| [i as f32 / 100.0, 0.5, 2.0]).collect(),
        };
        let total: f64 = (0..16).map(|y| 32.0 * map.pixel_solid_angle(y)).sum();
        assert!((total - 4.0 * std::f64::consts::PI).abs() < 1e-9);
        let n = map.normalised(0.75);
        assert!((n.mean_luminance() - 0.75).abs() < 1e-5);
    }

    #[test]
    fn a_declared_size_beyond_the_bytes_is_refused_before_allocating() {
        let f = b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 16000 +X 16000\n\x02\x02";
        assert!(matches!(
            decode_environment_map(f),
            Err(MapDecodeError::DeclaredSize { .. })
        ));
    }
}
