//! Closest-hit ray queries on the GPU (issue 30's first part: an obvhs BVH flattened into storage
//! buffers and traversed in WGSL) against the same traversal on the CPU, which the unit tests check
//! against brute force: on the built-in mug and, when present, a Linemod model, rays from around the
//! object towards it and past it hit the same triangles at the same distances.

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
