//! Benchmark drivers behind `vapo-synth bench ...`: they time this crate's implementation and write the
//! exact input the committed peer scripts (bench/peers/) time in the same run.

use crate::commands::error::{write_file, CommandError, IoContext, Result};
use crate::geometry::so3::rotation_from_uniforms;
use crate::geometry::{Camera, Pose};
use crate::labels::instance::KeypointSet;
use crate::labels::instance::LabelTables;
use crate::labels::{label_instance, InstanceLabels, LabelParams, MaskView};
use crate::objects::card::{CardParams, CardSource, ObjectCard};
use crate::objects::keypoints::farthest_point_sampling;
use crate::objects::knn::knn_graph;
use crate::objects::ppr_matrix::{ppr_matrix, ppr_residual};
use crate::objects::source::MeshSource;
use crate::objects::{Builtin, ModelInfo};
use crate::render::cpu_raster::{rasterise, RasterInstance};
use crate::util::npz::{write_npz, Array};
use glam::DVec3;
use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;
use std::path::Path;
use std::time::Instant;

/// The benchmark's mesh: the given file, or a built-in object.
fn bench_mesh(mesh: Option<&Path>, default: Builtin) -> Result<crate::objects::source::LoadedMesh> {
    let source = match mesh {
        Some(p) => MeshSource::Cad {
            path: p.to_path_buf(),
            scale: 1.0,
        },
        None => MeshSource::Builtin(default),
    };
    Ok(source.load()?)
}

