//! Ray tracing against brute force and analytic geometry.

mod common;

use common::*;
use glam::{DMat3, DVec3};
use rand::Rng;
use vapo_synth::geometry::{Camera, Pose};
use vapo_synth::labels::visibility::internal_visibility;
use vapo_synth::objects::source::load_mesh_file;
use vapo_synth::objects::{Builtin, Mesh};
use vapo_synth::raytrace::reference_buffers::{reference_frame, PosedBvh};
use vapo_synth::raytrace::triangle::{closest_brute_force, occluded_brute_force};
use vapo_synth::raytrace::visibility::raytraced_visibility;
use vapo_synth::raytrace::MeshBvh;

/// Segments from `segment(i, rng)` (origin, direction, `t_max`): occlusion and closest hit equal brute
/// force on every ray, with the SIMD kernels (where the CPU has them) and with the portable ones. Returns
/// how many were occluded and how many rays hit.
fn check_segments(
    mesh: &Mesh,
    rays: usize,
    seed: u64,
    mut segment: impl FnMut(usize, &mut rand_chacha::ChaCha8Rng) -> (DVec3, DVec3, f64),
) -> (usize, usize) {
    let bvh = MeshBvh::new(&mesh.positions, &mesh.triangles);
    let portable = MeshBvh::new(&mesh.positions, &mesh.triangles).without_simd();
    if !bvh.uses_avx2() {
        eprintln!("note: no AVX2 on this CPU; only the portable kernels are checked");
    }
    let mut rng = rng(seed);
    let (mut occluded, mut hits) = (0, 0);
    for i in 0..rays {
        let (a, dir, t_max) = segment(i, &mut rng);
        let want = occluded_brute_force(&mesh.positions, &mesh.triangles, a, dir, 0.0, t_max);
        assert_eq!(bvh.occluded(a, dir, 0.0, t_max), want, "ray {i}: occlusion");
        assert_eq!(
            portable.occluded(a, dir, 0.0, t_max),
            want,
            "ray {i}: occlusion (portable)"
        );
        occluded += want as usize;
        let want = closest_brute_force(&mesh.positions, &mesh.triangles, a, dir, 0.0);
        assert_eq!(bvh.closest(a, dir, 0.0), want, "ray {i}: closest hit");
        assert_eq!(
            portable.closest(a, dir, 0.0),
            want,
            "ray {i}: closest hit (portable)"
        );
        hits += want.is_some() as usize;
    }
    (occluded, hits)
}

fn unit_cube_point(rng: &mut rand_chacha::ChaCha8Rng) -> DVec3 {
    DVec3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    )
}

/// Random segments around and through the mesh; half end on a vertex (like keypoint queries).
fn check_against_brute_force(mesh: &Mesh, rays: usize, seed: u64) -> (usize, usize) {
    let (lo, hi) = mesh.bbox();
    let (c, r) = (0.5 * (lo + hi), (hi - lo).length());
    check_segments(mesh, rays, seed, |i, rng| {
        let a = c + r * unit_cube_point(rng);
        if i % 2 == 0 {
            let b = mesh.positions[i * 7919 % mesh.positions.len()];
            (a, b - a, 1.0 - 1e-4)
        } else {
            let b = c + 0.5 * r * unit_cube_point(rng);
            (a, b - a, 1.0)
        }
    })
}

/// Cameras far from the mesh (10 to 20 diameters, as a camera a metre from a Linemod object), aimed at
/// vertices: ending 1e-4 short (as keypoint queries do) or running through them. The vertex lies on the
/// boundary of its triangles' boxes, and rounding a far origin to f32 moves the ray by more than the
/// boxes' margin: the traversal's widening must cover it.
fn check_far_cameras(mesh: &Mesh, rays: usize, seed: u64) -> usize {
    let (lo, hi) = mesh.bbox();
    let (c, r) = (0.5 * (lo + hi), (hi - lo).length());
    let (occluded, _) = check_segments(mesh, rays, seed, |i, rng| {
        let d = unit_cube_point(rng).normalize_or(DVec3::X);
        let a = c + rng.random_range(10.0..20.0) * r * d;
        let p = mesh.positions[rng.random_range(0..mesh.positions.len())];
        (a, p - a, if i % 2 == 0 { 1.0 - 1e-4 } else { 1.5 })
    });
    occluded
}

#[test]
fn far_cameras_equal_brute_force_on_a_generated_and_a_real_mesh() {
    let occ = check_far_cameras(&Builtin::Mug.mesh(), 1500, 3);
    assert!(occ > 200, "test set too easy: {occ} occluded");
    if let Some(data) = test_data("far cameras vs brute force (Linemod)") {
        let mesh = load_mesh_file(&data.join("lm/models/obj_000001.ply")).unwrap();
        let occ = check_far_cameras(&mesh, 1500, 4);
        assert!(occ > 200, "test set too easy: {occ} occluded");
    }
}

