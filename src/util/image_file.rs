//! Reading image files (PNG of any bit depth and colour type, baseline/progressive JPEG) as RGBA8, with
//! errors that name the file.

use std::path::Path;

/// An RGBA8 image.
#[derive(Debug, Clone, PartialEq)]
pub struct Rgba8 {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

/// Reads a PNG or JPEG (by extension: `.jpg`/`.jpeg`, else PNG) as RGBA8.
pub fn read_rgba(path: &Path) -> Result<Rgba8, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let lower = path.to_string_lossy().to_lowercase();
    if lower.ends_with(".jpg") || lower.ends_with(".jpeg") {
        let mut dec = jpeg_decoder::Decoder::new(std::io::Cursor::new(bytes));
        let px = dec
            .decode()
            .map_err(|e| format!("{}: not a valid JPEG: {e}", path.display()))?;
        let info = dec
            .info()
            .ok_or_else(|| format!("{}: no JPEG header", path.display()))?;
        let data: Vec<u8> = match info.pixel_format {
            jpeg_decoder::PixelFormat::RGB24 => px
                .chunks_exact(3)
                .flat_map(|p| [p[0], p[1], p[2], 255])
                .collect(),
            jpeg_decoder::PixelFormat::L8 => px.iter().flat_map(|&g| [g, g, g, 255]).collect(),
            f => {
                return Err(format!(
                    "{}: unsupported JPEG pixel format {f:?}",
                    path.display()
                ))
            }
        };
        return Ok(Rgba8 {
            width: info.width as u32,
            height: info.height as u32,
            data,
        });
    }
    let (info, data) = crate::util::png_frame::decode_png_frame(
        &bytes,
        png::Transformations::EXPAND | png::Transformations::STRIP_16,
    )
    .map_err(|e| format!("{}: {e}", path.display()))?;
    let n = (info.width * info.height) as usize;
    let data: Vec<u8> = match data.len() / n.max(1) {
        1 => data[..n].iter().flat_map(|&g| [g, g, g, 255]).collect(),
        2 => data
            .chunks_exact(2)
            .flat_map(|p| [p[0], p[0], p[0], p[1]])
            .collect(),
        3 => data
            .chunks_exact(3)
            .flat_map(|p| [p[0], p[1], p[2], 255])
            .collect(),
        4 => data[..4 * n].to_vec(),
        _ => return Err(format!("{}: unsupported PNG layout", path.display())),
    };
    Ok(Rgba8 {
        width: info.width,
        height: info.height,
        data,
    })
}
