//! Synthetic material sets written in the ambientCG and Poly Haven naming schemes, for tests, the
//! contact-sheet demo and integration tests: no download needed, and every map is known exactly.
//!
//! A set of size `s` and seed `k` has:
//! - colour: an 8 x 8 checker of colours drawn from the seed ([`test_colour`]), written as JPEG (as the
//!   real downloads are, so it comes back only close to these values);
//! - normal (OpenGL): one spherical-cap bump per checker cell ([`test_normal_gl`]);
//! - roughness: a left-to-right gradient from 0 to 255 ([`test_roughness`]);
//! - ambient occlusion: darker towards each cell's corners ([`test_occlusion`]);
//! - metalness: the checker's cells where the seed says metal, 255, else 0 ([`test_metalness`]);
//!
//! the data maps written as PNG (lossless, so they come back exactly). ambientCG sets get separate
//! `_Roughness`, `_AmbientOcclusion` and `_Metalness` maps; Poly Haven sets one `_arm` map packing the
//! same values, so both load to the same ORM map. Each set also has a displacement map and a preview
//! image that the loader must ignore.

use super::NamingScheme;
use image::{GrayImage, Rgb, RgbImage};
use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};

/// Cells per side of the checker (colour, bumps, metalness).
pub const CELLS: u32 = 8;

/// The checker cell of pixel `(x, y)` in a `size`-pixel map.
fn cell(x: u32, y: u32, size: u32) -> (u32, u32) {
    (
        (x * CELLS / size).min(CELLS - 1),
        (y * CELLS / size).min(CELLS - 1),
    )
}

/// Per cell: an sRGB colour and whether it is metal, drawn from `seed`.
fn cell_properties(seed: u64) -> Vec<([u8; 3], bool)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..CELLS * CELLS)
        .map(|_| {
            let c = [0, 1, 2].map(|_| 30 + (rng.next_u32() % 196) as u8);
            (c, rng.next_u32() % 4 == 0)
        })
        .collect()
}

/// The colour checker of a `size x size` set.
pub fn test_colour(size: u32, seed: u64) -> RgbImage {
    let props = cell_properties(seed);
    RgbImage::from_fn(size, size, |x, y| {
        let (i, j) = cell(x, y, size);
        Rgb(props[(j * CELLS + i) as usize].0)
    })
}

/// Offsets of pixel `(x, y)` from its cell's centre, in units of the cell's half side (-1..1).
fn in_cell(x: u32, y: u32, size: u32) -> (f64, f64) {
    let c = size as f64 / CELLS as f64;
    let f = |v: u32| {
        let t = (v as f64 + 0.5) / c;
        2.0 * (t - t.floor()) - 1.0
    };
    (f(x), f(y))
}

/// The OpenGL-convention normal map: in each cell a spherical cap of radius 0.8 (half sides), flat
/// elsewhere. On the cap's upper half (smaller rows) the normal leans up (+G, G > 128), on its right
/// half right (R > 128).
pub fn test_normal_gl(size: u32) -> RgbImage {
    RgbImage::from_fn(size, size, |x, y| {
        let (u, v) = in_cell(x, y, size);
        let r2 = u * u + v * v;
        let (r, rad) = (0.8f64, 0.8f64 * 0.8);
        let n = if r2 < rad {
            // Sphere of radius r: the normal is the position on it; image rows go down, +G is up.
            let z = (rad - r2).sqrt();
            [u / r, -v / r, z / r]
        } else {
            [0.0, 0.0, 1.0]
        };
        Rgb(n.map(|c| ((c * 0.5 + 0.5) * 255.0).round().clamp(0.0, 255.0) as u8))
    })
}

/// The DirectX-convention version of a normal map (green flipped).
pub fn to_directx(normal_gl: &RgbImage) -> RgbImage {
    let mut out = normal_gl.clone();
    out.pixels_mut().for_each(|p| p.0[1] = 255 - p.0[1]);
    out
}

/// Roughness: 0 at the left edge to 255 at the right.
pub fn test_roughness(size: u32) -> GrayImage {
    GrayImage::from_fn(size, size, |x, _| {
        image::Luma([(x * 255 / (size - 1).max(1)) as u8])
    })
}

/// Ambient occlusion: 255 at each cell's centre, down to about 128 in its corners.
pub fn test_occlusion(size: u32) -> GrayImage {
    GrayImage::from_fn(size, size, |x, y| {
        let (u, v) = in_cell(x, y, size);
        image::Luma([(255.0 - 63.5 * (u * u + v * v)).round() as u8])
    })
}

