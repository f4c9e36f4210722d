//! `scene.occlusion`: views chosen so that a share of the job's annotated instances is partly hidden
//! (none of BlenderProc, Kubric or bop_toolkit offers this). Candidate views are scored before
//! rendering with the CPU ray tracer at reduced resolution ([`crate::scene::occlusion`]).

use serde::{Deserialize, Serialize};

/// The occlusion target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct OcclusionSpec {
    /// The `visib_fract` range that counts as occluded, `[lo, hi]`.
    #[serde(default = "default_range")]
    #[schemars(inner(range(min = 0.0, max = 1.0)))]
    pub visib_fract: [f64; 2],
    /// The share of annotated instances asked to fall in the range.
    #[serde(default = "default_fraction")]
    #[schemars(range(min = 0.0, max = 1.0))]
    pub fraction: f64,
    /// Candidate views drawn per kept view (up to four sets of them while none reaches the aim).
    #[serde(default = "default_candidates")]
    #[schemars(range(min = 1, max = 64))]
    pub candidates: u32,
    /// What the range applies to: each instance's `visib_fract` (the default, left out of the
    /// canonical JSON), or its share of externally visible keypoints (`n_ex / N` of its labels).
    #[serde(default, skip_serializing_if = "OcclusionMeasure::is_default")]
    pub by: OcclusionMeasure,
}

/// The per-instance value `scene.occlusion.visib_fract` ranges over.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum OcclusionMeasure {
    /// BOP's `visib_fract` (visible pixels over silhouette pixels).
    #[default]
    VisibFract,
    /// The share of the instance's N keypoints that are externally visible (`v_ex`: its pixel in the
    /// instance's visible mask), the cases the paper's labels are for.
    Keypoints,
}

impl OcclusionMeasure {
    fn is_default(&self) -> bool {
        *self == OcclusionMeasure::VisibFract
    }
}

fn default_range() -> [f64; 2] {
    [0.1, 0.7]
}
fn default_fraction() -> f64 {
    0.5
}
/// 24: with 8 the `bop_ycbv` example reached 47% of its 50% target, with 24 it meets it (50.2%) for 4%
/// more render time (docs/job-spec.md).
fn default_candidates() -> u32 {
    24
}
