//! `vapo-synth bench physics`: the rigid-body drop of a `bop_ycbv` scene (21 targets and 6
//! distractors in the recipe's 4 m room, BlenderProc's start box and settings) timed on one thread,
//! the colliders' construction and the pile's check on the meshes (`scene::mesh_depth`) timed apart.
//! Writes `physics_input.json`, the same meshes' collider
//! parts, start poses and settings, for the pybullet peer (bench/peers/physics_pybullet.py), which
//! drops them with Bullet in the same run.

use crate::commands::error::{write_file, IoContext, Result};
use crate::geometry::Pose;
use crate::objects::source::MeshSource;
use crate::objects::{Builtin, Mesh};
use crate::scene::collider::ColliderKind;
use crate::scene::mesh_depth::{deepest_pair, PosedMesh};
use crate::scene::physics::{
    blenderproc_start_box, drop_bodies, drop_bodies_at, start_poses_in, DropSettings, Floor,
    START_ATTEMPTS,
};
use crate::scene::placement::PlacementGeometry;
use crate::scene::rng::SceneRng;
use glam::DQuat;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// The arguments of `bench physics`.
#[derive(clap::Args, Debug)]
pub struct PhysicsArgs {
    /// Scenes dropped (each its own start poses).
    #[arg(long, default_value_t = 5)]
    scenes: u64,
    /// `decomposition` or `hull`.
    #[arg(long, default_value = "decomposition")]
    collider: String,
    /// A folder of BOP models (obj_*.ply) for the targets (default: ../shared/data/lm/models or
    /// $VAPO_TEST_DATA's, else the built-in objects).
    #[arg(long)]
    models: Option<PathBuf>,
    /// Where physics_input.json goes.
    #[arg(long)]
    out: PathBuf,
}

/// `bop_ycbv`'s objects per scene.
const TARGETS: usize = 21;
const DISTRACTORS: usize = 6;

fn target_meshes(models: Option<&Path>) -> Result<Vec<Mesh>> {
    let dir = models.map(Path::to_path_buf).unwrap_or_else(|| {
        std::env::var_os("VAPO_TEST_DATA")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from("../shared/data"))
            .join("lm/models")
    });
    let mut files: Vec<PathBuf> = match std::fs::read_dir(&dir) {
        Ok(rd) => rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "ply"))
            .collect(),
        Err(_) => Vec::new(),
    };
    files.sort();
    if files.is_empty() {
        eprintln!(
            "note: no models at {} (set VAPO_TEST_DATA or --models): using the built-in objects",
            dir.display()
        );
        return Ok(Builtin::ALL.iter().map(|b| b.mesh()).collect());
    }
    files
        .iter()
        .map(|p| {
            Ok(MeshSource::Cad {
                path: p.clone(),
                scale: 1.0,
            }
            .load()?
            .mesh)
        })
        .collect()
}

