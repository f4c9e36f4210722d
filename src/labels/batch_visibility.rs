//! Visibility of all keypoints of an instance at once: Eqs. visib_external, visib_inner,
//! direction_vector, normal_camera_space and visib_overall, evaluated with exactly the arithmetic of the
//! per-keypoint functions in [`super::visibility`] (same operations in the same order, so bit-identical
//! results), laid out as columns so the compiler vectorises the arithmetic.

use super::mask::MaskView;
use crate::geometry::{Camera, Pose};
use glam::DVec3;

/// Keypoints and normals as six f64 columns (built once per object).
#[derive(Debug, Clone)]
pub struct KeypointColumns {
    px: Vec<f64>,
    py: Vec<f64>,
    pz: Vec<f64>,
    nx: Vec<f64>,
    ny: Vec<f64>,
    nz: Vec<f64>,
}

impl KeypointColumns {
    pub fn new(keypoints: &[DVec3], normals: &[DVec3]) -> Self {
        let col = |v: &[DVec3], k: usize| v.iter().map(|p| p[k]).collect::<Vec<f64>>();
        KeypointColumns {
            px: col(keypoints, 0),
            py: col(keypoints, 1),
            pz: col(keypoints, 2),
            nx: col(normals, 0),
            ny: col(normals, 1),
            nz: col(normals, 2),
        }
    }

    pub fn len(&self) -> usize {
        self.px.len()
    }

    pub fn is_empty(&self) -> bool {
        self.px.is_empty()
    }
}

/// Per-keypoint visibility of one instance.
#[derive(Debug, Clone, PartialEq)]
pub struct Visibility {
    pub v_ex: Vec<u8>,
    pub v_in: Vec<u8>,
    pub v: Vec<u8>,
    /// `(u, v)`; NaN where `Z <= 0`.
    pub uv: Vec<[f32; 2]>,
}

/// Pass 1 of [`visibility_all`], one branch-free loop so it vectorises: `x_c = R p + t` (glam's
/// `DMat3 * DVec3` order), `n_c = R n`, `d = -x_c`, `V_in = d . n_c > 0`, `u = fx X / Z + cx`,
/// `v = fy Y / Z + cy` (NaN in `uv` behind the camera), the in-image flag and the mask index (clamped into
/// the image and the mask). `floor(u)` is in `[0, w)` iff `0 <= u < w`, and truncation is floor there; NaN
/// coordinates (`Z = 0`) clamp to 0 (`f64::max` returns the non-NaN operand). The index is computed
/// exactly in f64 (pixel counts are far below 2^53), and converted without the saturating `as` (which
/// does not vectorise): it is finite and in `[0, u32::MAX]` by construction.
#[inline(always)]
fn project_portable(
    k: &KeypointColumns,
    pose: &Pose,
    cam: &Camera,
    mask: &MaskView,
    look_up: &mut MaskLookUp,
    out: &mut Visibility,
) {
    let (c0, c1, c2, t) = (pose.r.x_axis, pose.r.y_axis, pose.r.z_axis, pose.t);
    let n = k.len();
    // Equal-length slices, borrowed apart: no bounds checks or aliasing in the loop, so it vectorises.
    let (kpx, kpy, kpz) = (&k.px[..n], &k.py[..n], &k.pz[..n]);
    let (knx, kny, knz) = (&k.nx[..n], &k.ny[..n], &k.nz[..n]);
    let (idx, inside, v_in, uv) = (
        &mut look_up.idx[..n],
        &mut look_up.inside[..n],
        &mut out.v_in[..n],
        &mut out.uv[..n],
    );
    let (w, h) = (cam.width as f64, cam.height as f64);
    let stride = mask.width as f64;
    let last = mask.data.len().saturating_sub(1).min(u32::MAX as usize) as f64;
    let (wmax, hmax) = ((w - 1.0).max(0.0), (h - 1.0).max(0.0));
    for i in 0..n {
        let (px, py, pz) = (kpx[i], kpy[i], kpz[i]);
        let x = ((c0.x * px + c1.x * py) + c2.x * pz) + t.x;
        let y = ((c0.y * px + c1.y * py) + c2.y * pz) + t.y;
        let z = ((c0.z * px + c1.z * py) + c2.z * pz) + t.z;
        let (nx, ny, nz) = (knx[i], kny[i], knz[i]);
        let ncx = (c0.x * nx + c1.x * ny) + c2.x * nz;
        let ncy = (c0.y * nx + c1.y * ny) + c2.y * nz;
        let ncz = (c0.z * nx + c1.z * ny) + c2.z * nz;
        let dn = ((-x) * ncx + (-y) * ncy) + (-z) * ncz;
        v_in[i] = (dn > 0.0) as u8;
        let u = cam.fx * x / z + cam.cx;
        let v = cam.fy * y / z + cam.cy;
        let front = z > 0.0;
        inside[i] = (front & (u >= 0.0) & (v >= 0.0) & (u < w) & (v < h)) as u8;
        let col = u.max(0.0).min(wmax).trunc();
        let row = v.max(0.0).min(hmax).trunc();
        let at = (row * stride + col).min(last);
        // SAFETY: `row` and `col` are finite and non-negative (clamped; NaN clamps to 0), `stride` is
        // finite, so `at` is finite and in `[0, last]` with `last <= u32::MAX`.
        idx[i] = unsafe { at.to_int_unchecked::<u32>() };
        let nan = f32::NAN;
        uv[i] = [
            if front { u as f32 } else { nan },
            if front { v as f32 } else { nan },
        ];
    }
}

