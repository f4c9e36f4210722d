//! Shared helpers of the integration tests.
#![allow(dead_code)]

pub mod files;
pub mod http;
pub mod s3;
pub mod server;

use glam::{DMat3, DVec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;
use vapo_synth::geometry::so3::rotation_from_uniforms;
use vapo_synth::geometry::{Camera, Pose};
use vapo_synth::labels::instance::KeypointSet;
use vapo_synth::labels::instance::LabelTables;
use vapo_synth::labels::{label_instance, InstanceLabels, LabelParams, MaskView};
use vapo_synth::objects::card::{CardParams, CardSource, ObjectCard};
use vapo_synth::objects::{Builtin, Mesh};
use vapo_synth::render::cpu_raster::{rasterise, RasterInstance};

/// `../shared/data` or `$VAPO_TEST_DATA`, if present; prints why a test is skipped otherwise.
pub fn test_data(test: &str) -> Option<PathBuf> {
    let p = std::env::var_os("VAPO_TEST_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    if p.join("lm/models").is_dir() {
        Some(p)
    } else {
        eprintln!(
            "SKIP {test}: no test data at {} (set VAPO_TEST_DATA)",
            p.display()
        );
        None
    }
}

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

pub fn random_rotation(rng: &mut ChaCha8Rng) -> DMat3 {
    rotation_from_uniforms(rng.random(), rng.random(), rng.random())
}

/// A random pose with the object centre in the middle part of the Linemod frustum, ~`dist` mm away.
pub fn random_pose(rng: &mut ChaCha8Rng, centre: DVec3, dist: f64) -> Pose {
    let r = random_rotation(rng);
    let z = dist * rng.random_range(0.8..1.2);
    let x = rng.random_range(-0.2..0.2) * z;
    let y = rng.random_range(-0.15..0.15) * z;
    Pose::new(r, DVec3::new(x, y, z) - r * centre)
}

/// A card built from a mesh with default N (unless given) and the object's info.
pub fn card_of(b: Builtin, n: usize) -> (Mesh, ObjectCard) {
    let mesh = b.mesh();
    let info = b.model_info(&mesh);
    let params = CardParams {
        n,
        ..CardParams::default()
    };
    let source = CardSource {
        file: format!("builtin:{}", b.name()),
        sha256: String::new(),
    };
    let card = ObjectCard::build(
        b.id(),
        &mesh,
        &info,
        params,
        source,
        std::path::Path::new(b.name()),
    )
    .expect("built-in card builds");
    (mesh, card)
}

/// The visible mask of a lone object at `pose` (CPU rasteriser).
pub fn silhouette(mesh: &Mesh, pose: &Pose, camera: &Camera) -> Vec<u8> {
    let f = rasterise(
        camera,
        &[RasterInstance {
            positions: &mesh.positions,
            triangles: &mesh.triangles,
            pose: *pose,
        }],
    );
    f.visible_mask(0)
}

/// Labels of `card` at `pose` against `mask`.
pub fn labels(card: &ObjectCard, pose: &Pose, camera: &Camera, mask: &[u8]) -> InstanceLabels {
    let tables = LabelTables::new(card);
    let set = KeypointSet::new(card, &tables);
    let view = MaskView::new(camera.width, camera.height, mask).expect("mask size");
    label_instance(&set, pose, camera, &view, &LabelParams::default())
}

/// A small job of two built-in objects: 8 images of 160 x 120 in 4 shards of 2 (the scale-out and
/// object-store tests compare runs of it).
pub const SMALL_JOB: &str = r#"{
  "objects": [{"builtin": "can"}, {"builtin": "spool"}],
  "counts": {"images": 8, "views_per_scene": 2, "objects_per_scene": [1, 2]},
  "camera": {"fx": 200, "fy": 200, "cx": 80, "cy": 60, "width": 160, "height": 120},
  "scene": {"camera_distance": [400, 550]},
  "keypoints": {"n": 64, "k": 8},
  "output": {"chunk_size": 2},
  "seed": 9
}"#;

/// Path of the built binary.
pub fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_vapo-synth"))
}

/// Runs `render SPEC --out OUT` on `threads` rayon threads; panics with its stderr when it fails.
pub fn render_job(spec: &std::path::Path, out: &std::path::Path, threads: &str) {
    let o = std::process::Command::new(bin())
        .args([
            "render",
            spec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// All files under `dir`, relative, with their bytes, sorted by path.
pub fn snapshot(dir: &std::path::Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

/// [`snapshot`] of an output folder without its `job.json` (which holds the run's timings).
pub fn snapshot_without_job_json(dir: &std::path::Path) -> Vec<(PathBuf, Vec<u8>)> {
    snapshot(dir)
        .into_iter()
        .filter(|(p, _)| p != std::path::Path::new("job.json"))
        .collect()
}

/// Two snapshots hold the same files with the same bytes; `what` names the comparison in the failure.
pub fn assert_same_files(a: &[(PathBuf, Vec<u8>)], b: &[(PathBuf, Vec<u8>)], what: &str) {
    let names = |v: &[(PathBuf, Vec<u8>)]| v.iter().map(|f| f.0.clone()).collect::<Vec<_>>();
    assert_eq!(names(a), names(b), "{what}: different files");
    for ((p, x), (_, y)) in a.iter().zip(b) {
        assert!(x == y, "{what}: {} differs", p.display());
    }
}

/// A square `[x0, x1] x [y0, y1]` in the plane z = 0 of its model frame, as two triangles.
pub fn square(x0: f64, x1: f64, y0: f64, y1: f64) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    (
        vec![
            DVec3::new(x0, y0, 0.0),
            DVec3::new(x1, y0, 0.0),
            DVec3::new(x1, y1, 0.0),
            DVec3::new(x0, y1, 0.0),
        ],
        vec![[0, 1, 2], [0, 2, 3]],
    )
}
