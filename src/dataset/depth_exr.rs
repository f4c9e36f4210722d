//! Depth as OpenEXR: one FLOAT channel named `Z` (OpenEXR's standard depth channel) holding camera Z in mm
//! (0 = background), uncompressed single-part scanline file, increasing Y. A minimal writer and a reader
//! of exactly what the writer writes (for round trips); full readers (the `OpenEXR` Python package,
//! OpenImageIO) read it as any EXR.

use crate::util::read_limits::LimitError;

const MAGIC: [u8; 4] = [0x76, 0x2f, 0x31, 0x01];

/// Why bytes are not a depth EXR of the layout [`encode_depth_exr`] writes.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ExrError {
    #[error("not an OpenEXR file (bad magic number)")]
    BadMagic,
    /// An attribute name or type runs past the end of the bytes.
    #[error("truncated header")]
    TruncatedHeader,
    /// A 4-byte integer at byte offset `at` lies past the end of the bytes.
    #[error("truncated")]
    Truncated { at: usize },
    #[error("attribute {attribute}: negative size")]
    NegativeSize { attribute: String },
    /// The value of `attribute` runs past the end of the bytes.
    #[error("truncated attribute")]
    TruncatedAttribute { attribute: String },
    #[error("expected one channel named Z")]
    Channels,
    #[error("compressed EXR not supported")]
    Compressed,
    #[error("dataWindow must hold four integers")]
    DataWindowLength,
    #[error("dataWindow is empty ({width}x{height})")]
    EmptyDataWindow { width: i64, height: i64 },
    /// The data window is beyond the process's read limits.
    #[error(transparent)]
    Limit(#[from] LimitError),
    #[error("no dataWindow")]
    NoDataWindow,
    /// The data window needs more bytes than the file has after its header.
    #[error(
        "the dataWindow ({width}x{height}) needs {need} bytes of pixel data, the file has {have}"
    )]
    DeclaredSize {
        width: u32,
        height: u32,
        need: u64,
        have: u64,
    },
    #[error("scanline {row}: unexpected block header")]
    BlockHeader { row: i32 },
    /// Scanline `row`'s pixels run past the end of the bytes.
    #[error("truncated pixels")]
    TruncatedPixels { row: i32 },
}

fn attribute(out: &mut Vec<u8>, name: &str, kind: &str, value: &[u8]) {
    out.extend_from_slice(name.as_bytes());
    out.push(0);
    out.extend_from_slice(kind.as_bytes());
    out.push(0);
    out.extend_from_slice(&(value.len() as i32).to_le_bytes());
    out.extend_from_slice(value);
}

fn box2i(w: u32, h: u32) -> Vec<u8> {
    [0i32, 0, w as i32 - 1, h as i32 - 1]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect()
}

