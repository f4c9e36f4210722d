//! Depth as OpenEXR, written by the `exr` crate: one FLOAT channel named `Z` (OpenEXR's standard depth
//! channel) holding camera Z in mm (0 = background), uncompressed single-part scanline file, increasing Y.
//! Readers (the `OpenEXR` Python package, OpenImageIO, the `exr` crate) read it as any EXR.

use exr::prelude::*;

/// Why a depth EXR could not be read back.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DepthExrError {
    /// The `exr` crate refused the bytes (its message).
    #[error("OpenEXR: {0}")]
    Exr(String),
}

/// Encodes a `width x height` depth image (mm) as an EXR file.
pub fn encode_depth_exr(width: u32, height: u32, z_mm: &[f32]) -> Vec<u8> {
    assert_eq!(z_mm.len(), width as usize * height as usize, "depth size");
    let w = width as usize;
    let channels = SpecificChannels::build()
        .with_channel("Z")
        .with_pixel_fn(|p: Vec2<usize>| (z_mm[p.y() * w + p.x()],));
    let image = Image::from_encoded_channels(
        (width as usize, height as usize),
        Encoding::UNCOMPRESSED,
        channels,
    );
    let mut out = std::io::Cursor::new(Vec::with_capacity(
        600 + z_mm.len() * 4 + height as usize * 16,
    ));
    image
        .write()
        .non_parallel()
        .to_buffered(&mut out)
        .expect("writing an uncompressed EXR to memory does not fail");
    out.into_inner()
}

/// Reads a depth EXR's `Z` channel: `(width, height, z_mm)` (round trips and tests).
pub fn decode_depth_exr(bytes: &[u8]) -> std::result::Result<(u32, u32, Vec<f32>), DepthExrError> {
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .specific_channels()
        .required("Z")
        .collect_pixels(
            |res, _| (res.width(), vec![0f32; res.width() * res.height()]),
            |(w, z): &mut (usize, Vec<f32>), p, (v,): (f32,)| z[p.y() * *w + p.x()] = v,
        )
        .first_valid_layer()
        .all_attributes()
        .non_parallel()
        .from_buffered(std::io::Cursor::new(bytes))
        .map_err(|e| DepthExrError::Exr(e.to_string()))?;
    let (w, z) = image.layer_data.channel_data.pixels;
    Ok((w as u32, (z.len() / w.max(1)) as u32, z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_round_trips_uncompressed_with_one_z_channel() {
        let (w, h) = (7u32, 5u32);
        let z: Vec<f32> = (0..35)
            .map(|i| {
                if i % 4 == 0 {
                    0.0
                } else {
                    300.0 + i as f32 * 0.37
                }
            })
            .collect();
        let bytes = encode_depth_exr(w, h, &z);
        let meta = MetaData::read_from_buffered(std::io::Cursor::new(&bytes), true).unwrap();
        let header = &meta.headers[0];
        assert_eq!(header.compression, Compression::Uncompressed);
        assert_eq!(header.channels.list.len(), 1);
        assert_eq!(header.channels.list[0].name.to_string(), "Z");
        assert_eq!(header.channels.list[0].sample_type, SampleType::F32);
        // Uncompressed float32: the pixels take 4 bytes each after the header and offset table.
        assert!(bytes.len() >= 35 * 4 + 5 * 8);
        assert_eq!(decode_depth_exr(&bytes).unwrap(), (w, h, z));
        assert!(decode_depth_exr(&bytes[..bytes.len() / 2]).is_err());
    }
}
