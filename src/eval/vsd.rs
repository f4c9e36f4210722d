//! VSD, the Visible Surface Discrepancy (Hodaň et al., "On Evaluation of 6D Object Pose
//! Estimation", ECCVW 2016; the BOP19 variant of bop_toolkit's `pose_error.vsd` with the `step`
//! cost and `visibility.py`'s `bop19` mode), on depth images the caller renders.
//!
//! Depth images are row-major camera Z in mm, 0 where nothing was measured or drawn. They are turned
//! into distance images (distance from the camera centre, bop_toolkit's `depth_im_to_dist_im_fast`)
//! in f64; the visibility test compares them in f32, as bop_toolkit does, so the masks are the same
//! pixel for pixel.

use crate::geometry::Camera;

/// BOP19's misalignment tolerances τ and correctness thresholds θ of VSD and MSSD (fractions of the
/// object diameter): `np.arange(0.05, 0.51, 0.05)`, whose values are `0.05 + 0.05 i` in f64 (0.15 is
/// `0.15000000000000002`, as in bop_toolkit).
pub fn bop19_fractions() -> Vec<f64> {
    (0..10).map(|i| 0.05 + 0.05 * i as f64).collect()
}

/// BOP19's MSPD thresholds (px at a 640 px wide image): `np.arange(5, 51, 5)`.
pub fn bop19_mspd_thresholds() -> Vec<f64> {
    (1..=10).map(|i| 5.0 * i as f64).collect()
}

/// VSD's visibility tolerance δ (mm) for a BOP dataset: 5 mm for ITODD, 15 mm for every other
/// (bop_toolkit's `eval_bop19_pose.py`).
pub fn bop19_delta_mm(dataset: &str) -> f64 {
    if dataset == "itodd" {
        5.0
    } else {
        15.0
    }
}

/// The distance image of `depth` (camera Z, mm; 0 = none): at pixel `(x, y)` the distance from the
/// camera centre to the point of depth `z`, `z √(((x - cx)/fx)² + ((y - cy)/fy)² + 1)`, 0 where
/// `z` is 0 (bop_toolkit's `depth_im_to_dist_im_fast`, in the same operation order).
pub fn distance_image(depth: &[f32], camera: &Camera) -> Vec<f64> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    debug_assert_eq!(depth.len(), w * h);
    let xs: Vec<f64> = (0..w).map(|x| (x as f64 - camera.cx) / camera.fx).collect();
    let mut out = Vec::with_capacity(depth.len());
    for y in 0..h {
        let py = (y as f64 - camera.cy) / camera.fy;
        for x in 0..w {
            let z = depth[y * w + x] as f64;
            out.push(((xs[x] * z).powi(2) + (py * z).powi(2) + z * z).sqrt());
        }
    }
    out
}

/// Whether the model surface at a pixel counts as visible in the test image (`visibility.py`,
/// `bop19` mode): the model is drawn there and lies at most `delta` behind the test surface, or the
/// test image has no measurement there.
fn visible(test: f64, model: f64, delta: f32) -> bool {
    model > 0.0 && ((model as f32 - test as f32) <= delta || test == 0.0)
}

/// VSD errors of an estimate, one per misalignment tolerance in `taus`: over the union `U` of the
/// visibility masks of the ground-truth and estimated renders, the share of pixels whose distances
/// differ by at least τ (divided by `diameter` when given, as in BOP19) plus the pixels in only one
/// mask, `(|{p ∈ V_gt ∩ V_est : |d_gt - d_est| ≥ τ}| + |U \ (V_gt ∩ V_est)|) / |U|` (bop_toolkit's
/// `vsd`, `cost_type="step"`); 1 for every τ when `U` is empty. The images are distance images
/// ([`distance_image`]) of one size.
pub fn vsd(
    test: &[f64],
    gt: &[f64],
    est: &[f64],
    delta: f64,
    taus: &[f64],
    diameter: Option<f64>,
) -> Vec<f64> {
    debug_assert!(test.len() == gt.len() && gt.len() == est.len());
    let delta = delta as f32;
    let mut union = 0u64;
    let mut inter_dists = Vec::new();
    for ((&t, &g), &e) in test.iter().zip(gt).zip(est) {
        if g == 0.0 && e == 0.0 {
            continue;
        }
        let v_gt = visible(t, g, delta);
        // The estimate is also visible wherever the ground truth is and the estimate is drawn
        // (equation (14) of the ECCVW paper).
        let v_est = visible(t, e, delta) || (v_gt && e > 0.0);
        if v_gt || v_est {
            union += 1;
        }
        if v_gt && v_est {
            let d = (g - e).abs();
            inter_dists.push(match diameter {
                Some(dia) => d / dia,
                None => d,
            });
        }
    }
    if union == 0 {
        return vec![1.0; taus.len()];
    }
    let complement = union - inter_dists.len() as u64;
    taus.iter()
        .map(|&tau| {
            let costs = inter_dists.iter().filter(|&&d| d >= tau).count() as u64;
            (costs + complement) as f64 / union as f64
        })
        .collect()
}

