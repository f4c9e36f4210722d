//! Decoding the first frame of a PNG with human-readable errors (the caller adds the path).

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
    let mut buf = vec![0u8; reader.output_buffer_size()];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| format!("corrupt PNG data: {e}"))?;
    Ok((info, buf))
}