crate::avx2_kernel!(fn project(k: &KeypointColumns, pose: &Pose, cam: &Camera, mask: &MaskView, look_up: &mut MaskLookUp, out: &mut Visibility) => project_portable);

/// Pass 1's results for the mask look-ups of pass 2: the mask index and the in-image flag per keypoint.
struct MaskLookUp {
    idx: Vec<u32>,
    inside: Vec<u8>,
}

/// Evaluates every keypoint's `V_ex`, `V_in`, `V` and `(u, v)` under `pose`.
pub fn visibility_all(
    k: &KeypointColumns,
    pose: &Pose,
    cam: &Camera,
    mask: &MaskView,
) -> Visibility {
    let n = k.len();
    let mut out = Visibility {
        v_ex: vec![0; n],
        v_in: vec![0; n],
        v: vec![0; n],
        uv: vec![[f32::NAN; 2]; n],
    };
    let mut look_up = MaskLookUp {
        idx: vec![0; n],
        inside: vec![0; n],
    };
    project(k, pose, cam, mask, &mut look_up, &mut out);
    // Pass 2: the mask look-ups (independent loads, so they overlap), then the flags.
    for i in 0..n {
        let set = mask
            .data
            .get(look_up.idx[i] as usize)
            .is_some_and(|&m| m != 0);
        let ex = (look_up.inside[i] != 0) & set;
        out.v_ex[i] = ex as u8;
        out.v[i] = ex as u8 & out.v_in[i];
    }
    out
}

/// The number of non-zero flags. Counted in byte lanes over blocks of 255 (no lane can overflow), which
/// vectorises to a compare and a subtract per 16-64 flags; `filter().count()` widens every flag to 64 bits.
pub fn count_set(flags: &[u8]) -> usize {
    flags
        .chunks(255)
        .map(|block| block.iter().fold(0u8, |s, &x| s + (x != 0) as u8) as usize)
        .sum()
}

#[cfg(test)]
mod tests {
    use super::count_set;

    /// Equal to a plain count for lengths around the 255-flag blocks, all flags set (the most a block
    /// can hold) and flags other than 1.
    #[test]
    fn count_set_equals_a_plain_count() {
        for n in [0, 1, 254, 255, 256, 510, 511, 512, 1000, 4096] {
            for flags in [
                vec![1u8; n],
                (0..n).map(|i| (i % 3 == 0) as u8 * (i % 7) as u8).collect(),
                (0..n).map(|i| (i * 37 % 256) as u8).collect::<Vec<u8>>(),
            ] {
                assert_eq!(
                    count_set(&flags),
                    flags.iter().filter(|&&x| x != 0).count(),
                    "length {n}"
                );
            }
        }
    }
}
