//! The keypoints of a spec (`keypoints`): [`KeypointSpec`], read as [`KeypointSpecInput`] (whose schema
//! it has), its defaults and the capping of `k`.

use super::input_shim::schema_of_input;
use super::{MAX_KEYPOINTS, MIN_KEYPOINTS};
use serde::{Deserialize, Serialize};

/// Keypoint and label parameters (read as [`KeypointSpecInput`], whose schema it has).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, from = "KeypointSpecInput")]
pub struct KeypointSpec {
    pub n: usize,
    pub k: usize,
    pub c: f64,
    pub min_visible_fraction: f64,
}

/// [`KeypointSpec`] as a spec writes it: `k` may be left out.
#[derive(Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
struct KeypointSpecInput {
    #[serde(default = "default_n")]
    #[schemars(range(min = MIN_KEYPOINTS, max = MAX_KEYPOINTS))]
    n: usize,
    /// k of the k-NN graph, >= 1; a k of n or more is capped at n - 1 (every other keypoint is a
    /// neighbour). By default 20, or n - 1 when n is 20 or less.
    #[serde(default)]
    #[schemars(range(min = 1))]
    k: Option<usize>,
    #[serde(default = "default_c")]
    #[schemars(extend("exclusiveMinimum" = 0.0, "exclusiveMaximum" = 1.0))]
    c: f64,
    #[serde(default = "default_min_visible")]
    #[schemars(range(min = 0.0, max = 1.0))]
    min_visible_fraction: f64,
}

impl From<KeypointSpecInput> for KeypointSpec {
    fn from(i: KeypointSpecInput) -> Self {
        KeypointSpec {
            n: i.n,
            k: cap_k(i.k, i.n),
            c: i.c,
            min_visible_fraction: i.min_visible_fraction,
        }
    }
}

schema_of_input!(KeypointSpec, KeypointSpecInput);

/// The k of the k-NN graph a spec asks for: as given but at most n - 1 (a k of n - 1 or more means every
/// other keypoint is a neighbour), or [`default_k_for`] when left out.
pub fn cap_k(k: Option<usize>, n: usize) -> usize {
    match k {
        // 0 stays 0, for `validate` to refuse.
        Some(k) => k.min(n.saturating_sub(1).max(1)),
        None => default_k_for(n),
    }
}

/// The default k of the k-NN graph for `n` keypoints: 20, but at most n - 1 (a spec that gives only a
/// small `n` stays valid; specs with n > 20 keep k = 20).
pub fn default_k_for(n: usize) -> usize {
    default_k().min(n.saturating_sub(1)).max(1)
}

fn default_n() -> usize {
    512
}
fn default_k() -> usize {
    20
}
fn default_c() -> f64 {
    0.85
}
fn default_min_visible() -> f64 {
    0.1
}

impl Default for KeypointSpec {
    fn default() -> Self {
        KeypointSpec {
            n: default_n(),
            k: default_k(),
            c: default_c(),
            min_visible_fraction: default_min_visible(),
        }
    }
}
