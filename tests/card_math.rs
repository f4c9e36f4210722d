//! FPS, k-NN and PPR of object cards against independent brute-force computations.

mod common;

use common::*;
use glam::DVec3;
use vapo_synth::labels::ppr::{importance, random_walk_with_restart, restart_vector};
use vapo_synth::objects::keypoints::farthest_point_sampling;
use vapo_synth::objects::mesh::bbox_of;
use vapo_synth::objects::Builtin;

#[test]
fn fps_on_a_generated_mesh_is_the_brute_force_argmax_with_the_centre_in_the_set() {
    let mesh = Builtin::Rock.mesh();
    let pts = &mesh.positions;
    let n = 48;
    let fps = farthest_point_sampling(pts, n);
    let (lo, hi) = bbox_of(pts);
    let mut set = vec![0.5 * (lo + hi)];
    for k in 0..n {
        let d = |p: &DVec3| {
            set.iter()
                .map(|s| (*p - *s).length())
                .fold(f64::INFINITY, f64::min)
        };
        let mut best = 0;
        for i in 1..pts.len() {
            if d(&pts[i]) > d(&pts[best]) {
                best = i;
            }
        }
        assert_eq!(fps.ids[k], best, "pick {k}");
        assert_eq!(fps.distances[k], d(&pts[best]));
        set.push(pts[best]);
    }
    assert!(
        fps.distances.windows(2).all(|w| w[1] <= w[0]),
        "emitted distances increase"
    );
}

#[test]
fn card_knn_equals_brute_force_order() {
    let (_, card) = card_of(Builtin::Brick, 256);
    let k = card.params.k;
    let kp = &card.keypoints;
    for i in 0..kp.len() {
        let mut all: Vec<(f64, u32)> = (0..kp.len())
            .filter(|&j| j != i)
            .map(|j| ((kp[j] - kp[i]).length(), j as u32))
            .collect();
        all.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap().then(a.1.cmp(&b.1)));
        let expect: Vec<u32> = all[..k].iter().map(|x| x.1).collect();
        assert_eq!(&card.knn[i * k..(i + 1) * k], &expect[..], "row {i}");
    }
}

#[test]
fn t_ppr_agrees_with_power_iteration_of_the_random_walk() {
    let (_, card) = card_of(Builtin::Mug, 256);
    let n = card.n();
    let mut r = rng(3);
    for trial in 0..5 {
        let v: Vec<u8> = (0..n)
            .map(|i| {
                if trial == 0 {
                    (i == 17) as u8
                } else {
                    rand::Rng::random_bool(&mut r, 0.3) as u8
                }
            })
            .collect();
        let s = restart_vector(&v);
        let walk = random_walk_with_restart(&card.knn, card.params.k, card.params.c, &s, 1e-15);
        let fast = importance(&card.t_ppr, &v);
        for i in 0..n {
            let tol = 1e-6 * walk[i].abs() + 1e-9;
            assert!(
                (fast[i] - walk[i]).abs() <= tol,
                "trial {trial} entry {i}: {} vs {}",
                fast[i],
                walk[i]
            );
        }
        let total: f64 = fast.iter().sum();
        assert!((total - 1.0).abs() < 1e-5, "r sums to {total}");
    }
    // Nothing visible: r = 0.
    let zero = importance(&card.t_ppr, &vec![0u8; n]);
    assert!(zero.iter().all(|&x| x == 0.0));
}

/// The vectorised label kernels against the per-keypoint reference functions of the paper's equations.
#[test]
fn batched_visibility_and_importance_equal_the_reference_functions() {
    use vapo_synth::geometry::Camera;
    use vapo_synth::labels::batch_visibility::{visibility_all, KeypointColumns};
    use vapo_synth::labels::ppr::PprColumns;
    use vapo_synth::labels::visibility::{external_visibility, internal_visibility};
    use vapo_synth::labels::MaskView;
    let (mesh, card) = card_of(Builtin::Mug, 512);
    let cols = KeypointColumns::new(&card.keypoints, &card.normals);
    let ppr = PprColumns::from_row_major(&card.t_ppr, card.n());
    // The grouped layout the labels use (co-visible groups of up to PPR_GROUP_SIZE).
    let tables = vapo_synth::labels::instance::LabelTables::new(&card);
    let grouped = &tables.ppr;
    assert!(grouped.groups() > 0 && grouped.groups() < card.n() / 4);
    let cam = Camera::LINEMOD;
    let mut r = rng(21);
    for trial in 0..30 {
        // Some poses put the object partly behind the camera or outside the image.
        let mut pose = random_pose(&mut r, DVec3::ZERO, 350.0);
        if trial % 5 == 0 {
            pose.t.z = 20.0;
        }
        if trial % 7 == 0 {
            pose.t.x += 300.0;
        }
        let mask = silhouette(&mesh, &pose, &cam);
        let view = MaskView::new(cam.width, cam.height, &mask).unwrap();
        let got = visibility_all(&cols, &pose, &cam, &view);
        for i in 0..card.n() {
            let (p, n) = (card.keypoints[i], card.normals[i]);
            let (ex, uv) = external_visibility(pose.apply(p), &cam, &view);
            let inn = internal_visibility(&pose, p, n);
            assert_eq!(
                (got.v_ex[i] == 1, got.v_in[i] == 1, got.v[i] == 1),
                (ex, inn, ex && inn),
                "trial {trial} keypoint {i}"
            );
            if pose.apply(p).z > 0.0 {
                assert_eq!(got.uv[i], [uv.x as f32, uv.y as f32]);
            } else {
                assert!(got.uv[i][0].is_nan());
            }
        }
        let fast = ppr.importance(&got.v);
        let fast_grouped = grouped.importance(&got.v);
        let slow = importance(&card.t_ppr, &got.v);
        for i in 0..card.n() {
            for (name, f) in [("columns", &fast), ("grouped", &fast_grouped)] {
                assert!(
                    (f[i] - slow[i]).abs() <= 1e-12 * slow[i].abs().max(1e-300),
                    "trial {trial} entry {i} ({name})"
                );
            }
        }
    }
}
