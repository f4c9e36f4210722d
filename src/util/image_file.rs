//! Reading image files (PNG of any bit depth and colour type, baseline/progressive JPEG) as RGBA8 through
//! the `image` crate, with its `Limits` set from the read policy (width, height and decoded bytes), so a
//! header that declares a huge image is refused before its pixels are allocated. Errors name the file.

use crate::util::bounded_file::read_regular;
use crate::util::read_limits::{LimitError, ReadLimits, ReadPolicy};
use std::io::Cursor;
use std::path::{Path, PathBuf};

/// Why an image file cannot be read; every message starts with the file's path.
#[derive(Debug, thiserror::Error)]
pub enum ImageFileError {
    /// The file cannot be read (the OS error is part of the message, not a `source`).
    #[error("{path}: cannot read: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    /// Reading the bytes to recognise the format failed.
    #[error("{path}: {error}")]
    Format {
        path: PathBuf,
        error: std::io::Error,
    },
    /// The content is neither PNG nor JPEG.
    #[error("{path}: not a PNG or JPEG image")]
    Unsupported { path: PathBuf },
    /// The header cannot be parsed.
    #[error("{path}: {error}")]
    Header {
        path: PathBuf,
        error: image::ImageError,
    },
    /// The declared size is beyond the read limits.
    #[error("{path}: {error}")]
    Limit { path: PathBuf, error: LimitError },
    /// A PNG too short to hold its IHDR chunk.
    #[error("{path}: truncated PNG header")]
    TruncatedPngHeader { path: PathBuf },
    /// The header declares more pixels than the bytes present can code (`what`: "compressed" for PNG,
    /// "coded" for JPEG; `bytes`: the file's size).
    #[error(
        "{path}: the header declares {width}x{height} pixels, but only {bytes} {what} bytes follow: \
         the file is truncated or its header is wrong"
    )]
    DeclaredSize {
        path: PathBuf,
        width: u32,
        height: u32,
        bytes: usize,
        what: &'static str,
    },
    /// Decoding the pixels failed.
    #[error("{path}: not a valid image: {error}")]
    Decode {
        path: PathBuf,
        error: image::ImageError,
    },
}

impl ImageFileError {
    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            ImageFileError::Io { path, .. }
            | ImageFileError::Format { path, .. }
            | ImageFileError::Unsupported { path }
            | ImageFileError::Header { path, .. }
            | ImageFileError::Limit { path, .. }
            | ImageFileError::TruncatedPngHeader { path }
            | ImageFileError::DeclaredSize { path, .. }
            | ImageFileError::Decode { path, .. } => path,
        }
    }
}

/// An RGBA8 image.
#[derive(Debug, Clone, PartialEq)]
pub struct Rgba8 {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

/// The `image` crate's limits for `limits`: the side and the decoded size of an RGBA16 image (the widest
/// the decoders produce here) of the largest allowed pixel count.
fn decoder_limits(limits: &ReadLimits) -> image::Limits {
    let mut l = image::Limits::default();
    l.max_image_width = Some(limits.max_image_side);
    l.max_image_height = Some(limits.max_image_side);
    l.max_alloc = Some(limits.max_image_pixels.saturating_mul(8));
    l
}

/// A reader of `bytes` whose format is recognised from its content (PNG or JPEG), with the limits set
/// (`None`: for reading the header only, so that our own message names the limit).
fn reader<'a>(
    path: &Path,
    bytes: &'a [u8],
    limits: Option<&ReadLimits>,
) -> Result<image::ImageReader<Cursor<&'a [u8]>>, ImageFileError> {
    let mut r = image::ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|error| ImageFileError::Format {
            path: path.to_path_buf(),
            error,
        })?;
    if !matches!(
        r.format(),
        Some(image::ImageFormat::Png | image::ImageFormat::Jpeg)
    ) {
        return Err(ImageFileError::Unsupported {
            path: path.to_path_buf(),
        });
    }
    if let Some(l) = limits {
        r.limits(decoder_limits(l));
    }
    Ok(r)
}

/// Largest ratio of decoded to compressed bytes deflate can reach (258-byte matches in 1-2 bits each):
/// a PNG whose rows need more than this many times its IDAT bytes cannot be what it declares.
const DEFLATE_MAX_RATIO: u64 = 1032;
/// Pixels a JPEG can code per byte at most (an 8x8 block per component in a few bits), generously.
const JPEG_MAX_PIXELS_PER_BYTE: u64 = 1024;

/// Checks that the bytes present can hold the image the header declares, before the decoder allocates
/// its buffer: the filtered rows of a PNG against its IDAT bytes, the pixels of a JPEG against its size.
fn check_declared_size(
    path: &Path,
    bytes: &[u8],
    format: image::ImageFormat,
    w: u32,
    h: u32,
) -> Result<(), ImageFileError> {
    let (need, have, what) = match format {
        image::ImageFormat::Png => {
            // IHDR: bit depth and colour type give the bits per pixel.
            let bits = match (bytes.get(24), bytes.get(25)) {
                (Some(&d), Some(&c)) => {
                    let channels = match c {
                        0 | 3 => 1,
                        2 => 3,
                        4 => 2,
                        _ => 4,
                    };
                    d.max(1) as u64 * channels
                }
                _ => {
                    return Err(ImageFileError::TruncatedPngHeader {
                        path: path.to_path_buf(),
                    })
                }
            };
            let rows = h as u64 * (1 + (w as u64 * bits).div_ceil(8));
            let mut idat = 0u64;
            let mut at = 8usize;
            while let Some(head) = bytes.get(at..at + 8) {
                let len = u32::from_be_bytes([head[0], head[1], head[2], head[3]]) as u64;
                if &head[4..8] == b"IDAT" {
                    idat += len.min((bytes.len() - at) as u64);
                }
                at = at.saturating_add(12).saturating_add(len as usize);
            }
            (rows, idat.saturating_mul(DEFLATE_MAX_RATIO), "compressed")
        }
        _ => (
            w as u64 * h as u64,
            (bytes.len() as u64).saturating_mul(JPEG_MAX_PIXELS_PER_BYTE),
            "coded",
        ),
    };
    if need > have.saturating_add(1 << 16) {
        return Err(ImageFileError::DeclaredSize {
            path: path.to_path_buf(),
            width: w,
            height: h,
            bytes: bytes.len(),
            what,
        });
    }
    Ok(())
}