/// Rays with a non-finite origin or direction, or an empty or NaN range, meet nothing (as brute force).
#[test]
fn degenerate_queries_meet_nothing() {
    let m = Builtin::Rock.mesh();
    let bvh = MeshBvh::new(&m.positions, &m.triangles);
    let o = DVec3::new(0.0, 0.0, -500.0);
    for bad in [f64::NAN, f64::INFINITY] {
        assert!(!bvh.occluded(DVec3::splat(bad), DVec3::Z, 0.0, 1.0));
        assert!(!bvh.occluded(o, DVec3::new(0.0, bad, 1.0), 0.0, 1.0));
        assert_eq!(bvh.closest(o, DVec3::new(bad, 0.0, 1.0), 0.0), None);
    }
    assert!(!bvh.occluded(o, DVec3::Z * 1000.0, 0.5, 0.5));
    assert!(!bvh.occluded(o, DVec3::Z * 1000.0, 0.0, f64::NAN));
    assert!(bvh.occluded(o, DVec3::Z * 1000.0, 0.0, 1.0));
}

#[test]
fn bvh_queries_equal_brute_force_on_a_generated_mesh() {
    let (occ, hits) = check_against_brute_force(&Builtin::Mug.mesh(), 3000, 1);
    assert!(
        occ > 300 && hits > 600,
        "test set too easy: {occ} occluded, {hits} hits"
    );
}

#[test]
fn bvh_queries_equal_brute_force_on_a_real_linemod_mesh() {
    let Some(data) = test_data("bvh vs brute force (Linemod)") else {
        return;
    };
    let mesh = load_mesh_file(&data.join("lm/models/obj_000001.ply")).unwrap();
    let (occ, hits) = check_against_brute_force(&mesh, 1500, 2);
    assert!(
        occ > 150 && hits > 300,
        "test set too easy: {occ} occluded, {hits} hits"
    );
}

/// On a convex polyhedron, a vertex is visible iff the camera is in front of one of its faces. The
/// back-face rule uses the vertex normal instead; the two can only differ when the camera lies between
/// the planes of the vertex's faces (the grazing band). Everywhere else they must agree.
#[test]
fn on_a_convex_shape_ray_traced_and_back_face_visibility_agree_outside_the_grazing_band() {
    for b in [Builtin::Sphere, Builtin::Brick] {
        let (mesh, card) = card_of(b, 512);
        let bvh = MeshBvh::new(&mesh.positions, &mesh.triangles);
        // Faces around each vertex *position* (the brick has its own vertices per side).
        let key = |p: DVec3| (p.x.to_bits(), p.y.to_bits(), p.z.to_bits());
        let mut faces_at = std::collections::HashMap::<_, Vec<(DVec3, DVec3)>>::new();
        for t in &mesh.triangles {
            let [a, bb, c] = t.map(|i| mesh.positions[i as usize]);
            let n = (bb - a).cross(c - a).normalize();
            for &v in t {
                faces_at
                    .entry(key(mesh.positions[v as usize]))
                    .or_default()
                    .push((a, n));
            }
        }
        let mut r = rng(4);
        let (mut checked, mut skipped) = (0, 0);
        for _ in 0..20 {
            let pose = random_pose(&mut r, DVec3::ZERO, 300.0);
            let eye = pose.camera_centre_in_model();
            let truth = raytraced_visibility(&bvh, &card.keypoints, eye, 1e-3 * card.info.diameter);
            for (i, (p, n)) in card.keypoints.iter().zip(&card.normals).enumerate() {
                let faces = &faces_at[&key(mesh.positions[card.vertex_ids[i] as usize])];
                let rule = internal_visibility(&pose, *p, *n);
                let in_band = faces
                    .iter()
                    .any(|(a, fnrm)| ((eye - *a).dot(*fnrm) > 0.0) != rule);
                if in_band {
                    skipped += 1;
                    continue;
                }
                assert_eq!(rule, truth[i] == 1, "{} keypoint {i}", b.name());
                checked += 1;
            }
        }
        // The brick has many keypoints on its edges, where the band is every camera between two sides.
        assert!(
            checked > 3 * skipped,
            "{}: {checked} checked, {skipped} in the band",
            b.name()
        );
    }
}

