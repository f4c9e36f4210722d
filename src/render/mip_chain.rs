//! Mip chains of RGBA8 textures, and the texture filtering the appearance pass samples them with.
//!
//! Colour textures are sRGB-encoded: each level is a 2x2 box filter of the previous one **in linear
//! light** (decode, average, encode), so that a far checker of black and white averages to the grey a
//! camera sees (sRGB 188), not to the byte average (128). Data textures (normal, roughness/AO/metal maps)
//! are averaged as stored. Averaging sRGB bytes, what the renderer did before, is kept as
//! [`MipFilter::SrgbBytes`] for the filtering measurement (`vapo-synth bench filtering`).

use crate::util::image_file::Rgba8;

/// How a texture's mip levels are made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MipFilter {
    /// Level 0 only: no mip chain.
    None,
    /// 2x2 box filter of the stored bytes (right for data, wrong for sRGB colour).
    SrgbBytes,
    /// 2x2 box filter in linear light for colour (sRGB) textures; of the stored values for data.
    Linear,
}

/// The filtering of every material, plane, wall and background texture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TextureFiltering {
    pub mips: MipFilter,
    /// The sampler's anisotropy clamp (1 = isotropic trilinear; at most 16).
    pub anisotropy: u16,
}

impl TextureFiltering {
    /// Full mip chains in linear light and 16x anisotropic filtering.
    pub const FULL: TextureFiltering = TextureFiltering {
        mips: MipFilter::Linear,
        anisotropy: 16,
    };
    /// Full mip chains in linear light, isotropic (trilinear) filtering: the default on software
    /// adapters, where Mesa's anisotropic path samples one mip level from the coordinates' (not the
    /// gradients') footprint, speckles, and costs 3x the frame time (BENCHMARKS.md, "Texture
    /// filtering").
    pub const SOFTWARE: TextureFiltering = TextureFiltering {
        mips: MipFilter::Linear,
        anisotropy: 1,
    };
    /// What the renderer did before issue 18: byte-averaged mips, 8x anisotropy.
    pub const BEFORE: TextureFiltering = TextureFiltering {
        mips: MipFilter::SrgbBytes,
        anisotropy: 8,
    };
}

/// sRGB byte to linear light (IEC 61966-2-1).
pub fn srgb_to_linear(b: u8) -> f32 {
    let c = b as f32 / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear light to the nearest sRGB byte.
pub fn linear_to_srgb(l: f32) -> u8 {
    let l = l.clamp(0.0, 1.0);
    let c = if l <= 0.0031308 {
        12.92 * l
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    };
    (c * 255.0).round() as u8
}

/// The mip chain of `img` (level 0 first, down to 1x1) under `filter`; `srgb`: the colour channels are
/// sRGB-encoded (alpha never is).
pub fn mip_chain(img: &Rgba8, filter: MipFilter, srgb: bool) -> Vec<Rgba8> {
    let lut: Vec<f32> = (0..=255u8).map(srgb_to_linear).collect();
    let mut levels = vec![img.clone()];
    if filter == MipFilter::None {
        return levels;
    }
    let linear_light = srgb && filter == MipFilter::Linear;
    while let Some(last) = levels.last() {
        if last.width == 1 && last.height == 1 {
            break;
        }
        let (w, h) = ((last.width / 2).max(1), (last.height / 2).max(1));
        let mut data = Vec::with_capacity((w * h * 4) as usize);
        for y in 0..h {
            for x in 0..w {
                let at = |dx: u32, dy: u32, k: u32| {
                    let sx = (2 * x + dx).min(last.width - 1);
                    let sy = (2 * y + dy).min(last.height - 1);
                    last.data[((sy * last.width + sx) * 4 + k) as usize]
                };
                for k in 0..4 {
                    let taps = [(0, 0), (1, 0), (0, 1), (1, 1)].map(|(dx, dy)| at(dx, dy, k));
                    data.push(if linear_light && k < 3 {
                        linear_to_srgb(taps.iter().map(|&b| lut[b as usize]).sum::<f32>() / 4.0)
                    } else {
                        ((taps.iter().map(|&b| b as u32).sum::<u32>() + 2) / 4) as u8
                    });
                }
            }
        }
        levels.push(Rgba8 {
            width: w,
            height: h,
            data,
        });
    }
    levels
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checker(size: u32) -> Rgba8 {
        let data = (0..size * size)
            .flat_map(|p| {
                let v = if (p % size + p / size).is_multiple_of(2) {
                    255
                } else {
                    0
                };
                [v, v, v, 255]
            })
            .collect();
        Rgba8 {
            width: size,
            height: size,
            data,
        }
    }

    #[test]
    fn a_black_and_white_checker_mips_to_the_grey_of_half_the_light() {
        let mips = mip_chain(&checker(16), MipFilter::Linear, true);
        assert_eq!(mips.len(), 5);
        assert_eq!(
            mips.iter().map(|m| m.width).collect::<Vec<_>>(),
            [16, 8, 4, 2, 1]
        );
        // Half of the light: linear 0.5 is sRGB 187.5 -> 188 (IEC 61966-2-1), on every level.
        for m in &mips[1..] {
            assert!(
                m.data.chunks_exact(4).all(|p| p == [188, 188, 188, 255]),
                "{:?}",
                &m.data[..4]
            );
        }
        // The byte average (the old chain) is 128; data textures average as stored.
        let bytes = mip_chain(&checker(16), MipFilter::SrgbBytes, true);
        assert_eq!(&bytes[4].data, &[128, 128, 128, 255]);
        assert_eq!(
            mip_chain(&checker(16), MipFilter::Linear, false)[4].data,
            [128, 128, 128, 255]
        );
        assert_eq!(mip_chain(&checker(16), MipFilter::None, true).len(), 1);
    }

    #[test]
    fn levels_average_linear_light_exactly_and_odd_sizes_clamp() {
        // A known 4x2 texture: level 1 is 2x1, each texel the linear mean of a 2x2 block.
        let px: [[u8; 3]; 8] = [
            [10, 200, 30],
            [250, 0, 90],
            [60, 60, 60],
            [0, 0, 0],
            [128, 128, 255],
            [5, 99, 180],
            [255, 255, 255],
            [33, 66, 99],
        ];
        let img = Rgba8 {
            width: 4,
            height: 2,
            data: px.iter().flat_map(|c| [c[0], c[1], c[2], 255]).collect(),
        };
        let mips = mip_chain(&img, MipFilter::Linear, true);
        assert_eq!((mips[1].width, mips[1].height), (2, 1));
        for (x, block) in [[0usize, 1, 4, 5], [2, 3, 6, 7]].iter().enumerate() {
            for (k, got) in mips[1].data[x * 4..x * 4 + 3].iter().enumerate() {
                let mean: f32 = block.iter().map(|&i| srgb_to_linear(px[i][k])).sum::<f32>() / 4.0;
                assert_eq!(*got, linear_to_srgb(mean));
            }
        }
        assert_eq!((mips[2].width, mips[2].height), (1, 1));
        // sRGB round trip of every byte.
        for b in 0..=255u8 {
            assert_eq!(linear_to_srgb(srgb_to_linear(b)), b);
        }
    }
}