/// Encodes a `width x height` depth image (mm) as an EXR file.
pub fn encode_depth_exr(width: u32, height: u32, z_mm: &[f32]) -> Vec<u8> {
    assert_eq!(z_mm.len(), width as usize * height as usize, "depth size");
    let mut out = Vec::with_capacity(400 + z_mm.len() * 4 + height as usize * 16);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&2u32.to_le_bytes()); // version 2, single-part scanline
    let mut chlist = Vec::new();
    chlist.extend_from_slice(b"Z\0");
    chlist.extend_from_slice(&2i32.to_le_bytes()); // FLOAT
    chlist.extend_from_slice(&[0, 0, 0, 0]); // pLinear + reserved
    chlist.extend_from_slice(&1i32.to_le_bytes());
    chlist.extend_from_slice(&1i32.to_le_bytes());
    chlist.push(0);
    attribute(&mut out, "channels", "chlist", &chlist);
    attribute(&mut out, "compression", "compression", &[0]);
    attribute(&mut out, "dataWindow", "box2i", &box2i(width, height));
    attribute(&mut out, "displayWindow", "box2i", &box2i(width, height));
    attribute(&mut out, "lineOrder", "lineOrder", &[0]);
    attribute(&mut out, "pixelAspectRatio", "float", &1f32.to_le_bytes());
    let centre: Vec<u8> = [0f32, 0.0].iter().flat_map(|v| v.to_le_bytes()).collect();
    attribute(&mut out, "screenWindowCenter", "v2f", &centre);
    attribute(&mut out, "screenWindowWidth", "float", &1f32.to_le_bytes());
    out.push(0);
    let row_bytes = width as u64 * 4;
    let table_end = out.len() as u64 + height as u64 * 8;
    for y in 0..height as u64 {
        out.extend_from_slice(&(table_end + y * (8 + row_bytes)).to_le_bytes());
    }
    for (y, row) in z_mm.chunks_exact(width as usize).enumerate() {
        out.extend_from_slice(&(y as i32).to_le_bytes());
        out.extend_from_slice(&(row_bytes as i32).to_le_bytes());
        for v in row {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// Reads back a file written by [`encode_depth_exr`]: `(width, height, z_mm)`.
pub fn decode_depth_exr(bytes: &[u8]) -> Result<(u32, u32, Vec<f32>), ExrError> {
    if bytes.len() < 8 || bytes[..4] != MAGIC {
        return Err(ExrError::BadMagic);
    }
    let mut at = 8;
    let cstr = |at: &mut usize| -> Result<String, ExrError> {
        let end = bytes[*at..]
            .iter()
            .position(|&b| b == 0)
            .ok_or(ExrError::TruncatedHeader)?;
        let s = String::from_utf8_lossy(&bytes[*at..*at + end]).into_owned();
        *at += end + 1;
        Ok(s)
    };
    let i32_at = |p: usize| -> Result<i32, ExrError> {
        bytes
            .get(p..p + 4)
            .map(|b| i32::from_le_bytes(b.try_into().expect("4 bytes")))
            .ok_or(ExrError::Truncated { at: p })
    };
    let mut window = None;
    loop {
        let name = cstr(&mut at)?;
        if name.is_empty() {
            break;
        }
        let kind = cstr(&mut at)?;
        let size = usize::try_from(i32_at(at)?).map_err(|_| ExrError::NegativeSize {
            attribute: name.clone(),
        })?;
        at += 4;
        let value = at
            .checked_add(size)
            .and_then(|end| bytes.get(at..end))
            .ok_or_else(|| ExrError::TruncatedAttribute {
                attribute: name.clone(),
            })?;
        match (name.as_str(), kind.as_str()) {
            ("channels", _) if !value.starts_with(b"Z\0") || value.len() != 19 => {
                return Err(ExrError::Channels)
            }
            ("compression", _) if value != [0] => return Err(ExrError::Compressed),
            ("dataWindow", "box2i") => {
                let v: Vec<i64> = value
                    .chunks_exact(4)
                    .map(|b| i32::from_le_bytes(b.try_into().expect("4 bytes")) as i64)
                    .collect();
                let [x0, y0, x1, y1] = v[..] else {
                    return Err(ExrError::DataWindowLength);
                };
                let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
                if w <= 0 || h <= 0 {
                    return Err(ExrError::EmptyDataWindow {
                        width: w,
                        height: h,
                    });
                }
                crate::util::read_limits::ReadPolicy::current()
                    .limits
                    .check_image(w as u64, h as u64)?;
                window = Some((w as u32, h as u32));
            }
            _ => {}
        }
        at += size;
    }
    let (w, h) = window.ok_or(ExrError::NoDataWindow)?;
    // Offsets table, then per scanline 8 header bytes and the row: refuse a window the data cannot hold.
    let need = h as u64 * 8 + h as u64 * (8 + 4 * w as u64);
    let have = bytes.len().saturating_sub(at) as u64;
    if need > have {
        return Err(ExrError::DeclaredSize {
            width: w,
            height: h,
            need,
            have,
        });
    }
    at += h as usize * 8;
    let mut z = Vec::with_capacity(w as usize * h as usize);
    for y in 0..h as i32 {
        if i32_at(at)? != y || i32_at(at + 4)? != w as i32 * 4 {
            return Err(ExrError::BlockHeader { row: y });
        }
        at += 8;
        let row = bytes
            .get(at..at + w as usize * 4)
            .ok_or(ExrError::TruncatedPixels { row: y })?;
        z.extend(
            row.chunks_exact(4)
                .map(|b| f32::from_le_bytes(b.try_into().expect("4 bytes"))),
        );
        at += w as usize * 4;
    }
    Ok((w, h, z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let z: Vec<f32> = (0..15).map(|i| i as f32 * 10.25).collect();
        let exr = encode_depth_exr(5, 3, &z);
        assert_eq!(decode_depth_exr(&exr).unwrap(), (5, 3, z));
        assert!(decode_depth_exr(&exr[..exr.len() - 2]).is_err());
        assert!(decode_depth_exr(b"not an exr").is_err());
        // Every byte of the header bit-flipped, and every truncation: an error, never a panic.
        for i in 0..exr.len() {
            for bit in [0x01u8, 0x80] {
                let mut m = exr.clone();
                m[i] ^= bit;
                let _ = decode_depth_exr(&m);
            }
            let _ = decode_depth_exr(&exr[..i]);
        }
    }
}
