//! `scene_recon_view.json` (BOP layout) / `.recon_view.json` (webdataset): for each instance of
//! scene_gt, in the same order, the reconstruction whose mesh was drawn (nearest view, DESIGN section 11)
//! and its angle to the pose's viewing direction; `null` for CAD objects. Written only by jobs with
//! CAD-free objects.

use serde::{Deserialize, Serialize};

/// One instance's drawn reconstruction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReconViewEntry {
    pub obj_id: u32,
    /// 0-based index into the set's `views`; `None` for a CAD object.
    pub view: Option<usize>,
    /// Angle (degrees) between that view's direction and the pose's viewing direction.
    pub angle_deg: Option<f64>,
}
