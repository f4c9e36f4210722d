//! Radiance HDR (`.hdr`, RGBE) images, used as equirectangular environment maps: a reader for flat and
//! run-length-encoded scanlines (`-Y H +X W` orientation), a flat writer, and direction look-ups.
//!
//! Map convention (world z up): column u = azimuth `atan2(y, x) / 2pi` (wrapping), row v = polar angle
//! from +z (`acos(z) / pi`), so the image's top row is the zenith.

use crate::util::read_limits::LimitError;
use glam::DVec3;
use std::path::{Path, PathBuf};

/// Why bytes are not a Radiance HDR image this reader decodes.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HdrError {
    #[error("not a Radiance HDR file (no #?RADIANCE header)")]
    NotHdr,
    /// The header ends before its blank line and resolution line.
    #[error("truncated header")]
    TruncatedHeader,
    /// A `FORMAT=` line other than RGBE (`line`: the whole line).
    #[error("unsupported {line} (expected 32-bit_rle_rgbe)")]
    Format { line: String },
    /// A `-Y H +X W` line whose H or W is not a number.
    #[error("bad resolution line `{line}`")]
    BadResolution { line: String },
    /// A resolution line of another orientation.
    #[error("unsupported resolution line `{line}` (expected -Y H +X W)")]
    UnsupportedResolution { line: String },
    /// The declared size is beyond the process's read limits.
    #[error(transparent)]
    Limit(#[from] LimitError),
    /// More rows declared than the pixel data can hold (`bytes`: the pixel data present).
    #[error(
        "the header declares {width}x{height} pixels but only {bytes} bytes of pixel data follow (truncated?)"
    )]
    DeclaredSize {
        width: u32,
        height: u32,
        bytes: usize,
    },
    #[error("truncated pixel data")]
    TruncatedPixels,
    /// A run-length scanline whose header gives another width.
    #[error("scanline {row}: length mismatch")]
    ScanlineLength { row: u32 },
    #[error("scanline {row}: run past the end")]
    RunPastEnd { row: u32 },
    #[error("scanline {row}: bad literal run")]
    BadLiteralRun { row: u32 },
}

/// Why a Radiance HDR file cannot be read; the message starts with the file's path.
#[derive(Debug, thiserror::Error)]
pub enum ReadHdrError {
    /// The OS error is part of the message (not a `source`), so it is printed once.
    #[error("{path}: cannot read: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{path}: {error}")]
    Decode { path: PathBuf, error: HdrError },
}

/// A float RGB image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct EquirectMap {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<[f32; 3]>,
}

fn rgbe_to_rgb(p: [u8; 4]) -> [f32; 3] {
    if p[3] == 0 {
        return [0.0; 3];
    }
    let f = (2f32).powi(p[3] as i32 - 136);
    [p[0] as f32 * f, p[1] as f32 * f, p[2] as f32 * f]
}

fn rgb_to_rgbe(c: [f32; 3]) -> [u8; 4] {
    let m = c[0].max(c[1]).max(c[2]);
    if m < 1e-32 {
        return [0; 4];
    }
    let e = m.log2().floor() as i32 + 1;
    let f = 256.0 / (2f32).powi(e);
    [
        (c[0] * f).min(255.0) as u8,
        (c[1] * f).min(255.0) as u8,
        (c[2] * f).min(255.0) as u8,
        (e + 128) as u8,
    ]
}

/// Decodes a Radiance HDR file.
pub fn decode_hdr(bytes: &[u8]) -> Result<EquirectMap, HdrError> {
    if !(bytes.starts_with(b"#?RADIANCE") || bytes.starts_with(b"#?RGBE")) {
        return Err(HdrError::NotHdr);
    }
    let mut at = 0;
    let mut line = || -> Result<String, HdrError> {
        let end = bytes[at..]
            .iter()
            .position(|&b| b == b'\n')
            .ok_or(HdrError::TruncatedHeader)?;
        let l = String::from_utf8_lossy(&bytes[at..at + end]).into_owned();
        at += end + 1;
        Ok(l)
    };
    loop {
        let l = line()?;
        if l.starts_with("FORMAT=") && l.trim() != "FORMAT=32-bit_rle_rgbe" {
            return Err(HdrError::Format { line: l });
        }
        if l.trim().is_empty() {
            break;
        }
    }
    let res = line()?;
    let parts: Vec<&str> = res.split_whitespace().collect();
    let (h, w) = match parts.as_slice() {
        ["-Y", h, "+X", w] => {
            let bad = |_| HdrError::BadResolution { line: res.clone() };
            (
                h.parse::<u32>().map_err(bad)?,
                w.parse::<u32>().map_err(bad)?,
            )
        }
        _ => return Err(HdrError::UnsupportedResolution { line: res }),
    };
    crate::util::read_limits::ReadPolicy::current()
        .limits
        .check_image(w as u64, h as u64)?;
    let data = &bytes[at..];
    // Every scanline takes at least 4 bytes (flat pixel, or the run-length header plus runs of at most
    // 127 per channel): a header that declares more rows than the data can hold is refused before the
    // pixels are allocated.
    let min_row = (4 + 8 * (w as u64).div_ceil(127)).min(4 * w as u64);
    if (h as u64).saturating_mul(min_row) > data.len() as u64 {
        return Err(HdrError::DeclaredSize {
            width: w,
            height: h,
            bytes: data.len(),
        });
    }
    let mut pos = 0;
    let mut rgb = Vec::with_capacity((w as usize) * (h as usize));
    let mut scan = vec![[0u8; 4]; w as usize];
    let byte = |pos: &mut usize| -> Result<u8, HdrError> {
        let b = *data.get(*pos).ok_or(HdrError::TruncatedPixels)?;
        *pos += 1;
        Ok(b)
    };
    for row in 0..h {
        let head = [
            *data.get(pos).ok_or(HdrError::TruncatedPixels)?,
            *data.get(pos + 1).ok_or(HdrError::TruncatedPixels)?,
        ];
        if (8..=0x7fff).contains(&w) && head == [2, 2] {
            // New run-length encoding: 4 header bytes, then each channel separately.
            let hdr: Vec<u8> = (0..4).map(|_| byte(&mut pos)).collect::<Result<_, _>>()?;
            if ((hdr[2] as u32) << 8 | hdr[3] as u32) != w {
                return Err(HdrError::ScanlineLength { row });
            }
            for c in 0..4 {
                let mut x = 0usize;
                while x < w as usize {
                    let n = byte(&mut pos)?;
                    if n > 128 {
                        let count = (n - 128) as usize;
                        let v = byte(&mut pos)?;
                        if x + count > w as usize {
                            return Err(HdrError::RunPastEnd { row });
                        }
                        for p in &mut scan[x..x + count] {
                            p[c] = v;
                        }
                        x += count;
                    } else {
                        let count = n as usize;
                        if count == 0 || x + count > w as usize {
                            return Err(HdrError::BadLiteralRun { row });
                        }
                        for p in &mut scan[x..x + count] {
                            p[c] = byte(&mut pos)?;
                        }
                        x += count;
                    }
                }
            }
        } else {
            for p in scan.iter_mut() {
                for c in p.iter_mut() {
                    *c = byte(&mut pos)?;
                }
            }
        }
        rgb.extend(scan.iter().map(|p| rgbe_to_rgb(*p)));
    }
    Ok(EquirectMap {
        width: w,
        height: h,
        rgb,
    })
}