/// Runs the benchmark; prints one JSON line.
pub fn run(a: PhysicsArgs) -> Result<()> {
    let kind = match a.collider.as_str() {
        "hull" => ColliderKind::Hull,
        "decomposition" => ColliderKind::Decomposition,
        other => {
            return Err(crate::commands::error::CommandError::argument(
                "--collider",
                format!("expected `decomposition` or `hull`, got `{other}`"),
            ))
        }
    };
    let targets = target_meshes(a.models.as_deref())?;
    let distractors = [Builtin::Mug, Builtin::Can, Builtin::Spool].map(|b| b.mesh());
    let meshes: Vec<Arc<Mesh>> = targets
        .into_iter()
        .chain(distractors)
        .map(Arc::new)
        .collect();
    let n_targets = meshes.len() - 3;
    let t0 = Instant::now();
    let geoms: Vec<PlacementGeometry> = meshes
        .iter()
        .map(|m| PlacementGeometry::new(m.clone()).with_collider(kind))
        .collect();
    // rapier's shapes (hulls, and a decomposition's mesh BVH), which the first drop would build.
    for g in &geoms {
        g.collider().rigid();
        // Which meshes the pile's check measures (once per mesh per job, as the drop does).
        g.is_closed();
    }
    let collider_ms = t0.elapsed().as_secs_f64() * 1e3;
    let settings = DropSettings::BLENDERPROC;
    let floor = Floor {
        half_mm: 2000.0,
        walls_mm: Some(4000.0),
    };
    let mut scene_ms = Vec::new();
    let (mut check_ms, mut deepest_mm) = (Vec::new(), 0f64);
    let mut simulated = Vec::new();
    let mut scenes_json = Vec::new();
    let (mut removed, mut unsettled) = (0usize, 0usize);
    for s in 0..a.scenes {
        let mut rng = SceneRng::new(1, s);
        // The recipe's draw: 21 targets cycling over the models, 6 distractors over the built-ins.
        let chosen: Vec<usize> = (0..TARGETS)
            .map(|i| i % n_targets)
            .chain((0..DISTRACTORS).map(|i| n_targets + i % 3))
            .collect();
        let refs: Vec<&PlacementGeometry> = chosen.iter().map(|&k| &geoms[k]).collect();
        let largest = refs.iter().map(|g| g.radius).fold(0.0, f64::max);
        let ab = [200.0, 300.0];
        let starts = start_poses_in(
            &mut rng,
            &refs,
            |rng| blenderproc_start_box(rng, ab, largest),
            START_ATTEMPTS,
        );
        let bodies = drop_bodies_at(&refs, &starts);
        let t = Instant::now();
        let out = drop_bodies(&bodies, floor, &settings);
        scene_ms.push(t.elapsed().as_secs_f64() * 1e3);
        // The pile's check on the meshes that `scene.placement: "drop"` makes after every drop.
        let t = Instant::now();
        let posed: Vec<PosedMesh> = starts
            .iter()
            .zip(&out.poses)
            .filter_map(|(&(k, _), p)| p.ok().map(|p| PosedMesh::new(refs[k], p)))
            .collect();
        let deepest = deepest_pair(&posed).map_or(0.0, |d| d.0);
        check_ms.push(t.elapsed().as_secs_f64() * 1e3);
        deepest_mm = deepest_mm.max(deepest);
        simulated.push(out.simulated_s);
        // A scene `scene.placement: "drop"` would drop again (it never settled).
        unsettled += (out.unsettled > 0) as usize;
        removed += out.poses.iter().filter(|p| p.is_err()).count() + (refs.len() - starts.len());
        scenes_json.push(json!({"bodies": starts.iter().map(|&(k, p)| body_json(chosen[k], &p)).collect::<Vec<_>>()}));
    }
    let shapes: Vec<serde_json::Value> = geoms
        .iter()
        .map(|g| {
            json!({"parts": g.collider().parts.iter().map(|part| part.iter().map(|p| [p.x / 1e3, p.y / 1e3, p.z / 1e3]).collect::<Vec<_>>()).collect::<Vec<_>>()})
        })
        .collect();
    let input = json!({
        "settings": {
            "time_step_s": settings.time_step_s, "substeps": settings.substeps,
            "solver_iterations": settings.solver_iterations, "friction": settings.friction,
            "linear_damping": settings.linear_damping, "angular_damping": settings.angular_damping,
            "mass_kg": settings.mass_kg, "min_time_s": settings.min_time_s,
            "max_time_s": settings.max_time_s, "check_interval_s": settings.check_interval_s,
            "rest_distance_m": settings.rest_distance_m, "rest_angle_rad": settings.rest_angle_rad,
        },
        "floor_half_m": floor.half_mm / 1e3,
        "walls": {"half_m": floor.half_mm / 1e3, "height_m": 4.0},
        "shapes": shapes,
        "scenes": scenes_json,
    });
    std::fs::create_dir_all(&a.out).at("creating", &a.out)?;
    let path = a.out.join("physics_input.json");
    write_file(&path, input.to_string().as_bytes())?;
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let parts: usize = geoms.iter().map(|g| g.collider().parts.len()).sum();
    println!(
        "{}",
        json!({
            "bench": "physics", "impl": "vapo-synth (rapier3d 0.36)", "collider": a.collider,
            "objects_per_scene": TARGETS + DISTRACTORS, "scenes": a.scenes,
            "ms_per_scene": mean(&scene_ms),
            "ms_per_scene_min": scene_ms.iter().copied().fold(f64::INFINITY, f64::min),
            "mesh_check_ms_per_scene": mean(&check_ms), "deepest_mm": deepest_mm,
            "simulated_s_mean": mean(&simulated), "simulated_s": simulated, "removed": removed,
            "unsettled_scenes": unsettled,
            "collider_ms": collider_ms, "meshes": geoms.len(), "parts_per_mesh": parts as f64 / geoms.len() as f64,
            "threads": 1,
        })
    );
    Ok(())
}

fn body_json(shape: usize, p: &Pose) -> serde_json::Value {
    let q = DQuat::from_mat3(&p.r).normalize();
    json!({"shape": shape, "position": [p.t.x / 1e3, p.t.y / 1e3, p.t.z / 1e3], "quaternion_xyzw": [q.x, q.y, q.z, q.w]})
}
