//! All labels of one object instance (DESIGN section 5).

use super::mask::MaskView;
use super::ppr::importance;
use super::selection::select_keypoints;
use super::symmetry::{canonical_pose, Canonical};
use super::visibility::{external_visibility, internal_visibility, overall_visibility};
use crate::geometry::{Camera, Pose, Symmetries};
use glam::DVec3;

/// Label options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelParams {
    /// Below this visible fraction `N_vis / N`, the first N' keypoints in FPS order are selected.
    pub min_visible_fraction: f64,
}

impl Default for LabelParams {
    fn default() -> Self {
        LabelParams {
            min_visible_fraction: 0.1,
        }
    }
}

/// The keypoint data of an object the labels need (borrowed from a card).
#[derive(Debug, Clone, Copy)]
pub struct KeypointSet<'a> {
    pub keypoints: &'a [DVec3],
    pub normals: &'a [DVec3],
    /// Row-major (N, N).
    pub t_ppr: &'a [f32],
    pub symmetries: &'a Symmetries,
    pub p_sym: &'a [u32],
}

/// The labels of one instance.
#[derive(Debug, Clone, PartialEq)]
pub struct InstanceLabels {
    pub canonical: Canonical,
    pub v_ex: Vec<u8>,
    pub v_in: Vec<u8>,
    pub v: Vec<u8>,
    pub importance: Vec<f32>,
    /// Projection under the canonical pose; NaN for keypoints with `Z <= 0`.
    pub uv: Vec<[f32; 2]>,
    pub selected: Vec<i32>,
    pub fallback: bool,
    pub n_ex: usize,
    pub n_in: usize,
    pub n_vis: usize,
}

/// Labels an instance: canonical pose (section 6), then per keypoint `V_ex` (Eq. visib_external), `V_in`
/// (Eq. visib_inner), `V` (Eq. visib_overall), importance `r = T_ppr s` (Eqs. def_restart_vector,
/// ppr_solve) and the selection of N' = N/2 keypoints with its fallback.
pub fn label_instance(
    set: &KeypointSet,
    pose: &Pose,
    camera: &Camera,
    visible_mask: &MaskView,
    params: &LabelParams,
) -> InstanceLabels {
    let canonical = canonical_pose(pose, set.symmetries, set.keypoints, set.normals, set.p_sym);
    let cp = canonical.pose;
    let n = set.keypoints.len();
    let mut v_ex = vec![0u8; n];
    let mut v_in = vec![0u8; n];
    let mut v = vec![0u8; n];
    let mut uv = vec![[f32::NAN; 2]; n];
    for i in 0..n {
        let p = set.keypoints[i];
        let x_c = cp.apply(p);
        let (ex, proj) = external_visibility(x_c, camera, visible_mask);
        let inn = internal_visibility(&cp, p, set.normals[i]);
        v_ex[i] = ex as u8;
        v_in[i] = inn as u8;
        v[i] = overall_visibility(ex, inn) as u8;
        uv[i] = [proj.x as f32, proj.y as f32];
    }
    let count = |a: &[u8]| a.iter().filter(|&&x| x != 0).count();
    let (n_ex, n_in, n_vis) = (count(&v_ex), count(&v_in), count(&v));
    let importance: Vec<f32> = importance(set.t_ppr, &v).into_iter().map(|x| x as f32).collect();
    let (selected, fallback) = select_keypoints(&importance, n_vis, n / 2, params.min_visible_fraction);
    InstanceLabels {
        canonical,
        v_ex,
        v_in,
        v,
        importance,
        uv,
        selected,
        fallback,
        n_ex,
        n_in,
        n_vis,
    }
}
