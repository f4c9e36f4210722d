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
        let d = |p: &DVec3| set.iter().map(|s| (*p - *s).length()).fold(f64::INFINITY, f64::min);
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
    assert!(fps.distances.windows(2).all(|w| w[1] <= w[0]), "emitted distances increase");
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
            assert!((fast[i] - walk[i]).abs() <= tol, "trial {trial} entry {i}: {} vs {}", fast[i], walk[i]);
        }
        let total: f64 = fast.iter().sum();
        assert!((total - 1.0).abs() < 1e-5, "r sums to {total}");
    }
    // Nothing visible: r = 0.
    let zero = importance(&card.t_ppr, &vec![0u8; n]);
    assert!(zero.iter().all(|&x| x == 0.0));
}
