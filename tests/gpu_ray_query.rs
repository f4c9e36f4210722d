//! Closest-hit ray queries on the GPU (issue 30's first part: an obvhs BVH flattened into storage
//! buffers and traversed in WGSL) against the same traversal on the CPU, which the unit tests check
//! against brute force: on the built-in mug and, when present, a Linemod model, rays from around the
//! object towards it and past it hit the same triangles at the same distances; and a scene's pixel-centre
//! rays traced on the GPU give the instance ids and depths of the f64 CPU reference frame.

mod common;

use rand::{Rng, SeedableRng};
use vapo_synth::objects::{Builtin, Mesh};
use vapo_synth::raytrace::flat_bvh::FlatBvh;
use vapo_synth::render::gpu::ray_query::{GpuHit, GpuRay};
use vapo_synth::render::gpu::GpuRenderer;

/// Rays from a sphere of 1.5 diameters around the mesh's centre: 3 in 4 towards a point in its box, the
/// rest in random directions (most of which miss).
fn rays(mesh: &Mesh, n: usize, seed: u64) -> Vec<GpuRay> {
    let (lo, hi) =
        mesh.positions
            .iter()
            .fold(([f64::MAX; 3], [f64::MIN; 3]), |(mut lo, mut hi), p| {
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
                (lo, hi)
            });
    let centre: Vec<f64> = (0..3).map(|a| 0.5 * (lo[a] + hi[a])).collect();
    let size = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|k| {
            let mut u = [0.0f64; 3];
            loop {
                for c in &mut u {
                    *c = rng.random_range(-1.0..1.0);
                }
                let l = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
                if l > 0.1 && l <= 1.0 {
                    u = u.map(|c| c / l);
                    break;
                }
            }
            let origin: Vec<f64> = (0..3).map(|a| centre[a] + 1.5 * size * u[a]).collect();
            let dir: Vec<f64> = if k % 4 == 3 {
                (0..3).map(|_| rng.random_range(-1.0..1.0)).collect()
            } else {
                (0..3)
                    .map(|a| rng.random_range(lo[a]..hi[a]) - origin[a])
                    .collect()
            };
            GpuRay {
                origin: [origin[0] as f32, origin[1] as f32, origin[2] as f32],
                t_max: f32::MAX,
                dir: [dir[0] as f32, dir[1] as f32, dir[2] as f32],
                pad: 0,
            }
        })
        .collect()
}

fn check(name: &str, mesh: &Mesh, gpu: &mut GpuRenderer, n: usize) {
    let positions: Vec<[f32; 3]> = mesh
        .positions
        .iter()
        .map(|p| [p.x as f32, p.y as f32, p.z as f32])
        .collect();
    let bvh = FlatBvh::build(&positions, &mesh.triangles, 4);
    let rays = rays(mesh, n, 11);
    let t0 = std::time::Instant::now();
    let hits = gpu
        .closest_hits(&bvh, &rays)
        .unwrap_or_else(|e| panic!("{e}"));
    let gpu_s = t0.elapsed().as_secs_f64();
    assert_eq!(hits.len(), rays.len());
    let (mut hit, mut same_id, mut worst) = (0usize, 0usize, 0f32);
    let mut disagree = Vec::new();
    for (r, h) in rays.iter().zip(&hits) {
        let cpu = bvh.closest_hit(r.origin, r.dir, r.t_max);
        match (cpu, h.id == GpuHit::NONE) {
            (None, true) => {}
            (Some((t, id)), false) => {
                hit += 1;
                same_id += (id == h.id) as usize;
                worst = worst.max((t - h.t).abs() / t);
            }
            _ => disagree.push((r, cpu, *h)),
        }
    }
    eprintln!(
        "{name}: {} triangles, {} rays in {gpu_s:.2} s on the GPU: {hit} hits, {same_id} on the same \
         triangle, {} hit/miss disagreements, worst relative t difference {worst:.2e}",
        bvh.triangles.len(),
        rays.len(),
        disagree.len()
    );
    assert!(hit > n / 2, "{hit} of {n} rays hit");
    // The GPU may fuse multiply-adds where the CPU rounds twice: only rays that graze an edge may go
    // another way.
    assert!(
        disagree.len() * 10_000 <= n,
        "{name}: {:?}",
        &disagree[..disagree.len().min(5)]
    );
    assert!(
        same_id * 10_000 >= hit * 9_990,
        "{name}: {same_id} of {hit} on the same triangle"
    );
    assert!(worst < 1e-4, "{name}: t differs by {worst:.2e} relative");
}

