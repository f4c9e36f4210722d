//! RGB images as baseline JPEG, encoded by libjpeg-turbo (the `turbojpeg` crate, built from its bundled
//! source): the accurate integer DCT, standard Huffman tables, and the chroma sampling [`JpegChroma`]
//! names: by default 4:4:4 at quality 90 and above and 4:2:0 below (the convention of `jpeg-encoder`,
//! which wrote this project's JPEGs before issue 20), or 4:2:0 at every quality, as PIL and OpenCV
//! write by default (and so bop_toolkit's `save_im` and BlenderProc's BOP writer).
//!
//! libjpeg-turbo picks SIMD code (SSE2/AVX2 on x86, Neon on Arm) at run time and guarantees that it
//! writes the same bytes as its C code; `JSIMD_FORCENONE=1` forces the C code. The test below encodes
//! the same images in this process and in a child process with `JSIMD_FORCENONE=1` and compares the
//! bytes, so a dataset's JPEGs do not depend on the CPU that wrote them (tests/pipeline_replay.rs does
//! the same for a rendered job). `jpeg-encoder`'s AVX2 path, which was tried first, does not have that
//! property: it changes pixels of rendered frames by up to 5 levels.

use std::cell::RefCell;

thread_local! {
    /// One compressor per thread, made on first use and reused (it holds libjpeg's work buffers).
    static COMPRESSOR: RefCell<Option<turbojpeg::Compressor>> = const { RefCell::new(None) };
}

/// The chroma sampling of JPEG images (`output.jpeg_chroma`).
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
pub enum JpegChroma {
    /// 4:4:4 at quality 90 and above, 4:2:0 below.
    #[default]
    #[serde(rename = "auto")]
    Auto,
    /// Chroma at full resolution (4:4:4).
    #[serde(rename = "444")]
    Full,
    /// Chroma at half resolution in both directions (4:2:0): PIL's and OpenCV's default, half the
    /// chroma blocks to transform and code.
    #[serde(rename = "420")]
    Half,
}

impl JpegChroma {
    /// Whether the default is meant (the spec then omits the field, so its bytes stay as they were).
    pub fn is_auto(&self) -> bool {
        *self == JpegChroma::Auto
    }

    /// Whether chroma is subsampled 2x2 at `quality`.
    pub fn subsampled(self, quality: u8) -> bool {
        match self {
            JpegChroma::Auto => quality < 90,
            JpegChroma::Full => false,
            JpegChroma::Half => true,
        }
    }
}

/// Why an image could not be encoded.
#[derive(Debug, thiserror::Error)]
pub enum JpegError {
    #[error("the image has {length} bytes, {width}x{height} RGB needs {required}")]
    Size {
        length: usize,
        required: usize,
        width: u32,
        height: u32,
    },
    #[error("quality must be in [1, 100], got {0}")]
    Quality(u8),
    #[error("libjpeg-turbo: {0}")]
    Turbo(#[from] turbojpeg::Error),
}

/// Encodes `rgb` (row-major RGB8, `width x height`) as JPEG at `quality` (1-100) with `chroma`'s
/// sampling.
pub fn encode_rgb_jpeg(
    width: u32,
    height: u32,
    rgb: &[u8],
    quality: u8,
    chroma: JpegChroma,
) -> Result<Vec<u8>, JpegError> {
    let (w, h) = (width as usize, height as usize);
    if rgb.len() < w * h * 3 {
        return Err(JpegError::Size {
            length: rgb.len(),
            required: w * h * 3,
            width,
            height,
        });
    }
    if !(1..=100).contains(&quality) {
        return Err(JpegError::Quality(quality));
    }
    let image = turbojpeg::Image {
        pixels: &rgb[..w * h * 3],
        width: w,
        pitch: w * 3,
        height: h,
        format: turbojpeg::PixelFormat::RGB,
    };
    COMPRESSOR.with(|cell| {
        let mut slot = cell.borrow_mut();
        let compressor = match slot.as_mut() {
            Some(c) => c,
            None => slot.insert(turbojpeg::Compressor::new()?),
        };
        compressor.set_quality(quality as i32)?;
        compressor.set_subsamp(if chroma.subsampled(quality) {
            turbojpeg::Subsamp::Sub2x2
        } else {
            turbojpeg::Subsamp::None
        })?;
        Ok(compressor.compress_to_vec(image)?)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_chacha::rand_core::{RngCore, SeedableRng};
    use sha2::{Digest, Sha256};

    /// A test image: smooth gradients, hard edges and noise.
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

    /// The digests of a few images' JPEGs, one line each.
    fn digests() -> String {
        [
            (640, 480, 95, 1, JpegChroma::Auto),
            (640, 480, 95, 1, JpegChroma::Half),
            (37, 23, 95, 2, JpegChroma::Half),
            (161, 99, 75, 3, JpegChroma::Auto),
            (8, 8, 100, 4, JpegChroma::Full),
            (641, 479, 50, 5, JpegChroma::Auto),
        ]
        .iter()
        .map(|&(w, h, q, seed, chroma)| {
            let bytes = encode_rgb_jpeg(w, h, &image(w, h, seed), q, chroma).unwrap();
            format!("{:x}\n", Sha256::digest(&bytes))
        })
        .collect()
    }

    /// Run by [`simd_and_scalar_code_write_the_same_bytes`] in a child process.
    #[test]
    #[ignore = "a helper of simd_and_scalar_code_write_the_same_bytes"]
    fn print_digests() {
        println!("DIGESTS\n{}END", digests());
    }

    #[test]
    fn simd_and_scalar_code_write_the_same_bytes() {
        let exe = std::env::current_exe().unwrap();
        let out = std::process::Command::new(exe)
            .args(["--exact", "dataset::rgb_jpeg::tests::print_digests"])
            .args(["--ignored", "--nocapture", "--test-threads", "1"])
            .env("JSIMD_FORCENONE", "1")
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        let scalar = text
            .split("DIGESTS\n")
            .nth(1)
            .and_then(|t| t.split("END").next())
            .unwrap_or_else(|| panic!("no digests from the child: {text}"));
        assert_eq!(digests(), scalar);
    }

    #[test]
    fn the_jpeg_decodes_close_to_the_image_and_bad_input_is_refused() {
        let (w, h) = (64, 48);
        let rgb = image(w, h, 7);
        let jpeg = encode_rgb_jpeg(w, h, &rgb, 95, JpegChroma::Auto).unwrap();
        let decoded = image::load_from_memory_with_format(&jpeg, image::ImageFormat::Jpeg)
            .unwrap()
            .to_rgb8();
        assert_eq!(decoded.dimensions(), (w, h));
        let err: f64 = decoded
            .as_raw()
            .iter()
            .zip(&rgb)
            .map(|(&a, &b)| (a as f64 - b as f64).abs())
            .sum::<f64>()
            / rgb.len() as f64;
        assert!(err < 6.0, "mean error {err}");
        assert!(matches!(
            encode_rgb_jpeg(w, h, &rgb[1..], 95, JpegChroma::Auto),
            Err(JpegError::Size { .. })
        ));
        assert!(matches!(
            encode_rgb_jpeg(w, h, &rgb, 0, JpegChroma::Auto),
            Err(JpegError::Quality(0))
        ));
    }
}
