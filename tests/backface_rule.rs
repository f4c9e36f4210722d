//! The back-face rule of internal visibility (Eq. visib_inner) against analytic geometry.

mod common;

use common::*;
use glam::DVec3;
use vapo_synth::geometry::Pose;
use vapo_synth::labels::visibility::internal_visibility;
use vapo_synth::objects::card::{CardParams, CardSource, ObjectCard};
use vapo_synth::objects::{Builtin, ModelInfo};

/// On a tessellated sphere with *computed* (area-weighted) normals, V_in equals the analytic visible cap
/// `p . C > r^2` (C the camera centre in model coordinates) for every keypoint outside a grazing band.
#[test]
fn sphere_back_face_rule_matches_the_analytic_visible_cap() {
    let mut mesh = Builtin::Sphere.mesh();
    mesh.normals.clear();
    mesh.finish(std::path::Path::new("sphere")).unwrap();
    assert!(mesh.normals_computed);
    let info = ModelInfo::compute(&mesh.positions);
    let card = ObjectCard::build(
        4,
        &mesh,
        &info,
        CardParams {
            n: 512,
            ..CardParams::default()
        },
        CardSource {
            file: "sphere".into(),
            sha256: String::new(),
        },
        std::path::Path::new("sphere"),
    )
    .unwrap();
    let mut r = rng(11);
    let mut checked = 0;
    let mut visible = 0;
    for _ in 0..50 {
        let pose = random_pose(&mut r, DVec3::ZERO, 300.0);
        let c = pose.camera_centre_in_model();
        for (p, n) in card.keypoints.iter().zip(&card.normals) {
            let rad = p.length();
            // Grazing band: the view ray within ~1.5 degrees of the tangent plane.
            let cos = (c - *p).normalize().dot(p.normalize());
            if cos.abs() < 0.025 {
                continue;
            }
            let analytic = p.dot(c) > rad * rad;
            assert_eq!(
                internal_visibility(&pose, *p, *n),
                analytic,
                "keypoint {p}, camera {c}"
            );
            checked += 1;
            visible += analytic as usize;
        }
    }
    assert!(checked > 50 * 480, "grazing band too wide: {checked}");
    // From 300 mm a sphere of radius 40 shows a cap of (1 - r/d)/2 ≈ 43% of its area.
    let frac = visible as f64 / checked as f64;
    assert!((0.38..0.48).contains(&frac), "visible fraction {frac}");
}

/// Does the segment from `c` to `p` pass through the mug body (solid cylinder r < 40, |z| < 47.5)?
fn blocked_by_mug_body(c: DVec3, p: DVec3) -> bool {
    (1..200).any(|i| {
        let q = c + (p - c) * (i as f64 / 200.0);
        q.x * q.x + q.y * q.y < 38.0 * 38.0 && q.z.abs() < 47.0
    })
}

/// Looking at the mug from the side opposite the handle, handle keypoints that face the camera are
/// V_in = 1 although the body hides them: the approximation the ray tracer is there to check.
#[test]
fn mug_handle_keypoints_facing_the_camera_are_internally_visible_even_when_occluded() {
    let (_, card) = card_of(Builtin::Mug, 512);
    // Camera on the -x axis, 400 mm away, looking at the origin.
    let eye = DVec3::new(-400.0, 0.0, 0.0);
    let pose = Pose::look_at(eye, DVec3::ZERO, DVec3::Z);
    let mut handle = 0;
    let mut facing_but_hidden = 0;
    for (p, n) in card.keypoints.iter().zip(&card.normals) {
        if p.x < 41.0 {
            continue; // body, not handle
        }
        handle += 1;
        if internal_visibility(&pose, *p, *n) && blocked_by_mug_body(eye, *p) {
            facing_but_hidden += 1;
        }
    }
    assert!(handle > 20, "only {handle} handle keypoints");
    assert!(
        facing_but_hidden >= 5,
        "expected camera-facing handle keypoints hidden behind the body, found {facing_but_hidden} of {handle}"
    );
}
