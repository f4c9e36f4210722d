//! PNG frames: decoding the first frame with human-readable errors (the caller adds the path), and
//! encoding images canonically (no time or text chunks: the same pixels give the same bytes).

use crate::util::read_limits::LimitError;

/// Why a PNG frame could not be decoded (the message names no file: the caller adds the path).
#[derive(Debug, thiserror::Error)]
pub enum PngFrameError {
    /// The signature or a header chunk is wrong.
    #[error("not a valid PNG: {0}")]
    Header(png::DecodingError),
    /// The declared size is beyond the process's read limits.
    #[error(transparent)]
    Limit(#[from] LimitError),
    /// The decoded frame's buffer cannot be allocated.
    #[error("a {width}x{height} PNG does not fit in memory")]
    OutOfMemory { width: u32, height: u32 },
    /// The image data is corrupt or truncated.
    #[error("corrupt PNG data: {0}")]
    Data(png::DecodingError),
}

/// Decodes the first frame of `bytes` with `transformations`; returns the frame info and its rows.
pub fn decode_png_frame(
    bytes: &[u8],
    transformations: png::Transformations,
) -> Result<(png::OutputInfo, Vec<u8>), PngFrameError> {
    let mut dec = png::Decoder::new(std::io::Cursor::new(bytes));
    dec.set_transformations(transformations);
    let mut reader = dec.read_info().map_err(PngFrameError::Header)?;
    let (w, h) = (reader.info().width, reader.info().height);
    crate::util::read_limits::ReadPolicy::current()
        .limits
        .check_image(w as u64, h as u64)?;
    let oom = PngFrameError::OutOfMemory {
        width: w,
        height: h,
    };
    // `None`: the size overflows usize.
    let Some(size) = reader.output_buffer_size() else {
        return Err(oom);
    };
    let mut buf = Vec::new();
    buf.try_reserve_exact(size).map_err(|_| oom)?;
    buf.resize(size, 0);
    let info = reader.next_frame(&mut buf).map_err(PngFrameError::Data)?;
    Ok((info, buf))
}

/// How a PNG's image data is filtered and compressed. Both use the Sub filter (each byte minus the byte
/// one pixel to the left), and both write the same bytes on every CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PngDeflate {
    /// fdeflate's ultra-fast mode: runs of zeros and fixed literal codes, no other matches. The fastest
    /// for images that are mostly constant (masks); what every PNG of this project used before issue 20.
    Fdeflate,
    /// zlib (the zlib-rs back end of flate2) at level 1: LZ77 matches as well. On rendered depth images
    /// it is faster than fdeflate and writes files 2.3 times smaller (BENCHMARKS.md, "pipeline"). Its
    /// output does not depend on the CPU: the hash is a fixed multiplication, and the SIMD code only
    /// compares bytes (match lengths) and adds, exactly.
    ZlibLevel1,
}

/// Encodes a grey image of `depth` bits (rows of big-endian samples for 16 bits) with fdeflate.
pub fn encode_gray_png(width: u32, height: u32, depth: png::BitDepth, data: &[u8]) -> Vec<u8> {
    encode_png(width, height, png::ColorType::Grayscale, depth, data)
}

/// Encodes an image of the given colour type and bit depth with fdeflate.
pub fn encode_png(
    width: u32,
    height: u32,
    color: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Vec<u8> {
    encode_png_with(width, height, color, depth, data, PngDeflate::Fdeflate)
}

/// Encodes an image of the given colour type and bit depth with `deflate`.
pub fn encode_png_with(
    width: u32,
    height: u32,
    color: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
    deflate: PngDeflate,
) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width, height);
        enc.set_color(color);
        enc.set_depth(depth);
        enc.set_filter(png::Filter::Sub);
        enc.set_deflate_compression(match deflate {
            PngDeflate::Fdeflate => png::DeflateCompression::FdeflateUltraFast,
            PngDeflate::ZlibLevel1 => png::DeflateCompression::Level(1),
        });
        let mut w = enc.write_header().expect("writing to a Vec cannot fail");
        w.write_image_data(data)
            .expect("buffer size matches the header");
    }
    out
}
