//! RGB images as baseline JPEG (`jpeg-encoder`: chroma 4:4:4 at quality 90 and above, 4:2:0 below).
//!
//! The crate is built without its `simd` feature, so the bytes are those of its scalar integer code on
//! every CPU and architecture. The feature's AVX2 path (chosen at run time where the CPU has AVX2) was
//! measured for issue 20: it is 27% faster on 640 x 480 frames but writes other bytes for rendered
//! frames (pixels off by up to 5 levels on 4% of them), so a dataset's JPEGs would depend on the CPU
//! that wrote them. The test below pins the scalar path's bytes for a few images.

/// Encodes `rgb` (row-major RGB8, `width x height`) as JPEG at `quality` (1-100). The colour conversion
/// is done here, in one vectorisable pass with the crate's own integer formula ([`rgb_to_ycbcr`]), and
/// the crate is given YCbCr: the same bytes as the crate converting pixel by pixel, in less time.
pub fn encode_rgb_jpeg(
    width: u32,
    height: u32,
    rgb: &[u8],
    quality: u8,
) -> Result<Vec<u8>, jpeg_encoder::EncodingError> {
    let n = width as usize * height as usize;
    if rgb.len() < n * 3 {
        return Err(jpeg_encoder::EncodingError::BadImageData {
            length: rgb.len(),
            required: n * 3,
        });
    }
    let mut ycbcr = vec![0u8; n * 3];
    for (out, px) in ycbcr.chunks_exact_mut(3).zip(rgb.chunks_exact(3)) {
        out.copy_from_slice(&rgb_to_ycbcr([px[0], px[1], px[2]]));
    }
    let mut bytes = Vec::with_capacity(n / 2);
    let enc = jpeg_encoder::Encoder::new(&mut bytes, quality);
    enc.encode(
        &ycbcr,
        width as u16,
        height as u16,
        jpeg_encoder::ColorType::Ycbcr,
    )?;
    Ok(bytes)
}

/// JFIF's RGB to YCbCr in 16-bit fixed point, exactly as `jpeg-encoder` 0.6 computes it
/// (`image_buffer::rgb_to_ycbcr`): `Y = 0.299 R + 0.587 G + 0.114 B`, `Cb = -0.16874 R - 0.33126 G +
/// 0.5 B + 128`, `Cr = 0.5 R - 0.41869 G - 0.08131 B + 128`, each rounded by adding 0x7FFF and
/// shifting.
#[inline]
fn rgb_to_ycbcr([r, g, b]: [u8; 3]) -> [u8; 3] {
    let (r, g, b) = (r as i32, g as i32, b as i32);
    let y = 19595 * r + 38470 * g + 7471 * b;
    let cb = -11059 * r - 21709 * g + 32768 * b + (128 << 16);
    let cr = 32768 * r - 27439 * g - 5329 * b + (128 << 16);
    [
        ((y + 0x7FFF) >> 16) as u8,
        ((cb + 0x7FFF) >> 16) as u8,
        ((cr + 0x7FFF) >> 16) as u8,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_chacha::rand_core::{RngCore, SeedableRng};
    use sha2::{Digest, Sha256};

    /// A test image: smooth gradients, hard edges and noise (every DCT coefficient range is used).
    fn image(w: u32, h: u32, seed: u64) -> Vec<u8> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut out = Vec::with_capacity((w * h * 3) as usize);
        for j in 0..h {
            for i in 0..w {
                let noise = (rng.next_u32() % 48) as i32 - 24;
                let edge = if (i / 17 + j / 13) % 2 == 0 { 90 } else { 0 };
                for c in 0..3u32 {
                    let g = ((i * (c + 1) * 255) / w.max(1) + (j * 255) / h.max(1)) as i32 / 2;
                    out.push((g + edge + noise).clamp(0, 255) as u8);
                }
            }
        }
        out
    }

    #[test]
    fn converting_here_gives_the_crates_own_rgb_bytes() {
        let (w, h) = (97, 61);
        let rgb = image(w, h, 9);
        let mut direct = Vec::new();
        jpeg_encoder::Encoder::new(&mut direct, 95)
            .encode(&rgb, w as u16, h as u16, jpeg_encoder::ColorType::Rgb)
            .unwrap();
        assert_eq!(encode_rgb_jpeg(w, h, &rgb, 95).unwrap(), direct);
        // Every colour through both conversions: the crate's, via a 1-pixel-high image per colour run.
        let all: Vec<u8> = (0..=255u8)
            .flat_map(|r| {
                (0..=255u8)
                    .step_by(5)
                    .flat_map(move |g| [r, g, 255 - r, r, r, g])
            })
            .collect();
        let w = (all.len() / 3) as u32;
        let mut direct = Vec::new();
        jpeg_encoder::Encoder::new(&mut direct, 100)
            .encode(&all, w as u16, 1, jpeg_encoder::ColorType::Rgb)
            .unwrap();
        assert_eq!(encode_rgb_jpeg(w, 1, &all, 100).unwrap(), direct);
    }

    #[test]
    fn the_bytes_equal_the_scalar_paths() {
        let cases: [(u32, u32, u8, u64); 4] = [
            (640, 480, 95, 1),
            (37, 23, 95, 2),
            (161, 99, 75, 3),
            (8, 8, 100, 4),
        ];
        let got: Vec<String> = cases
            .iter()
            .map(|&(w, h, q, seed)| {
                let bytes = encode_rgb_jpeg(w, h, &image(w, h, seed), q).unwrap();
                format!("{:x}", Sha256::digest(&bytes))
            })
            .collect();
        assert_eq!(got, SCALAR_DIGESTS);
    }

    /// Recorded from `jpeg-encoder` 0.6.1's scalar path.
    const SCALAR_DIGESTS: [&str; 4] = [
        "5cc9e7fd8168a83f7982952f9d91228ae0b66b0566e136bf234f3e32f01a121f",
        "c49484c8bcd82c1317b2b405937718b03a87d7ddc0f53c2158eb0b276d895269",
        "a0e65447f2a1ac36baa4395bdceae6660effb3e967d38f70460d68e88bcc6dff",
        "70fa0405ed29f772dbe5d8b54acaa8a088e1440d1d839a7d3e0ffccf0df89a39",
    ];
}
