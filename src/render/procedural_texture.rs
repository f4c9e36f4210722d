//! Procedural plane and background textures (RGBA8, tileable): checkers, stripes and smooth value
//! noise, with colours drawn from a seed.

use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub use crate::util::image_file::Rgba8;

fn colour(rng: &mut ChaCha8Rng) -> [f64; 3] {
    [0, 1, 2].map(|_| 0.15 + 0.75 * (rng.next_u32() as f64 / u32::MAX as f64))
}

/// A `size x size` tileable texture drawn from `seed`.
pub fn procedural_texture(seed: u64, size: u32) -> Rgba8 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let kind = rng.next_u32() % 3;
    let (a, b) = (colour(&mut rng), colour(&mut rng));
    let cells = [2u32, 4, 8, 16][(rng.next_u32() % 4) as usize];
    // Value noise lattice (tileable: wraps at `cells`).
    let lattice: Vec<f64> = (0..cells * cells)
        .map(|_| rng.next_u32() as f64 / u32::MAX as f64)
        .collect();
    let smooth = |t: f64| t * t * (3.0 - 2.0 * t);
    let mut data = Vec::with_capacity((size * size * 4) as usize);
    for y in 0..size {
        for x in 0..size {
            let (u, v) = (
                x as f64 / size as f64 * cells as f64,
                y as f64 / size as f64 * cells as f64,
            );
            let t = match kind {
                0 => ((u.floor() as i64 + v.floor() as i64) & 1) as f64,
                1 => 0.5 + 0.5 * (u * std::f64::consts::TAU).sin(),
                _ => {
                    let (i, j) = (u.floor() as u32 % cells, v.floor() as u32 % cells);
                    let (fx, fy) = (smooth(u.fract()), smooth(v.fract()));
                    let at = |i: u32, j: u32| lattice[((j % cells) * cells + (i % cells)) as usize];
                    let top = at(i, j) * (1.0 - fx) + at(i + 1, j) * fx;
                    let bottom = at(i, j + 1) * (1.0 - fx) + at(i + 1, j + 1) * fx;
                    top * (1.0 - fy) + bottom * fy
                }
            };
            for k in 0..3 {
                data.push(((a[k] * (1.0 - t) + b[k] * t) * 255.0).round() as u8);
            }
            data.push(255);
        }
    }
    Rgba8 {
        width: size,
        height: size,
        data,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn textures_are_deterministic() {
        let a = procedural_texture(5, 64);
        assert_eq!(a, procedural_texture(5, 64));
        assert_ne!(a, procedural_texture(6, 64));
    }
}