#[test]
fn gpu_closest_hits_equal_the_cpu_traversal() {
    let mut gpu = GpuRenderer::new().unwrap_or_else(|e| panic!("{e}"));
    eprintln!("adapter: {}", gpu.adapter());
    check("mug", &Builtin::Mug.mesh(), &mut gpu, 100_000);
    // No triangles: every ray misses.
    let empty = FlatBvh::build(&[], &[], 4);
    let r = GpuRay {
        origin: [0.0; 3],
        t_max: 1.0,
        dir: [0.0, 0.0, 1.0],
        pad: 0,
    };
    let h = gpu.closest_hits(&empty, &[r]).unwrap();
    assert_eq!(h[0].id, GpuHit::NONE);
    if let Some(data) = common::test_data("gpu_closest_hits_equal_the_cpu_traversal (Linemod)") {
        let m = vapo_synth::objects::source::load_mesh_file(&data.join("lm/models/obj_000001.ply"))
            .unwrap_or_else(|e| panic!("{e}"));
        check("lm obj_000001", &m, &mut gpu, 100_000);
    }
}

#[test]
fn a_scene_traced_on_the_gpu_gives_the_reference_frames_ids_and_depth() {
    use vapo_synth::geometry::{Camera, Pose};
    use vapo_synth::raytrace::reference_buffers::{reference_frame, PosedBvh};
    use vapo_synth::raytrace::MeshBvh;
    let mut gpu = GpuRenderer::new().unwrap_or_else(|e| panic!("{e}"));
    let camera = Camera {
        fx: 572.4,
        fy: 573.6,
        cx: 325.3,
        cy: 242.0,
        width: 640,
        height: 480,
    };
    let meshes: Vec<Mesh> = [
        Builtin::Mug,
        Builtin::Can,
        Builtin::Brick,
        Builtin::Rock,
        Builtin::Spool,
    ]
    .iter()
    .map(|b| b.mesh())
    .collect();
    let mut rng = common::rng(3);
    let poses: Vec<Pose> = meshes
        .iter()
        .map(|m| {
            let c = m.positions.iter().fold(glam::DVec3::ZERO, |a, p| a + *p)
                / m.positions.len() as f64;
            common::random_pose(&mut rng, c, 500.0)
        })
        .collect();
    let posed: Vec<(&Mesh, Pose)> = meshes.iter().zip(poses.iter().copied()).collect();
    let (bvh, first) = FlatBvh::build_posed(&posed, 4);
    // Camera-frame rays through the pixel centres with z = 1: t is the hit's Z.
    let rays: Vec<GpuRay> = (0..camera.height)
        .flat_map(|j| (0..camera.width).map(move |i| (i, j)))
        .map(|(i, j)| {
            let d = camera.pixel_centre_ray(i, j);
            GpuRay {
                origin: [0.0; 3],
                t_max: f32::MAX,
                dir: [d.x as f32, d.y as f32, d.z as f32],
                pad: 0,
            }
        })
        .collect();
    let hits = gpu
        .closest_hits(&bvh, &rays)
        .unwrap_or_else(|e| panic!("{e}"));
    let bvhs: Vec<MeshBvh> = meshes
        .iter()
        .map(|m| MeshBvh::new(&m.positions, &m.triangles))
        .collect();
    let scene: Vec<PosedBvh> = bvhs
        .iter()
        .zip(&poses)
        .map(|(bvh, pose)| PosedBvh { bvh, pose: *pose })
        .collect();
    let want = reference_frame(&camera, &scene);
    let (mut covered, mut id_differs, mut worst) = (0usize, 0usize, 0f32);
    for (k, h) in hits.iter().enumerate() {
        let id = if h.id == GpuHit::NONE {
            0
        } else {
            FlatBvh::instance_of(&first, h.id) as u32 + 1
        };
        covered += (want.ids[k] != 0) as usize;
        if id != want.ids[k] {
            id_differs += 1;
        } else if id != 0 {
            worst = worst.max((h.t - want.depth[k]).abs());
        }
    }
    eprintln!(
        "{} pixels, {covered} covered: {id_differs} with another instance or background than the f64 \
         reference, depth within {worst:.4} mm elsewhere",
        hits.len()
    );
    assert!(covered > 10_000, "{covered} pixels covered");
    // f32 against f64: only pixels whose centre grazes a silhouette may go the other way.
    assert!(
        id_differs * 1000 <= covered,
        "{id_differs} of {covered} pixels differ"
    );
    assert!(worst < 0.01, "depth differs by {worst} mm");
}
