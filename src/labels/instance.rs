//! All labels of one object instance (DESIGN section 5).

use super::batch_visibility::{count_set, visibility_all, KeypointColumns, Visibility};
use super::mask::MaskView;
use super::ppr::{PprColumns, PPR_GROUP_SIZE};
use super::ppr_groups::covisible_groups;
use super::selection::select_keypoints;
use super::symmetry::{canonical_pose, Canonical};
use super::visibility::{external_visibility_depth, overall_visibility};
use crate::geometry::{Camera, Pose, Symmetries};
use crate::objects::ObjectCard;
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
    /// Column layouts of the card for fast evaluation (built once per object).
    pub tables: &'a LabelTables,
    pub symmetries: &'a Symmetries,
    pub p_sym: &'a [u32],
}

/// An object card rearranged for labelling: keypoints and normals as columns, `T_ppr` by columns.
#[derive(Debug, Clone)]
pub struct LabelTables {
    pub columns: KeypointColumns,
    pub ppr: PprColumns,
}

impl LabelTables {
    pub fn new(card: &ObjectCard) -> Self {
        LabelTables {
            columns: KeypointColumns::new(&card.keypoints, &card.normals),
            ppr: PprColumns::with_groups(
                &card.t_ppr,
                card.n(),
                &covisible_groups(
                    &card.keypoints,
                    &card.normals,
                    &card.knn,
                    card.params.k,
                    card.info.centre(),
                    card.info.diameter,
                    PPR_GROUP_SIZE,
                ),
            ),
        }
    }
}

impl<'a> KeypointSet<'a> {
    /// The set of an object card, with its column-major PPR matrix.
    pub fn new(card: &'a ObjectCard, tables: &'a LabelTables) -> Self {
        KeypointSet {
            keypoints: &card.keypoints,
            normals: &card.normals,
            tables,
            symmetries: &card.info.symmetries,
            p_sym: card.p_sym.as_deref().unwrap_or(&[]),
        }
    }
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

/// Internal visibility of every keypoint under a pose (e.g. by ray tracing).
pub type InternalVisibilityFn<'a> = &'a (dyn Fn(&Pose) -> Vec<u8> + Sync);

/// Alternative sources of visibility (DESIGN section 5: `visibility: "raytraced"`, `external: "depth"`).
#[derive(Default, Clone, Copy)]
pub struct VisibilitySources<'a> {
    /// Replaces the back-face rule: the internal visibility of every keypoint under the canonical pose.
    pub internal: Option<InternalVisibilityFn<'a>>,
    /// Takes `V_ex` from a depth image (mm, row-major, camera size) with a tolerance in mm.
    pub depth: Option<(&'a [f32], f64)>,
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
    label_instance_with(
        set,
        pose,
        camera,
        visible_mask,
        params,
        &VisibilitySources::default(),
    )
}

/// [`label_instance`] with visibility taken from other sources where `sources` says so.
pub fn label_instance_with(
    set: &KeypointSet,
    pose: &Pose,
    camera: &Camera,
    visible_mask: &MaskView,
    params: &LabelParams,
    sources: &VisibilitySources,
) -> InstanceLabels {
    let canonical = canonical_pose(pose, set.symmetries, set.keypoints, set.normals, set.p_sym);
    let cp = canonical.pose;
    let n = set.keypoints.len();
    let Visibility {
        mut v_ex,
        mut v_in,
        mut v,
        uv,
    } = visibility_all(&set.tables.columns, &cp, camera, visible_mask);
    if let Some(internal) = sources.internal {
        v_in = internal(&cp);
    }
    if let Some((depth, tolerance)) = sources.depth {
        for (i, p) in set.keypoints.iter().enumerate() {
            v_ex[i] =
                external_visibility_depth(cp.apply(*p), camera, depth, tolerance, visible_mask)
                    as u8;
        }
    }
    if sources.internal.is_some() || sources.depth.is_some() {
        for i in 0..n {
            v[i] = overall_visibility(v_ex[i] != 0, v_in[i] != 0) as u8;
        }
    }
    let (n_ex, n_in, n_vis) = (count_set(&v_ex), count_set(&v_in), count_set(&v));
    let importance: Vec<f32> = set
        .tables
        .ppr
        .importance(&v)
        .into_iter()
        .map(|x| x as f32)
        .collect();
    let (selected, fallback) =
        select_keypoints(&importance, n_vis, n / 2, params.min_visible_fraction);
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