#[test]
fn mug_handle_keypoints_hidden_behind_the_body_are_found_by_ray_tracing() {
    let (mesh, card) = card_of(Builtin::Mug, 512);
    let bvh = MeshBvh::new(&mesh.positions, &mesh.triangles);
    let eye = DVec3::new(-400.0, 0.0, 0.0);
    let pose = Pose::look_at(eye, DVec3::ZERO, DVec3::Z);
    let truth = raytraced_visibility(&bvh, &card.keypoints, eye, 1e-3 * card.info.diameter);
    let mut handle_facing_hidden = 0;
    let mut handle_facing = 0;
    for (i, (p, n)) in card.keypoints.iter().zip(&card.normals).enumerate() {
        if p.x > 41.0 && internal_visibility(&pose, *p, *n) {
            handle_facing += 1;
            handle_facing_hidden += (truth[i] == 0) as usize;
        }
    }
    // From the far side, every camera-facing handle keypoint is behind the body.
    assert!(handle_facing >= 5);
    assert_eq!(
        handle_facing_hidden, handle_facing,
        "{handle_facing_hidden} of {handle_facing} found"
    );
    // And from the handle's side they are visible.
    let eye2 = DVec3::new(400.0, 0.0, 0.0);
    let truth2 = raytraced_visibility(&bvh, &card.keypoints, eye2, 1e-3 * card.info.diameter);
    let seen = card
        .keypoints
        .iter()
        .enumerate()
        .filter(|(i, p)| p.x > 62.0 && truth2[*i] == 1)
        .count();
    assert!(seen > 0);
}

#[test]
fn reference_id_buffer_of_a_fronto_parallel_square_is_the_analytic_pixel_set() {
    let cam = Camera {
        fx: 100.0,
        fy: 100.0,
        cx: 32.0,
        cy: 24.0,
        width: 64,
        height: 48,
    };
    // [-10.2, 9.7] x [-7.3, 10.1] at Z = 100 projects to [21.8, 41.7] x [16.7, 34.1].
    let pos = vec![
        DVec3::new(-10.2, -7.3, 0.0),
        DVec3::new(9.7, -7.3, 0.0),
        DVec3::new(9.7, 10.1, 0.0),
        DVec3::new(-10.2, 10.1, 0.0),
    ];
    let tris = vec![[0u32, 1, 2], [0, 2, 3]];
    let bvh = MeshBvh::new(&pos, &tris);
    let pose = Pose::new(DMat3::IDENTITY, DVec3::new(0.0, 0.0, 100.0));
    let f = reference_frame(&cam, &[PosedBvh { bvh: &bvh, pose }]);
    let mut count = 0;
    for j in 0..48u32 {
        for i in 0..64u32 {
            let (u, v) = (i as f64 + 0.5, j as f64 + 0.5);
            let inside = (21.8..=41.7).contains(&u) && (16.7..=34.1).contains(&v);
            let k = (j * 64 + i) as usize;
            assert_eq!(f.ids[k] == 1, inside, "pixel ({i}, {j})");
            if inside {
                assert!((f.depth[k] - 100.0).abs() < 1e-4);
                count += 1;
            }
        }
    }
    assert_eq!(count, 20 * 17);
}

#[test]
fn reference_buffers_of_posed_meshes_equal_a_brute_force_pixel_centre_test() {
    // Real Linemod meshes when present, built-in ones otherwise.
    let meshes: Vec<Mesh> = match test_data("reference buffers on Linemod") {
        Some(d) => [1u32, 9]
            .iter()
            .map(|id| load_mesh_file(&d.join(format!("lm/models/obj_{id:06}.ply"))).unwrap())
            .collect(),
        None => vec![Builtin::Mug.mesh(), Builtin::Rock.mesh()],
    };
    let cam = Camera {
        fx: 180.0,
        fy: 180.0,
        cx: 40.3,
        cy: 30.7,
        width: 80,
        height: 60,
    };
    let mut r = rng(8);
    let bvhs: Vec<MeshBvh> = meshes
        .iter()
        .map(|m| MeshBvh::new(&m.positions, &m.triangles))
        .collect();
    let poses: Vec<Pose> = meshes
        .iter()
        .enumerate()
        .map(|(k, m)| {
            let (lo, hi) = m.bbox();
            let mut p = random_pose(&mut r, 0.5 * (lo + hi), 450.0);
            p.t.x += (k as f64 - 0.5) * 60.0; // overlapping, not coincident
            p
        })
        .collect();
    let scene: Vec<PosedBvh> = bvhs
        .iter()
        .zip(&poses)
        .map(|(b, p)| PosedBvh { bvh: b, pose: *p })
        .collect();
    let f = reference_frame(&cam, &scene);
    let mut fg = 0;
    for j in 0..cam.height {
        for i in 0..cam.width {
            let d = cam.pixel_centre_ray(i, j);
            let mut best: Option<(f64, usize)> = None;
            for (k, (m, p)) in meshes.iter().zip(&poses).enumerate() {
                let rt = p.r.transpose();
                if let Some((t, _)) =
                    closest_brute_force(&m.positions, &m.triangles, -(rt * p.t), rt * d, 0.0)
                {
                    if best.is_none_or(|b| t < b.0) {
                        best = Some((t, k));
                    }
                }
            }
            let idx = (j * cam.width + i) as usize;
            assert_eq!(
                f.ids[idx],
                best.map_or(0, |b| b.1 as u32 + 1),
                "pixel ({i}, {j})"
            );
            if let Some((t, _)) = best {
                assert!((f.depth[idx] as f64 - t).abs() < 1e-3);
                fg += 1;
            }
        }
    }
    assert!(fg > 200, "only {fg} foreground pixels");
}
