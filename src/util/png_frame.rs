//! PNG frames: decoding the first frame with human-readable errors (the caller adds the path), and
//! encoding images canonically (no time or text chunks: the same pixels give the same bytes).

/// Decodes the first frame of `bytes` with `transformations`; returns the frame info and its rows.
pub fn decode_png_frame(
    bytes: &[u8],
    transformations: png::Transformations,
) -> Result<(png::OutputInfo, Vec<u8>), String> {
    let mut dec = png::Decoder::new(std::io::Cursor::new(bytes));
    dec.set_transformations(transformations);
    let mut reader = dec
        .read_info()
        .map_err(|e| format!("not a valid PNG: {e}"))?;
    let (w, h) = (reader.info().width, reader.info().height);
    crate::util::read_limits::ReadPolicy::current()
        .limits
        .check_image(w as u64, h as u64)?;
    let mut buf = Vec::new();
    buf.try_reserve_exact(reader.output_buffer_size())
        .map_err(|_| format!("a {w}x{h} PNG does not fit in memory"))?;
    buf.resize(reader.output_buffer_size(), 0);
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| format!("corrupt PNG data: {e}"))?;
    Ok((info, buf))
}

/// Encodes a grey image of `depth` bits (rows of big-endian samples for 16 bits).
pub fn encode_gray_png(width: u32, height: u32, depth: png::BitDepth, data: &[u8]) -> Vec<u8> {
    encode_png(width, height, png::ColorType::Grayscale, depth, data)
}

/// Encodes an image of the given colour type and bit depth.
pub fn encode_png(
    width: u32,
    height: u32,
    color: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width, height);
        enc.set_color(color);
        enc.set_depth(depth);
        enc.set_compression(png::Compression::Fast);
        let mut w = enc.write_header().expect("writing to a Vec cannot fail");
        w.write_image_data(data)
            .expect("buffer size matches the header");
    }
    out
}
