//! Per-pose errors of an estimated pose against the ground truth, as bop_toolkit's `pose_error.py`
//! computes them (Hodaň et al., "BOP: Benchmark for 6D Object Pose Estimation", ECCV 2018; ADD and
//! ADD-S: Hinterstoisser et al., ACCV 2012). Poses map model points (mm) into the camera frame;
//! `points` are the model's points (bop_toolkit takes the vertices of `models_eval/` when present);
//! `symmetries` come from [`crate::eval::symmetry_set::symmetry_transformations`].

use crate::eval::nearest::PointTree;
use crate::geometry::{Camera, Pose};
use glam::DVec3;

/// MSSD, the Maximum Symmetry-aware Surface Distance (mm): over the symmetries `S`, the least of
/// the largest distance `max_x |P_est x - P_gt S x|` (bop_toolkit's `mssd`).
pub fn mssd(est: &Pose, gt: &Pose, points: &[DVec3], symmetries: &[Pose]) -> f64 {
    least_over_symmetries(gt, symmetries, |gt_sym| {
        points
            .iter()
            .map(|&x| (est.apply(x) - gt_sym.apply(x)).length())
            .fold(0.0, f64::max)
    })
}

/// MSPD, the Maximum Symmetry-aware Projection Distance (px): as [`mssd`] with the distances taken
/// between the points' projections by `camera` (bop_toolkit's `mspd`).
pub fn mspd(est: &Pose, gt: &Pose, camera: &Camera, points: &[DVec3], symmetries: &[Pose]) -> f64 {
    let projected: Vec<_> = points
        .iter()
        .map(|&x| camera.project(est.apply(x)))
        .collect();
    least_over_symmetries(gt, symmetries, |gt_sym| {
        points
            .iter()
            .zip(&projected)
            .map(|(&x, &u)| (u - camera.project(gt_sym.apply(x))).length())
            .fold(0.0, f64::max)
    })
}

/// The least of `error(P_gt S)` over the symmetries `S` (`P_gt` when there are none).
fn least_over_symmetries(gt: &Pose, symmetries: &[Pose], error: impl Fn(&Pose) -> f64) -> f64 {
    if symmetries.is_empty() {
        return error(gt);
    }
    symmetries
        .iter()
        .map(|s| error(&gt.compose(s)))
        .fold(f64::INFINITY, f64::min)
}

/// ADD, the Average Distance of model points (mm): `mean_x |P_est x - P_gt x|` (bop_toolkit's
/// `add`). `NaN` for no points.
pub fn add(est: &Pose, gt: &Pose, points: &[DVec3]) -> f64 {
    let sum: f64 = points
        .iter()
        .map(|&x| (est.apply(x) - gt.apply(x)).length())
        .sum();
    sum / points.len() as f64
}

/// ADD-S, the average distance to the closest point (mm): for each model point in the ground-truth
/// pose, the distance to the nearest model point in the estimated pose, averaged (bop_toolkit's
/// `adi`). Exact nearest neighbours from a k-d tree of `points` ([`PointTree`]); [`add_s_with`]
/// takes a tree built once per model. `NaN` for no points.
pub fn add_s(est: &Pose, gt: &Pose, points: &[DVec3]) -> f64 {
    add_s_with(&PointTree::new(points), est, gt, points)
}

/// [`add_s`] with the k-d tree of `points`: each ground-truth point is taken into the estimate's
/// model frame, `R_estᵀ (P_gt x - t_est)`, where its nearest model point is the nearest posed one.
pub fn add_s_with(tree: &PointTree, est: &Pose, gt: &Pose, points: &[DVec3]) -> f64 {
    let back = est.r.transpose();
    let sum: f64 = points
        .iter()
        .map(|&x| tree.nearest_distance(back * (gt.apply(x) - est.t)))
        .sum();
    sum / points.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::symmetry_set::{symmetry_transformations, BOP19_MAX_SYM_DISC_STEP};
    use crate::geometry::{ContinuousSymmetry, Symmetries};
    use glam::DMat3;

    fn ring(n: usize, r: f64) -> Vec<DVec3> {
        (0..n)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / n as f64;
                DVec3::new(r * a.cos(), r * a.sin(), 0.0)
            })
            .collect()
    }

    /// A shift by `d` moves every point by `d`: ADD and MSSD are `d`, ADD-S (the nearest shifted point)
    /// at most `d`.
    #[test]
    fn a_translation_moves_every_point_by_its_length() {
        let points = ring(36, 50.0);
        let gt = Pose::new(DMat3::IDENTITY, DVec3::new(0.0, 0.0, 500.0));
        let est = Pose::new(DMat3::IDENTITY, DVec3::new(3.0, 4.0, 500.0));
        assert!((add(&est, &gt, &points) - 5.0).abs() < 1e-12);
        assert!((mssd(&est, &gt, &points, &[]) - 5.0).abs() < 1e-12);
        // The nearest point of the shifted ring is at most 5 mm away, and closer for some.
        let s = add_s(&est, &gt, &points);
        assert!(s > 0.0 && s <= 5.0 + 1e-12, "{s}");
    }

    /// A ring turned about its axis by one of its own steps: ADD sees the chord, ADD-S nothing, and
    /// MSSD with the ring's continuous symmetry nothing up to the discretisation.
    #[test]
    fn a_turn_about_a_symmetry_axis_costs_nothing_with_the_symmetry() {
        let points = ring(36, 50.0);
        let gt = Pose::new(DMat3::IDENTITY, DVec3::new(0.0, 0.0, 500.0));
        let turn = std::f64::consts::TAU / 36.0 * 5.0;
        let est = Pose::new(DMat3::from_rotation_z(turn), gt.t);
        let chord = 2.0 * 50.0 * (turn / 2.0).sin();
        assert!((add(&est, &gt, &points) - chord).abs() < 1e-9);
        assert!(add_s(&est, &gt, &points) < 1e-9);
        let sym = Symmetries {
            discrete: vec![],
            continuous: vec![ContinuousSymmetry {
                axis: DVec3::Z,
                offset: DVec3::ZERO,
            }],
        };
        let syms = symmetry_transformations(&sym, BOP19_MAX_SYM_DISC_STEP);
        // The nearest discretised turn is at most half a step (π/315) away: a chord of 50 mm · π/315.
        let bound = 50.0 * std::f64::consts::PI / 315.0;
        assert!(mssd(&est, &gt, &points, &syms) <= bound + 1e-9);
        assert!(mssd(&est, &gt, &points, &[]) > chord - 1e-9);
        let cam = Camera::LINEMOD;
        let px = mspd(&est, &gt, &cam, &points, &syms);
        assert!(px <= bound * cam.fx / 500.0 + 1e-6, "{px}");
    }
}
