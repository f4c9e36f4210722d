//! `scene_gt_info.json` entries with bop_toolkit's fields and rules (`scripts/calc_gt_info.py`):
//! `bbox_obj` of the whole silhouette (3x canvas, unclipped), `bbox_visib` of the visible mask, both
//! `[x, y, w, h]` with `w = x_max - x_min` and both `[-1, -1, -1, -1]` when nothing is visible;
//! `px_count_all` (whole silhouette), `px_count_valid` (in-image silhouette with a valid depth),
//! `px_count_visib`, and `visib_fract = px_count_visib / px_count_all` (0 when `px_count_all` is 0).

use serde::{Deserialize, Serialize};

/// One instance's entry of `scene_gt_info.json` (keys in BOP's order).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GtInfo {
    pub bbox_obj: [i64; 4],
    pub bbox_visib: [i64; 4],
    pub px_count_all: u64,
    pub px_count_valid: u64,
    pub px_count_visib: u64,
    pub visib_fract: f64,
}

/// The whole silhouette of an instance as `calc_gt_info` renders it (3x canvas): its pixel count and its
/// bounding box `[x, y, w, h]` in image coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WholeSilhouette {
    pub px_count: u64,
    pub bbox: Option<[i64; 4]>,
}

/// The entry of one instance of a `width x height` image from its whole silhouette, and per row-major
/// pixel index: whether its in-image silhouette covers it (`in_mask`), whether it is visible (`visib`),
/// and whether the depth there is valid (`valid`).
pub fn gt_info(
    whole: WholeSilhouette,
    width: u32,
    height: u32,
    in_mask: impl Fn(usize) -> bool,
    visib: impl Fn(usize) -> bool,
    valid: impl Fn(usize) -> bool,
) -> GtInfo {
    let w = width as usize;
    let (mut px_count_valid, mut px_count_visib) = (0u64, 0u64);
    let (mut x0, mut y0, mut x1, mut y1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
    for p in 0..w * height as usize {
        if in_mask(p) && valid(p) {
            px_count_valid += 1;
        }
        if visib(p) {
            px_count_visib += 1;
            let (x, y) = ((p % w) as i64, (p / w) as i64);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    let bbox_visib = (px_count_visib > 0).then(|| [x0, y0, x1 - x0, y1 - y0]);
    gt_info_from_counts(whole, px_count_valid, px_count_visib, bbox_visib)
}

/// The entry from its counts: `px_count_valid`, `px_count_visib` and the visible mask's box
/// `[x, y, w, h]` (`None` when nothing is visible).
pub fn gt_info_from_counts(
    whole: WholeSilhouette,
    px_count_valid: u64,
    px_count_visib: u64,
    bbox_visib: Option<[i64; 4]>,
) -> GtInfo {
    let none = [-1; 4];
    let (bbox_obj, bbox_visib) = match bbox_visib {
        Some(b) if px_count_visib > 0 => (whole.bbox.unwrap_or(none), b),
        _ => (none, none),
    };
    GtInfo {
        bbox_obj,
        bbox_visib,
        px_count_all: whole.px_count,
        px_count_valid,
        px_count_visib,
        visib_fract: if whole.px_count > 0 {
            px_count_visib as f64 / whole.px_count as f64
        } else {
            0.0
        },
    }
}