/// The width and height an image's header declares, checked against the limits and against the bytes
/// present; no pixel is decoded.
pub fn probe_image(path: &Path, limits: &ReadLimits) -> Result<(u32, u32), ImageFileError> {
    let bytes = read_file(path)?;
    dimensions(path, &bytes, limits)
}

/// The bytes of the regular file `path`.
fn read_file(path: &Path) -> Result<Vec<u8>, ImageFileError> {
    read_regular(path).map_err(|error| ImageFileError::Io {
        path: path.to_path_buf(),
        error,
    })
}

/// The checked dimensions of an image in memory (`path`: the file it was read from).
fn dimensions(
    path: &Path,
    bytes: &[u8],
    limits: &ReadLimits,
) -> Result<(u32, u32), ImageFileError> {
    let r = reader(path, bytes, None)?;
    let format = r.format().expect("checked by reader");
    let (w, h) = r
        .into_dimensions()
        .map_err(|error| ImageFileError::Header {
            path: path.to_path_buf(),
            error,
        })?;
    limits
        .check_image(w as u64, h as u64)
        .map_err(|error| ImageFileError::Limit {
            path: path.to_path_buf(),
            error,
        })?;
    check_declared_size(path, bytes, format, w, h)?;
    Ok((w, h))
}

/// Reads a PNG or JPEG as RGBA8 under the process's read policy.
pub fn read_rgba(path: &Path) -> Result<Rgba8, ImageFileError> {
    read_rgba_with(path, &ReadPolicy::current().limits)
}

/// Reads a PNG or JPEG (recognised by content) as RGBA8 within `limits`.
pub fn read_rgba_with(path: &Path, limits: &ReadLimits) -> Result<Rgba8, ImageFileError> {
    let bytes = read_file(path)?;
    dimensions(path, &bytes, limits)?;
    let r = reader(path, &bytes, Some(limits))?;
    let img = r.decode().map_err(|error| ImageFileError::Decode {
        path: path.to_path_buf(),
        error,
    })?;
    let rgba = img.into_rgba8();
    Ok(Rgba8 {
        width: rgba.width(),
        height: rgba.height(),
        data: rgba.into_raw(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A real 4x4 PNG whose IHDR is rewritten to declare `w` x `h` (CRC fixed).
    fn png_header(w: u32, h: u32) -> Vec<u8> {
        let mut p = crate::util::png_frame::encode_png(
            4,
            4,
            png::ColorType::Rgb,
            png::BitDepth::Eight,
            &[7u8; 48],
        );
        p[16..20].copy_from_slice(&w.to_be_bytes());
        p[20..24].copy_from_slice(&h.to_be_bytes());
        let crc = crc32fast::hash(&p[12..29]);
        p[29..33].copy_from_slice(&crc.to_be_bytes());
        p
    }

    #[test]
    fn small_images_decode_and_huge_headers_are_refused_before_decoding() {
        let dir = tempfile::tempdir().unwrap();
        let ok = dir.path().join("ok.png");
        let px = [10u8, 20, 30, 40, 50, 60];
        std::fs::write(
            &ok,
            crate::util::png_frame::encode_png(
                2,
                1,
                png::ColorType::Rgb,
                png::BitDepth::Eight,
                &px,
            ),
        )
        .unwrap();
        let img = read_rgba_with(&ok, &ReadLimits::DEFAULT).unwrap();
        assert_eq!(img.data, vec![10, 20, 30, 255, 40, 50, 60, 255]);
        assert_eq!(probe_image(&ok, &ReadLimits::DEFAULT).unwrap(), (2, 1));
        let huge = dir.path().join("huge.png");
        std::fs::write(&huge, png_header(1 << 31, 1 << 31)).unwrap();
        for e in [
            probe_image(&huge, &ReadLimits::DEFAULT).unwrap_err(),
            read_rgba_with(&huge, &ReadLimits::DEFAULT).unwrap_err(),
        ] {
            assert!(e.to_string().contains("huge.png"), "{e}");
        }
        let wide = dir.path().join("wide.png");
        std::fs::write(&wide, png_header(20000, 1)).unwrap();
        let e = probe_image(&wide, &ReadLimits::DEFAULT).unwrap_err();
        assert!(e.to_string().contains("16384"), "{e}");
        let tight = ReadLimits {
            max_image_pixels: 1,
            ..ReadLimits::DEFAULT
        };
        assert!(probe_image(&ok, &tight)
            .unwrap_err()
            .to_string()
            .contains("--max-image-pixels"));
        // Within the limits, but more pixels than its compressed bytes can hold.
        let lying = dir.path().join("lying.png");
        std::fs::write(&lying, png_header(16384, 16384)).unwrap();
        let e = read_rgba_with(&lying, &ReadLimits::DEFAULT).unwrap_err();
        assert!(
            e.to_string().contains("truncated or its header is wrong"),
            "{e}"
        );
    }
}
