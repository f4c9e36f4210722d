//! Canonicalisation of symmetric objects (DESIGN section 6): the analytic angle against brute force, and
//! labels invariant under the object's symmetries.

mod common;

use common::*;
use glam::DVec3;
use rand::Rng;
use std::f64::consts::PI;
use vapo_synth::geometry::symmetry::axis_frame;
use vapo_synth::geometry::{Camera, ContinuousSymmetry, DiscreteSymmetry, Pose};
use vapo_synth::labels::symmetry::{apply_symmetry, continuous_angle};
use vapo_synth::objects::Builtin;

/// `(R~^T t~) . n0` of Eq. visib_internal_detail's second term for the canonical pose at angle theta,
/// computed by composing the poses numerically (not through the closed form).
fn second_term(pose: &Pose, sym: &ContinuousSymmetry, theta: f64) -> f64 {
    let s = sym.at_angle(theta);
    let p = apply_symmetry(pose, &s);
    // n0 = u of the axis frame: the first row of Q.
    let q = axis_frame(sym.axis);
    let u = q.row(0);
    // -d.n = p.n + (R~^T t~).n for a model point p with normal n = n0; the first term does not depend
    // on theta, so the second is what the canonical angle must minimise.
    (p.r.transpose() * p.t).dot(u)
}

#[test]
fn analytic_continuous_angle_equals_brute_force_minimisation_with_an_offset_axis() {
    let mut r = rng(5);
    for trial in 0..200 {
        let axis = DVec3::new(
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
        )
        .normalize();
        let sym = ContinuousSymmetry {
            axis,
            offset: DVec3::new(
                r.random_range(-30.0..30.0),
                r.random_range(-30.0..30.0),
                r.random_range(-30.0..30.0),
            ),
        };
        let pose = random_pose(&mut r, DVec3::ZERO, 500.0);
        let theta = continuous_angle(&pose, &sym);
        // Brute force: a fine grid, then golden-section refinement around the best cell.
        let steps = 3600;
        let mut best = (f64::INFINITY, 0.0);
        for i in 0..steps {
            let th = -PI + 2.0 * PI * i as f64 / steps as f64;
            let f = second_term(&pose, &sym, th);
            if f < best.0 {
                best = (f, th);
            }
        }
        let (mut a, mut b) = (
            best.1 - 2.0 * PI / steps as f64,
            best.1 + 2.0 * PI / steps as f64,
        );
        let g = (5f64.sqrt() - 1.0) / 2.0;
        for _ in 0..80 {
            let (c, d) = (b - g * (b - a), a + g * (b - a));
            if second_term(&pose, &sym, c) < second_term(&pose, &sym, d) {
                b = d;
            } else {
                a = c;
            }
        }
        let brute = 0.5 * (a + b);
        let diff = (theta - brute + PI).rem_euclid(2.0 * PI) - PI;
        assert!(
            diff.abs() < 1e-6,
            "trial {trial}: analytic {theta}, brute force {brute}"
        );
        // The minimum really is the minimum.
        assert!(second_term(&pose, &sym, theta) <= best.0 + 1e-9);
    }
}

/// A random element of the object's symmetry group (continuous angles drawn uniformly).
fn random_symmetry(b: Builtin, r: &mut rand_chacha::ChaCha8Rng) -> DiscreteSymmetry {
    let syms = b.symmetries();
    let mut s = DiscreteSymmetry {
        r: glam::DMat3::IDENTITY,
        t: DVec3::ZERO,
    };
    let compose = |a: DiscreteSymmetry, b: DiscreteSymmetry| DiscreteSymmetry {
        r: a.r * b.r,
        t: a.r * b.t + a.t,
    };
    if syms.continuous.len() >= 2 {
        return DiscreteSymmetry {
            r: random_rotation(r),
            t: DVec3::ZERO,
        };
    }
    if let Some(c) = syms.continuous.first() {
        s = compose(s, c.at_angle(r.random_range(-PI..PI)));
    }
    if !syms.discrete.is_empty() {
        let k = r.random_range(0..=syms.discrete.len());
        if k > 0 {
            s = compose(s, syms.discrete[k - 1]);
        }
        if let Some(c) = syms.continuous.first() {
            s = compose(s, c.at_angle(r.random_range(-PI..PI)));
        }
    }
    s
}

#[test]
fn labels_are_identical_for_symmetric_poses_of_builtin_objects() {
    let cam = Camera::LINEMOD;
    for b in [
        Builtin::Can,
        Builtin::Brick,
        Builtin::Sphere,
        Builtin::Spool,
    ] {
        let (mesh, card) = card_of(b, 512);
        let mut r = rng(b.id() as u64);
        for trial in 0..40 {
            let pose = random_pose(&mut r, DVec3::ZERO, 450.0);
            // The image of a symmetric object is the same for both poses: one mask serves both.
            let mask = silhouette(&mesh, &pose, &cam);
            let a = labels(&card, &pose, &cam, &mask);
            let s = random_symmetry(b, &mut r);
            let pose_s = apply_symmetry(&pose, &s);
            let bl = labels(&card, &pose_s, &cam, &mask);
            let dr = (a.canonical.pose.r - bl.canonical.pose.r)
                .to_cols_array()
                .iter()
                .fold(0.0f64, |m, v| m.max(v.abs()));
            let dt = (a.canonical.pose.t - bl.canonical.pose.t).length();
            assert!(
                dr < 1e-9 && dt < 1e-6,
                "{} trial {trial}: canonical poses differ ({dr}, {dt})",
                b.name()
            );
            assert_eq!(a.v_ex, bl.v_ex, "{} trial {trial}", b.name());
            assert_eq!(a.v_in, bl.v_in, "{} trial {trial}", b.name());
            assert_eq!(a.selected, bl.selected, "{} trial {trial}", b.name());
            for (x, y) in a.importance.iter().zip(&bl.importance) {
                assert!(
                    (x - y).abs() <= 1e-6 * x.abs().max(1e-6),
                    "{} trial {trial}",
                    b.name()
                );
            }
            // Canonicalisation is not a no-op: it found visible keypoints.
            assert!(a.n_vis > 0, "{} trial {trial}: nothing visible", b.name());
        }
    }
}

#[test]
fn canonical_pose_puts_the_reference_normal_towards_the_camera() {
    // Can: after canonicalisation, n0 = u (model x for the z axis) faces the camera: (R~ u) . -(R~ o + t~) > 0
    // whenever the camera is not on the axis.
    let (_, card) = card_of(Builtin::Can, 256);
    let mut r = rng(9);
    for _ in 0..100 {
        let pose = random_pose(&mut r, DVec3::ZERO, 400.0);
        let l = labels(&card, &pose, &Camera::LINEMOD, &vec![0u8; 640 * 480]);
        let p = l.canonical.pose;
        let towards = -(p.t);
        assert!((p.r * DVec3::X).dot(towards) >= 0.0);
    }
}
