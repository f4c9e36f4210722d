//! Mask PNGs: decode any 8/16-bit grey, grey-alpha, RGB(A) or palette PNG to a one-byte-per-pixel mask
//! (non-zero = set; grey masks keep their values, other layouts become 0/255); encode 8-bit grey PNGs without time chunks.

use crate::util::png_frame::PngFrameError;
use std::path::Path;

/// Why a file is not a mask PNG this reader decodes (the message names no file: the caller adds it).
#[derive(Debug, thiserror::Error)]
pub enum MaskPngError {
    /// The OS error is part of the message (not a `source`), so it is printed once.
    #[error("cannot read: {0}")]
    Io(std::io::Error),
    #[error(transparent)]
    Png(#[from] PngFrameError),
    /// A palette image the decoder left unexpanded.
    #[error("palette PNG was not expanded")]
    Palette,
}

/// A decoded mask.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mask {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl Mask {
    pub fn view(&self) -> crate::labels::MaskView<'_> {
        crate::labels::MaskView {
            width: self.width,
            height: self.height,
            data: &self.data,
        }
    }
}

/// Decodes a PNG mask file; errors are human-readable (the caller adds the path).
pub fn read_mask_png(path: &Path) -> Result<Mask, MaskPngError> {
    let bytes = crate::util::bounded_file::read_regular(path).map_err(MaskPngError::Io)?;
    decode_mask_png(&bytes)
}

pub fn decode_mask_png(bytes: &[u8]) -> Result<Mask, MaskPngError> {
    let (info, mut buf) = crate::util::png_frame::decode_png_frame(
        bytes,
        png::Transformations::EXPAND | png::Transformations::STRIP_16,
    )?;
    let (w, h) = (info.width, info.height);
    let channels = match info.color_type {
        png::ColorType::Grayscale => 1,
        png::ColorType::GrayscaleAlpha => 2,
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        png::ColorType::Indexed => return Err(MaskPngError::Palette),
    };
    if channels == 1 && info.line_size == w as usize {
        // 8-bit grey (BOP's masks): the decoded rows are the mask (non-zero = set).
        buf.truncate(w as usize * h as usize);
        return Ok(Mask {
            width: w,
            height: h,
            data: buf,
        });
    }
    let colour = if channels >= 3 { 3 } else { 1 };
    let mut data = Vec::with_capacity(w as usize * h as usize);
    for row in buf.chunks_exact(info.line_size).take(h as usize) {
        data.extend(row.chunks_exact(channels).take(w as usize).map(|px| {
            if px[..colour].iter().any(|&v| v != 0) {
                255
            } else {
                0
            }
        }));
    }
    Ok(Mask {
        width: w,
        height: h,
        data,
    })
}

/// Encodes an 8-bit grey PNG (no time or text chunks: the same pixels give the same bytes), run by
/// run ([`crate::dataset::mask_deflate`]).
pub fn encode_gray_png(width: u32, height: u32, data: &[u8]) -> Vec<u8> {
    crate::dataset::mask_deflate::encode_mask_png(width, height, data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip() {
        let data: Vec<u8> = (0..12u32 * 7)
            .map(|i| if i % 5 == 0 { 255 } else { 0 })
            .collect();
        let png = encode_gray_png(12, 7, &data);
        let m = decode_mask_png(&png).unwrap();
        assert_eq!((m.width, m.height), (12, 7));
        assert_eq!(m.data, data);
        assert!(decode_mask_png(&png[..png.len() / 2]).is_err());
    }
}