/// Reads a Radiance HDR file.
pub fn read_hdr(path: &Path) -> Result<EquirectMap, ReadHdrError> {
    let bytes =
        crate::util::bounded_file::read_regular(path).map_err(|error| ReadHdrError::Io {
            path: path.to_path_buf(),
            error,
        })?;
    decode_hdr(&bytes).map_err(|error| ReadHdrError::Decode {
        path: path.to_path_buf(),
        error,
    })
}

/// Encodes flat (not run-length encoded) RGBE scanlines.
pub fn encode_hdr(map: &EquirectMap) -> Vec<u8> {
    let mut out = format!(
        "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {} +X {}\n",
        map.height, map.width
    )
    .into_bytes();
    for c in &map.rgb {
        out.extend_from_slice(&rgb_to_rgbe(*c));
    }
    out
}

impl EquirectMap {
    /// Bilinear radiance in direction `d` (unit, world z up).
    pub fn sample(&self, d: DVec3) -> [f64; 3] {
        let u = (d.y.atan2(d.x) / std::f64::consts::TAU).rem_euclid(1.0) * self.width as f64 - 0.5;
        let v = (d.z.clamp(-1.0, 1.0).acos() / std::f64::consts::PI) * self.height as f64 - 0.5;
        let (x0, y0) = (u.floor(), v.floor());
        let (fx, fy) = (u - x0, v - y0);
        let w = self.width as i64;
        let at = |x: i64, y: i64| {
            let x = x.rem_euclid(w);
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

    /// The mean radiance of the rows whose polar angle lies in `[a, b]` radians (for background colours).
    pub fn band_mean(&self, a: f64, b: f64) -> [f32; 3] {
        let mut acc = [0f64; 3];
        let mut n = 0usize;
        for y in 0..self.height {
            let theta = (y as f64 + 0.5) / self.height as f64 * std::f64::consts::PI;
            if theta < a || theta > b {
                continue;
            }
            for x in 0..self.width {
                let c = self.rgb[(y * self.width + x) as usize];
                for k in 0..3 {
                    acc[k] += c[k] as f64;
                }
                n += 1;
            }
        }
        acc.map(|v| (v / n.max(1) as f64) as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_round_trip_within_rgbe_precision_and_direction_lookups() {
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
        let back = decode_hdr(&encode_hdr(&map)).unwrap();
        assert_eq!((back.width, back.height), (w, h));
        for (a, b) in map.rgb.iter().zip(&back.rgb) {
            let m = a[0].max(a[1]).max(a[2]);
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() <= m / 128.0, "{a:?} {b:?}");
            }
        }
        // The zenith is the top row; +x is column 0's left edge (azimuth 0).
        let z = map.sample(DVec3::Z);
        assert!((z[1] - 4.0).abs() < 1e-6);
        assert!(decode_hdr(b"P6 not hdr").is_err());
        assert!(decode_hdr(&encode_hdr(&map)[..60]).is_err());
    }

    #[test]
    fn run_length_encoded_scanlines_decode() {
        // One 8-pixel scanline: each channel a run of 8 (128 + 8) of one value.
        let mut f = b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1 +X 8\n".to_vec();
        f.extend_from_slice(&[2, 2, 0, 8]);
        for v in [128u8, 64, 32, 129] {
            f.extend_from_slice(&[136, v]);
        }
        let m = decode_hdr(&f).unwrap();
        assert_eq!(m.rgb.len(), 8);
        // e = 129 -> 2^(129 - 136) = 1/128.
        assert_eq!(m.rgb[5], [1.0, 0.5, 0.25]);
    }
}
