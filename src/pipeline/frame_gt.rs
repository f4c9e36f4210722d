//! The BOP ground truth of one rendered frame: `mask` (full silhouettes in the image), `mask_visib`, and
//! the `scene_gt_info` entries (DESIGN section 7).
//!
//! `mask_visib` is exclusive, from the id buffer, for rendered scenes; with a real depth image it follows
//! bop_toolkit's `bop19` rule on distance images instead (and may then overlap, as BOP's masks do).

use crate::dataset::gt_info::{gt_info, gt_info_from_counts, GtInfo, WholeSilhouette};
use crate::dataset::visib_bop19::{distance_image, visible_bop19};
use crate::geometry::Camera;
use crate::render::frame::GeometryFrame;

/// How `mask_visib` is decided.
#[derive(Debug, Clone, Copy)]
pub enum VisibilityRule<'a> {
    /// Pixels where the instance is the nearest rendered surface.
    IdBuffer,
    /// bop_toolkit's `bop19` rule against a measured depth image (mm, 0 = missing).
    Bop19 { depth_mm: &'a [f32], delta_mm: f64 },
}

/// Masks (0/255 per pixel) and `scene_gt_info` entries of every instance of a frame.
#[derive(Debug, Clone)]
pub struct FrameGt {
    pub masks: Vec<Vec<u8>>,
    pub masks_visib: Vec<Vec<u8>>,
    pub gt_info: Vec<GtInfo>,
}

/// Why a frame's ground truth cannot be computed: inputs whose sizes or contents do not agree.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameGtError {
    /// The measured depth image of the bop19 rule is not the camera's size.
    #[error("depth image has {depth_pixels} pixels, the camera {width}x{height}")]
    DepthSize {
        depth_pixels: usize,
        width: u32,
        height: u32,
    },
    /// The bop19 rule was asked of a frame rendered without per-instance depth.
    #[error("the bop19 rule needs each instance's own depth (GeometryOptions::instance_depth)")]
    NoInstanceDepth,
    /// Visible mask `index` of a frame is not the camera's `width x height`.
    #[error("labelling a frame: mask {index} is not {width}x{height}")]
    MaskSize {
        index: usize,
        width: u32,
        height: u32,
    },
}

/// The id-buffer rule for every instance at once: one pass over the id buffer for the visible masks,
/// counts and boxes; `px_count_valid` from the silhouette's set pixels only.
fn id_buffer_gt(frame: &GeometryFrame, valid: &(dyn Fn(usize) -> bool + Sync)) -> FrameGt {
    let visible = frame.visible_masks(frame.masks.len());
    let gt_info = frame
        .masks
        .iter()
        .enumerate()
        .map(|(k, mask)| {
            let full = frame.full[k];
            gt_info_from_counts(
                WholeSilhouette {
                    px_count: full.px_count,
                    bbox: full.bbox.map(|b| b.bop()),
                },
                mask.ones().filter(|&p| valid(p)).count() as u64,
                visible.counts[k],
                visible.boxes[k].map(|b| b.bop()),
            )
        })
        .collect();
    FrameGt {
        masks: frame.masks.iter().map(|m| m.to_bytes()).collect(),
        masks_visib: visible.masks,
        gt_info,
    }
}

/// Computes the frame's ground truth. `valid(p)` says whether pixel p has a valid depth (`px_count_valid`):
/// a measured depth > 0 for real data; the written depth > 0 for rendered data.
pub fn frame_gt(
    frame: &GeometryFrame,
    camera: &Camera,
    rule: VisibilityRule,
    valid: &(dyn Fn(usize) -> bool + Sync),
) -> Result<FrameGt, FrameGtError> {
    let (w, h) = (frame.width, frame.height);
    let (depth_mm, delta_mm) = match rule {
        VisibilityRule::IdBuffer => return Ok(id_buffer_gt(frame, valid)),
        VisibilityRule::Bop19 { depth_mm, delta_mm } => (depth_mm, delta_mm),
    };
    if depth_mm.len() != w as usize * h as usize {
        return Err(FrameGtError::DepthSize {
            depth_pixels: depth_mm.len(),
            width: w,
            height: h,
        });
    }
    let dist_test = distance_image(camera, depth_mm);
    let mut out = FrameGt {
        masks: Vec::with_capacity(frame.masks.len()),
        masks_visib: Vec::with_capacity(frame.masks.len()),
        gt_info: Vec::with_capacity(frame.masks.len()),
    };
    for (k, mask) in frame.masks.iter().enumerate() {
        let mask_bytes = mask.to_bytes();
        let own = frame
            .instance_depth
            .as_ref()
            .ok_or(FrameGtError::NoInstanceDepth)?;
        let dist_model = distance_image(camera, &own[k]);
        let visib: Vec<u8> = visible_bop19(&dist_test, &dist_model, delta_mm)
            .into_iter()
            .map(|v| if v { 255 } else { 0 })
            .collect();
        let full = frame.full[k];
        let info = gt_info(
            WholeSilhouette {
                px_count: full.px_count,
                bbox: full.bbox.map(|b| b.bop()),
            },
            w,
            h,
            |p| mask_bytes[p] != 0,
            |p| visib[p] != 0,
            valid,
        );
        out.masks.push(mask_bytes);
        out.masks_visib.push(visib);
        out.gt_info.push(info);
    }
    Ok(out)
}