/// Metalness: 255 in the metal cells of `seed`, 0 elsewhere.
pub fn test_metalness(size: u32, seed: u64) -> GrayImage {
    let props = cell_properties(seed);
    GrayImage::from_fn(size, size, |x, y| {
        let (i, j) = cell(x, y, size);
        image::Luma([if props[(j * CELLS + i) as usize].1 {
            255
        } else {
            0
        }])
    })
}

/// The packed ARM map (R = occlusion, G = roughness, B = metallic) of the same values.
pub fn test_arm(size: u32, seed: u64) -> RgbImage {
    let (ao, rough, metal) = (
        test_occlusion(size),
        test_roughness(size),
        test_metalness(size, seed),
    );
    RgbImage::from_fn(size, size, |x, y| {
        Rgb([
            ao.get_pixel(x, y).0[0],
            rough.get_pixel(x, y).0[0],
            metal.get_pixel(x, y).0[0],
        ])
    })
}

/// The file name of `map` in a set called `name` in `scheme` (`<name>_1K-PNG_ARM.png` for ambientCG's
/// ARM, which ambientCG does not publish, is recognised by its `_arm` suffix).
pub fn file_name(scheme: NamingScheme, name: &str, map: TestMap) -> String {
    match scheme {
        NamingScheme::AmbientCg => {
            let (suffix, ext) = match map {
                TestMap::Colour => ("_1K-JPG_Color", "jpg"),
                TestMap::NormalGl => ("_1K-PNG_NormalGL", "png"),
                TestMap::NormalDx => ("_1K-PNG_NormalDX", "png"),
                TestMap::Roughness => ("_1K-PNG_Roughness", "png"),
                TestMap::Occlusion => ("_1K-PNG_AmbientOcclusion", "png"),
                TestMap::Metalness => ("_1K-PNG_Metalness", "png"),
                TestMap::Arm => ("_1K-PNG_ARM", "png"),
                TestMap::Displacement => ("_1K-PNG_Displacement", "png"),
                TestMap::Preview => ("", "png"),
            };
            format!("{name}{suffix}.{ext}")
        }
        NamingScheme::PolyHaven => {
            let (suffix, ext) = match map {
                TestMap::Colour => ("_diff_1k", "jpg"),
                TestMap::NormalGl => ("_nor_gl_1k", "png"),
                TestMap::NormalDx => ("_nor_dx_1k", "png"),
                TestMap::Roughness => ("_rough_1k", "png"),
                TestMap::Occlusion => ("_ao_1k", "png"),
                TestMap::Metalness => ("_metal_1k", "png"),
                TestMap::Arm => ("_arm_1k", "png"),
                TestMap::Displacement => ("_disp_1k", "png"),
                TestMap::Preview => ("", "png"),
            };
            format!("{name}{suffix}.{ext}")
        }
    }
}

/// The maps [`file_name`] names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TestMap {
    Colour,
    NormalGl,
    NormalDx,
    Roughness,
    Occlusion,
    Metalness,
    Arm,
    Displacement,
    Preview,
}

/// Writes a synthetic `size x size` material set named `name` into the new folder `dir/name` (created
/// with its parents), in `scheme`'s file names, with maps drawn from `seed` (see the module
/// documentation); returns the set's folder. JPEG quality 95 for the colour map.
pub fn write_test_material_set(
    dir: &Path,
    scheme: NamingScheme,
    name: &str,
    size: u32,
    seed: u64,
) -> Result<PathBuf, image::ImageError> {
    let folder = dir.join(name);
    std::fs::create_dir_all(&folder)?;
    let path = |map| folder.join(file_name(scheme, name, map));
    let colour = test_colour(size, seed);
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 95).encode_image(&colour)?;
    std::fs::write(path(TestMap::Colour), jpeg)?;
    test_normal_gl(size).save(path(TestMap::NormalGl))?;
    match scheme {
        NamingScheme::AmbientCg => {
            test_roughness(size).save(path(TestMap::Roughness))?;
            test_occlusion(size).save(path(TestMap::Occlusion))?;
            test_metalness(size, seed).save(path(TestMap::Metalness))?;
        }
        NamingScheme::PolyHaven => test_arm(size, seed).save(path(TestMap::Arm))?,
    }
    test_roughness(size).save(path(TestMap::Displacement))?;
    image::imageops::thumbnail(&colour, (size / 4).max(1), (size / 4).max(1))
        .save(path(TestMap::Preview))?;
    Ok(folder)
}