/// Whether the projections of two spheres of `radius` centred at `a` and `b` (camera frame, mm)
/// overlap, approximately (bop_toolkit's `overlapping_sphere_projections`): estimates whose
/// spheres do not overlap the ground truth's get VSD 1 without rendering.
pub fn sphere_projections_overlap(radius: f64, a: glam::DVec3, b: glam::DVec3) -> bool {
    if a.z == 0.0 || b.z == 0.0 {
        return false;
    }
    let (pa, pb) = (a / a.z, b / b.z);
    let dist = ((pa.x - pb.x).powi(2) + (pa.y - pb.y).powi(2)).sqrt();
    dist < radius * (1.0 / a.z + 1.0 / b.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam(w: u32, h: u32) -> Camera {
        Camera {
            fx: 500.0,
            fy: 500.0,
            cx: w as f64 / 2.0,
            cy: h as f64 / 2.0,
            width: w,
            height: h,
        }
    }

    /// A square of constant depth `z` at `x0..x1` × `y0..y1`.
    fn square(c: &Camera, x0: usize, x1: usize, y0: usize, y1: usize, z: f32) -> Vec<f32> {
        let w = c.width as usize;
        let mut d = vec![0f32; w * c.height as usize];
        for y in y0..y1 {
            for x in x0..x1 {
                d[y * w + x] = z;
            }
        }
        d
    }

    /// The estimate equal to the ground truth in an unoccluded scene: no discrepancy at any τ.
    #[test]
    fn a_perfect_estimate_has_no_discrepancy() {
        let c = cam(64, 48);
        let gt = distance_image(&square(&c, 10, 30, 10, 30, 500.0), &c);
        let e = vsd(&gt, &gt, &gt, 15.0, &bop19_fractions(), Some(100.0));
        assert!(e.iter().all(|&v| v == 0.0), "{e:?}");
    }

    /// Disjoint silhouettes: every pixel of the union is in one mask only, so VSD is 1; shifted by
    /// half its width, 200 of the union's 600 pixels are shared, and with equal depths the error is
    /// 400 / 600 at every τ.
    #[test]
    fn silhouette_overlap_counts_the_pixels_in_one_mask_only() {
        let c = cam(64, 48);
        let test = distance_image(&square(&c, 0, 20, 0, 20, 500.0), &c);
        let gt = test.clone();
        let far = distance_image(&square(&c, 40, 60, 20, 40, 500.0), &c);
        assert!(vsd(&test, &gt, &far, 15.0, &[0.1], Some(100.0))
            .iter()
            .all(|&v| v == 1.0));
        let half = distance_image(&square(&c, 10, 30, 0, 20, 500.0), &c);
        // The estimate's pixels outside the test object lie over empty test depth: visible.
        let e = vsd(&test, &gt, &half, 15.0, &[0.1, 0.3], Some(100.0));
        for v in e {
            assert!((v - 400.0 / 600.0).abs() < 1e-12, "{v}");
        }
    }

    /// An estimate 20 mm behind the ground truth (a tenth of a 200 mm diameter): costs at τ ≤ 0.1 of
    /// the diameter (the step cost is `≥ τ`), none above; and hidden behind the test surface by more
    /// than δ it is not visible at all.
    #[test]
    fn depth_offsets_cost_at_tolerances_below_them() {
        let c = cam(64, 48);
        let test = distance_image(&square(&c, 10, 30, 10, 30, 500.0), &c);
        let behind = distance_image(&square(&c, 10, 30, 10, 30, 510.0), &c);
        // 10 mm behind the test surface, within δ = 15: visible, the distances differ by about 10 mm
        // (a little more off the optical axis).
        let e = vsd(&test, &test, &behind, 15.0, &[0.04, 0.06], Some(200.0));
        assert_eq!(e, vec![1.0, 0.0]);
        let deep = distance_image(&square(&c, 10, 30, 10, 30, 530.0), &c);
        // 30 mm behind: not visible by the test, but visible where the ground truth is.
        let e = vsd(&test, &test, &deep, 15.0, &[0.2], Some(200.0));
        assert_eq!(e, vec![0.0]);
        let e = vsd(&test, &test, &deep, 15.0, &[0.1], Some(200.0));
        assert_eq!(e, vec![1.0]);
    }

    /// Against the definition: the distance of a pixel's point is the length of its back-projection.
    #[test]
    fn distance_images_are_lengths_of_back_projected_points() {
        let c = cam(8, 6);
        let depth: Vec<f32> = (0..48).map(|i| 100.0 + i as f32).collect();
        let d = distance_image(&depth, &c);
        for y in 0..6 {
            for x in 0..8 {
                let z = depth[y * 8 + x] as f64;
                let p = glam::DVec3::new(
                    (x as f64 - c.cx) / c.fx * z,
                    (y as f64 - c.cy) / c.fy * z,
                    z,
                );
                assert!((d[y * 8 + x] - p.length()).abs() < 1e-9);
            }
        }
    }
}