fn uniform(rng: &mut ChaCha8Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// Per-instance labels on one core: `instances` instances cycling over `distinct` poses and masks of the
/// object in `mesh` (a Linemod PLY, or the built-in mug when `None`). Writes `input.npz` for the numpy
/// peer and `rust_output.npz`, prints one JSON line.
pub fn bench_labels(
    mesh: Option<&Path>,
    instances: usize,
    distinct: usize,
    repeat: usize,
    out: &Path,
) -> Result<()> {
    let loaded = bench_mesh(mesh, Builtin::Mug)?;
    let info = ModelInfo::compute(&loaded.mesh.positions);
    let src = CardSource {
        file: loaded.label.clone(),
        sha256: loaded.sha256.clone(),
    };
    let card = ObjectCard::build(
        0,
        &loaded.mesh,
        &info,
        CardParams::default(),
        src,
        Path::new(&loaded.label),
    )?;
    let cam = Camera::LINEMOD;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut poses = Vec::new();
    let mut masks = Vec::new();
    for i in 0..distinct {
        let r = rotation_from_uniforms(uniform(&mut rng), uniform(&mut rng), uniform(&mut rng));
        let z = 4.0 * info.diameter * (0.8 + 0.4 * uniform(&mut rng));
        let c = DVec3::new(
            (uniform(&mut rng) - 0.5) * 0.3 * z,
            (uniform(&mut rng) - 0.5) * 0.2 * z,
            z,
        );
        let pose = Pose::new(r, c - r * info.centre());
        let frame = rasterise(
            &cam,
            &[RasterInstance {
                positions: &loaded.mesh.positions,
                triangles: &loaded.mesh.triangles,
                pose,
            }],
        );
        let mut m = frame.visible_mask(0);
        // Every fourth mask is half occluded (a box over its left half), one in 16 empty (fallback).
        if i % 4 == 1 {
            let cols = (cam.width / 2) as usize;
            for row in m.chunks_mut(cam.width as usize) {
                row[..cols].fill(0);
            }
        }
        if i % 16 == 3 {
            m.fill(0);
        }
        poses.push(pose);
        masks.push(m);
    }
    let tables = LabelTables::new(&card);
    let set = KeypointSet::new(&card, &tables);
    let params = LabelParams::default();
    // Timed repeats drop each result once made (a pipeline writes and frees it); a checksum keeps the
    // work observable. The outputs written for comparison come from one more, untimed pass.
    let label_one = |i: usize| {
        let k = i % distinct;
        let view = MaskView::new(cam.width, cam.height, &masks[k]).expect("mask size");
        label_instance(&set, &poses[k], &cam, &view, &params)
    };
    let mut best = f64::INFINITY;
    let mut checksum = 0usize;
    for _ in 0..repeat.max(1) {
        let t0 = Instant::now();
        for i in 0..instances {
            let l = label_one(i);
            checksum = checksum.wrapping_add(l.n_vis + l.selected[0] as usize);
        }
        best = best.min(t0.elapsed().as_secs_f64());
    }
    let results: Vec<InstanceLabels> = (0..instances).map(label_one).collect();
    std::fs::create_dir_all(out).at("creating", out)?;
    // The peer's input: the same card arrays (f32 values widened), poses, camera and masks.
    let n = card.n();
    let kp: Vec<f64> = card.keypoints.iter().flat_map(|p| p.to_array()).collect();
    let nr: Vec<f64> = card.normals.iter().flat_map(|p| p.to_array()).collect();
    let mut rs = Vec::new();
    let mut ts = Vec::new();
    for i in 0..instances {
        let p = poses[i % distinct];
        rs.extend(p.r_row_major());
        ts.extend(p.t.to_array());
    }
    let mask_flat: Vec<u8> = masks.concat();
    let (w, h) = (cam.width as usize, cam.height as usize);
    let input = write_npz(&[
        ("keypoints", &Array::from_f64(&[n, 3], &kp)),
        ("normals", &Array::from_f64(&[n, 3], &nr)),
        ("t_ppr", &Array::from_f32(&[n, n], &card.t_ppr)),
        ("K", &Array::from_f64(&[3, 3], &cam.k_row_major())),
        ("R", &Array::from_f64(&[instances, 3, 3], &rs)),
        ("t", &Array::from_f64(&[instances, 3], &ts)),
        ("masks", &Array::from_u8(&[distinct, h, w], &mask_flat)),
        (
            "min_visible_fraction",
            &Array::from_f64(&[], &[params.min_visible_fraction]),
        ),
    ]);
    write_file(&out.join("input.npz"), &input)?;
    let refs: Vec<&InstanceLabels> = results.iter().collect();
    let gt: Vec<i32> = (0..instances as i32).collect();
    write_file(
        &out.join("rust_output.npz"),
        &crate::dataset::kp_files::image_kp_npz(&refs, &gt, n),
    )?;
    println!(
        "{}",
        json!({
            "impl": "vapo-synth", "bench": "labels", "object": loaded.label, "instances": instances, "n": n,
            "seconds": best, "instances_per_s": instances as f64 / best, "threads": 1, "checksum": checksum,
        })
    );
    Ok(())
}

/// Times FPS, k-NN and `t_ppr` for each N over the vertices of `mesh`, with the inverse's accuracy.
pub fn bench_prepare(mesh: Option<&Path>, ns: &[usize], k: usize, c: f64) -> Result<()> {
    let loaded = bench_mesh(mesh, Builtin::Rock)?;
    for &n in ns {
        if n > loaded.mesh.positions.len() {
            return Err(CommandError::invalid(format!(
                "{} has {} vertices, fewer than N = {n}",
                loaded.label,
                loaded.mesh.positions.len()
            )));
        }
        let t0 = Instant::now();
        let fps = farthest_point_sampling(&loaded.mesh.positions, n);
        let t_fps = t0.elapsed().as_secs_f64();
        let pts: Vec<DVec3> = fps.ids.iter().map(|&i| loaded.mesh.positions[i]).collect();
        let t1 = Instant::now();
        let knn = knn_graph(&pts, k);
        let t_knn = t1.elapsed().as_secs_f64();
        let t2 = Instant::now();
        let t = ppr_matrix(&knn, n, k, c);
        let t_ppr = t2.elapsed().as_secs_f64();
        let residual = ppr_residual(&t, &knn, n, k, c);
        // The f32 matrix as stored: its worst column-sum error.
        let col_err = (0..n)
            .map(|j| ((0..n).map(|i| t[i * n + j] as f32 as f64).sum::<f64>() - 1.0).abs())
            .fold(0.0f64, f64::max);
        println!(
            "{}",
            json!({
                "impl": "vapo-synth", "bench": "prepare", "object": loaded.label, "n": n, "k": k,
                "fps_s": t_fps, "knn_s": t_knn, "t_ppr_s": t_ppr, "threads": rayon::current_num_threads(),
                "residual_max_abs": residual, "f32_column_sum_err": col_err,
            })
        );
    }
    Ok(())
}

/// Occlusion and closest-hit rays/s on one mesh: `rays` segments from points on a sphere of radius
/// 2 x diameter to mesh vertices (the keypoint-visibility query), ending 1e-3 x diameter short. Writes
/// `input.npz` for the Open3D peer and `rust_output.npz` (`occluded` u8, `t_hit` f32) for comparison.
/// `portable` selects the kernels a CPU without AVX2 runs.
pub fn bench_raycast(
    mesh: Option<&Path>,
    rays: usize,
    repeat: usize,
    portable: bool,
    out: &Path,
) -> Result<()> {
    use crate::raytrace::MeshBvh;
    use rayon::prelude::*;
    let loaded = bench_mesh(mesh, Builtin::Mug)?;
    let m = &loaded.mesh;
    let info = ModelInfo::compute(&m.positions);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let f32v = |v: DVec3| DVec3::new(v.x as f32 as f64, v.y as f32 as f64, v.z as f32 as f64);
    let mut origins = Vec::with_capacity(rays);
    let mut dirs = Vec::with_capacity(rays);
    let mut tfar = Vec::with_capacity(rays);
    let eps = 1e-3 * info.diameter;
    for _ in 0..rays {
        let d = rotation_from_uniforms(uniform(&mut rng), uniform(&mut rng), uniform(&mut rng))
            * DVec3::Z;
        let o = f32v(info.centre() + 2.0 * info.diameter * d);
        let p = m.positions[(rng.next_u64() % m.positions.len() as u64) as usize];
        let dir = f32v(p - o);
        origins.push(o);
        dirs.push(dir);
        tfar.push((1.0 - eps / dir.length()) as f32 as f64);
    }
    let t0 = Instant::now();
    let mut bvh = MeshBvh::new(&m.positions, &m.triangles);
    let build = t0.elapsed().as_secs_f64();
    if portable {
        bvh = bvh.without_simd();
    }
    let mut best_occ = f64::INFINITY;
    let mut best_closest = f64::INFINITY;
    let mut occluded = Vec::new();
    let mut t_hit = Vec::new();
    for _ in 0..repeat.max(1) {
        let t0 = Instant::now();
        occluded = (0..rays)
            .into_par_iter()
            .map(|i| bvh.occluded(origins[i], dirs[i], 0.0, tfar[i]) as u8)
            .collect::<Vec<u8>>();
        best_occ = best_occ.min(t0.elapsed().as_secs_f64());
        let t0 = Instant::now();
        t_hit = (0..rays)
            .into_par_iter()
            .map(|i| {
                bvh.closest(origins[i], dirs[i], 0.0)
                    .map_or(f32::INFINITY, |h| h.0 as f32)
            })
            .collect::<Vec<f32>>();
        best_closest = best_closest.min(t0.elapsed().as_secs_f64());
    }
    std::fs::create_dir_all(out).at("creating", out)?;
    let flat = |v: &[DVec3]| -> Vec<f32> {
        v.iter()
            .flat_map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect()
    };
    let tris: Vec<i32> = m
        .triangles
        .iter()
        .flat_map(|t| t.map(|x| x as i32))
        .collect();
    let tf: Vec<f32> = tfar.iter().map(|&x| x as f32).collect();
    let input = write_npz(&[
        (
            "vertices",
            &Array::from_f32(&[m.positions.len(), 3], &flat(&m.positions)),
        ),
        (
            "triangles",
            &Array::from_i32(&[m.triangles.len(), 3], &tris),
        ),
        ("origins", &Array::from_f32(&[rays, 3], &flat(&origins))),
        ("directions", &Array::from_f32(&[rays, 3], &flat(&dirs))),
        ("tfar", &Array::from_f32(&[rays], &tf)),
    ]);
    write_file(&out.join("input.npz"), &input)?;
    let output = write_npz(&[
        ("occluded", &Array::from_u8(&[rays], &occluded)),
        ("t_hit", &Array::from_f32(&[rays], &t_hit)),
    ]);
    write_file(&out.join("rust_output.npz"), &output)?;
    println!(
        "{}",
        json!({
            "impl": "vapo-synth", "bench": "raycast", "object": loaded.label, "rays": rays,
            "triangles": m.triangles.len(), "build_s": build, "occlusion_s": best_occ,
            "occlusion_rays_per_s": rays as f64 / best_occ, "closest_s": best_closest,
            "closest_rays_per_s": rays as f64 / best_closest, "threads": rayon::current_num_threads(), "avx2": bvh.uses_avx2(),
        })
    );
    Ok(())
}

/// The benchmarks (see bench/run.sh, which runs the peers on the same input).
#[derive(clap::Subcommand, Debug)]
pub enum BenchCommand {
    /// Per-instance labels on one core; writes the numpy peer's input.
    Labels {
        /// PLY of the object (default: the built-in mug).
        #[arg(long)]
        mesh: Option<std::path::PathBuf>,
        #[arg(long, default_value_t = 2000)]
        instances: usize,
        #[arg(long, default_value_t = 64)]
        distinct: usize,
        #[arg(long, default_value_t = 3)]
        repeat: usize,
        #[arg(long)]
        out: std::path::PathBuf,
    },
    /// Occlusion and closest-hit rays/s; writes the Open3D peer's input.
    Raycast {
        #[arg(long)]
        mesh: Option<std::path::PathBuf>,
        #[arg(long, default_value_t = 1_000_000)]
        rays: usize,
        #[arg(long, default_value_t = 3)]
        repeat: usize,
        /// Use the portable kernels even where the CPU has AVX2 (what a CPU without it gets).
        #[arg(long)]
        portable: bool,
        #[arg(long)]
        out: std::path::PathBuf,
    },
    /// FPS, k-NN and t_ppr times for several N.
    Prepare {
        #[arg(long)]
        mesh: Option<std::path::PathBuf>,
        #[arg(long, value_delimiter = ',', default_value = "512,1024,2048,4096")]
        n: Vec<usize>,
        #[arg(long, default_value_t = 20)]
        k: usize,
        #[arg(long, default_value_t = 0.85)]
        c: f64,
    },
    /// Texture filtering on a ground plane at grazing angles against a supersampled reference (issue 18).
    Filtering(crate::commands::bench_filtering::FilteringArgs),
    /// The CPU side of a labelled image: a job's render outputs recorded once, then replayed through
    /// the real encode, label and write stages on N threads into real shards (issue 20).
    Pipeline(crate::commands::bench_pipeline::PipelineArgs),
    /// The rigid-body drop of a `bop_ycbv` scene (27 objects) on one thread; writes the pybullet
    /// peer's input (issue 29).
    Physics(crate::commands::bench_physics::PhysicsArgs),
    /// A job's sample stage alone (scenes, physics, camera rules), one scene at a time and in the
    /// windows `render` samples ahead of the renderer: the images/s it feeds a GPU (issue 29).
    Sample(crate::commands::bench_sample::SampleArgs),
}

/// Runs a benchmark.
pub fn run(command: BenchCommand) -> Result<()> {
    match command {
        BenchCommand::Labels {
            mesh,
            instances,
            distinct,
            repeat,
            out,
        } => bench_labels(mesh.as_deref(), instances, distinct, repeat, &out),
        BenchCommand::Raycast {
            mesh,
            rays,
            repeat,
            portable,
            out,
        } => bench_raycast(mesh.as_deref(), rays, repeat, portable, &out),
        BenchCommand::Prepare { mesh, n, k, c } => bench_prepare(mesh.as_deref(), &n, k, c),
        BenchCommand::Filtering(a) => crate::commands::bench_filtering::run(a),
        BenchCommand::Pipeline(a) => crate::commands::bench_pipeline::run(a),
        BenchCommand::Physics(a) => crate::commands::bench_physics::run(a),
        BenchCommand::Sample(a) => crate::commands::bench_sample::run(a),
    }
}
