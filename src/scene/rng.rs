//! The random stream of one scene: ChaCha8 keyed by `(job seed, scene index)` only, so a scene's draws do
//! not depend on threads, workers or which other scenes were rendered.

use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A scene's random stream.
pub struct SceneRng(ChaCha8Rng);

impl SceneRng {
    pub fn new(seed: u64, scene: u64) -> SceneRng {
        let mut key = [0u8; 32];
        key[..8].copy_from_slice(&seed.to_le_bytes());
        key[8..16].copy_from_slice(&scene.to_le_bytes());
        key[16..24].copy_from_slice(b"scene\0\0\0");
        SceneRng(ChaCha8Rng::from_seed(key))
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, r: [f64; 2]) -> f64 {
        r[0] + (r[1] - r[0]) * self.uniform()
    }

    /// Uniform integer in [lo, hi] (inclusive).
    pub fn int(&mut self, r: [u32; 2]) -> u32 {
        let span = (r[1] - r[0]) as u64 + 1;
        r[0] + (self.0.next_u64() % span) as u32
    }

    /// An index drawn with the given weights (which need not sum to 1).
    pub fn weighted(&mut self, weights: &[f64]) -> usize {
        let total: f64 = weights.iter().sum();
        let mut x = self.uniform() * total;
        for (i, w) in weights.iter().enumerate() {
            if x < *w {
                return i;
            }
            x -= w;
        }
        weights.len() - 1
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }
}
