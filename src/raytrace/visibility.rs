//! Exact self-occlusion of keypoints by ray tracing: the ground truth the back-face rule
//! (Eq. visib_inner) approximates.

use super::mesh_bvh::MeshBvh;
use glam::DVec3;
use rayon::prelude::*;

/// Default end-of-segment tolerance as a fraction of the object diameter (DESIGN section 9).
pub const DEFAULT_EPS_FRACTION: f64 = 1e-3;

/// Ray-traced internal visibility of each keypoint from `camera` (model coordinates): keypoint p is
/// visible iff the segment from the camera centre to p meets no triangle before `|p - C| - eps`.
///
/// The keypoint is a mesh vertex, so its own triangles are hit at the very end of the segment; stopping
/// `eps` short of it excludes them (and, with them, the triangle test's weak watertightness at the shared
/// vertex). Surfaces closer than `eps` to the keypoint along the ray are therefore not seen as occluders:
/// use an `eps` well below the thinnest wall of the object (default 1e-3 x diameter).
pub fn raytraced_visibility(
    bvh: &MeshBvh,
    keypoints: &[DVec3],
    camera: DVec3,
    eps: f64,
) -> Vec<u8> {
    keypoints
        .par_iter()
        .map(|p| {
            let dir = *p - camera;
            let len = dir.length();
            if len <= eps {
                return 1;
            }
            (!bvh.occluded(camera, dir, 0.0, 1.0 - eps / len)) as u8
        })
        .collect()
}
