//! External and internal keypoint visibility.

use super::mask::MaskView;
use crate::geometry::{Camera, Pose};
use glam::{DVec2, DVec3};

/// External visibility, Eq. visib_external: `V_ex(p) = 1` iff the camera-frame point has `Z > 0`, its
/// projection's pixel `(floor u, floor v)` lies inside the image, and the visible mask is set there.
/// Returns the label and the projection `(u, v)`.
#[inline]
pub fn external_visibility(x_c: DVec3, camera: &Camera, visible_mask: &MaskView) -> (bool, DVec2) {
    if x_c.z <= 0.0 {
        return (false, DVec2::NAN);
    }
    let uv = camera.project(x_c);
    let v = camera
        .pixel_of(uv)
        .is_some_and(|(i, j)| visible_mask.get(i, j));
    (v, uv)
}

/// Internal visibility, Eq. visib_inner with Eqs. direction_vector and normal_camera_space:
/// `V_in(p) = 1` iff `d . n > 0` (strictly) with `d = -(R p + t)` and `n = R n_p`.
#[inline]
pub fn internal_visibility(pose: &Pose, p: DVec3, n_p: DVec3) -> bool {
    let d = -(pose.r * p + pose.t);
    d.dot(pose.r * n_p) > 0.0
}

/// Overall visibility, Eq. visib_overall: `V = V_ex * V_in`.
#[inline]
pub fn overall_visibility(v_ex: bool, v_in: bool) -> bool {
    v_ex && v_in
}

/// External visibility from a depth image, the `external: "depth"` variant of Eq. visib_external:
/// `V_ex(p) = 1` iff `Z > 0`, the pixel `(floor u, floor v)` is inside the image, and the depth `D` there
/// (mm, row-major `width x height`) satisfies `|Z - D| <= tolerance`. Missing depth (`D = 0`) falls back to
/// the visible mask at that pixel.
pub fn external_visibility_depth(
    x_c: DVec3,
    camera: &Camera,
    depth_mm: &[f32],
    tolerance: f64,
    visible_mask: &MaskView,
) -> bool {
    if x_c.z <= 0.0 {
        return false;
    }
    match camera.pixel_of(camera.project(x_c)) {
        None => false,
        Some((i, j)) => {
            let d = depth_mm[j as usize * camera.width as usize + i as usize] as f64;
            if d > 0.0 {
                (x_c.z - d).abs() <= tolerance
            } else {
                visible_mask.get(i, j)
            }
        }
    }
}
