//! The pose errors of `vapo_synth::eval` against bop_toolkit's own `pose_error.py` and
//! `misc.get_symmetry_transformations` (`../shared/reference/bop_toolkit`, run with the test venv's
//! numpy and scipy), on perturbed poses of built-in objects (a continuously symmetric can, a brick
//! with discrete symmetries, an asymmetric mug) and of the Linemod models when present (from
//! `models_eval/` where it has them, as bop_toolkit takes them).
//! Skipped with a message when the reference or its Python is absent.

mod common;

use glam::{DMat3, DVec3};
use rand::Rng;
use serde_json::json;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;
use vapo_synth::eval::pose_error::{add, add_s, mspd, mssd};
use vapo_synth::eval::symmetry_set::{symmetry_transformations, BOP19_MAX_SYM_DISC_STEP};
use vapo_synth::geometry::{Camera, Pose};
use vapo_synth::objects::model_info::{models_info_json, read_models_info, ModelInfo};
use vapo_synth::objects::source::MeshSource;
use vapo_synth::objects::Builtin;

/// Where bop_toolkit's files and a Python with numpy and scipy are, or why the test is skipped.
fn reference() -> Option<(PathBuf, PathBuf)> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let toolkit = std::env::var_os("VAPO_BOP_TOOLKIT")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("../shared/reference/bop_toolkit"));
    let python = std::env::var_os("VAPO_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join(".venv/bin/python"));
    let probe = Command::new(&python)
        .arg("-c")
        .arg("import sys; sys.path.insert(0, sys.argv[1]); from bop_toolkit_lib import pose_error, misc")
        .arg(&toolkit)
        .output();
    match probe {
        Ok(o) if o.status.success() => Some((toolkit, python)),
        _ => {
            eprintln!(
                "SKIP: bop_toolkit at {} does not load with {} (set VAPO_BOP_TOOLKIT, VAPO_PYTHON)",
                toolkit.display(),
                python.display()
            );
            None
        }
    }
}

/// Runs `script` with `args` in the reference's Python and parses what it prints as JSON.
fn run_python<T: serde::de::DeserializeOwned>(
    python: &std::path::Path,
    script: &str,
    args: &[&std::path::Path],
) -> T {
    let out = Command::new(python)
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

const PYTHON: &str = r#"
import json, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from bop_toolkit_lib import misc, pose_error
doc = json.load(open(sys.argv[2]))
infos = {int(k): v for k, v in doc["models_info"].items()}
out = []
for c in doc["cases"]:
    pts = np.array(c["points"], dtype=np.float64)
    syms = misc.get_symmetry_transformations(infos[c["obj_id"]], 0.01)
    K = np.array(c["K"], dtype=np.float64).reshape(3, 3)
    R_e = np.array(c["R_est"]).reshape(3, 3); t_e = np.array(c["t_est"]).reshape(3, 1)
    R_g = np.array(c["R_gt"]).reshape(3, 3); t_g = np.array(c["t_gt"]).reshape(3, 1)
    out.append({
        "syms": len(syms),
        "mssd": float(pose_error.mssd(R_e, t_e, R_g, t_g, pts, syms)),
        "mspd": float(pose_error.mspd(R_e, t_e, R_g, t_g, K, pts, syms)),
        "add": float(pose_error.add(R_e, t_e, R_g, t_g, pts)),
        "adi": float(pose_error.adi(R_e, t_e, R_g, t_g, pts)),
    })
print(json.dumps(out))
"#;

/// At most `n` of `points`, every k-th (the same subset on both sides).
fn thin(points: &[DVec3], n: usize) -> Vec<DVec3> {
    let k = points.len().div_ceil(n).max(1);
    points.iter().step_by(k).copied().collect()
}

/// Estimates around a ground-truth pose: turns of 1° to 90° about random axes, about the model's
/// z axis (the can's symmetry axis), and shifts of 1% to 30% of the diameter.
fn estimates(rng: &mut rand_chacha::ChaCha8Rng, gt: &Pose, diameter: f64) -> Vec<Pose> {
    let mut out = Vec::new();
    for (deg, shift) in [
        (1.0, 0.01),
        (5.0, 0.05),
        (20.0, 0.1),
        (90.0, 0.3),
        (0.0, 0.02),
    ] {
        let axis = common::random_rotation(rng) * DVec3::Z;
        let turn = DMat3::from_axis_angle(axis, f64::to_radians(deg));
        let dir = common::random_rotation(rng) * DVec3::X;
        out.push(Pose::new(turn * gt.r, gt.t + dir * shift * diameter));
    }
    let spin = DMat3::from_rotation_z(rng.random_range(0.0..std::f64::consts::TAU));
    out.push(Pose::new(gt.r * spin, gt.t));
    out
}

#[test]
fn pose_errors_equal_bop_toolkit() {
    let Some((toolkit, python)) = reference() else {
        return;
    };
    let camera = Camera::LINEMOD;
    let mut rng = common::rng(32);
    let mut models: Vec<(u32, Vec<DVec3>, ModelInfo)> = Vec::new();
    for (id, b) in [
        (101, Builtin::Can),
        (102, Builtin::Brick),
        (103, Builtin::Mug),
    ] {
        let mesh = b.mesh();
        let info = b.model_info(&mesh);
        models.push((id, thin(&mesh.positions, 800), info));
    }
    if let Some(data) = common::test_data("pose_errors_equal_bop_toolkit") {
        // bop_toolkit's rule: models_eval/ where it has the model, else models/.
        let infos = read_models_info(&data.join("lm/models/models_info.json")).unwrap();
        for (&id, info) in &infos {
            let name = format!("obj_{id:06}.ply");
            let Some(path) = ["lm/models_eval", "lm/models"]
                .iter()
                .map(|d| data.join(d).join(&name))
                .find(|p| p.is_file())
            else {
                continue;
            };
            let mesh = MeshSource::Cad { path, scale: 1.0 }.load().unwrap().mesh;
            models.push((id, thin(&mesh.positions, 1500), info.clone()));
        }
    }
    let mut cases = Vec::new();
    let mut ours = Vec::new();
    for (id, points, info) in &models {
        let syms = symmetry_transformations(&info.symmetries, BOP19_MAX_SYM_DISC_STEP);
        let gt = common::random_pose(&mut rng, DVec3::ZERO, 4.0 * info.diameter);
        for est in estimates(&mut rng, &gt, info.diameter) {
            cases.push(json!({
                "obj_id": id,
                "points": points.iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>(),
                "K": camera.k_row_major(),
                "R_est": est.r_row_major(), "t_est": [est.t.x, est.t.y, est.t.z],
                "R_gt": gt.r_row_major(), "t_gt": [gt.t.x, gt.t.y, gt.t.z],
            }));
            ours.push([
                syms.len() as f64,
                mssd(&est, &gt, points, &syms),
                mspd(&est, &gt, &camera, points, &syms),
                add(&est, &gt, points),
                add_s(&est, &gt, points),
            ]);
        }
    }
    let infos: BTreeMap<u32, ModelInfo> =
        models.iter().map(|(id, _, i)| (*id, i.clone())).collect();
    let doc = json!({
        "models_info": serde_json::from_str::<serde_json::Value>(&models_info_json(&infos)).unwrap(),
        "cases": cases,
    });
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("cases.json");
    std::fs::write(&input, serde_json::to_vec(&doc).unwrap()).unwrap();
    let theirs: Vec<serde_json::Value> = run_python(&python, PYTHON, &[&toolkit, &input]);
    assert_eq!(theirs.len(), ours.len());
    let mut worst = 0f64;
    for (k, (t, o)) in theirs.iter().zip(&ours).enumerate() {
        assert_eq!(
            t["syms"].as_f64().unwrap(),
            o[0],
            "case {k}: symmetry count"
        );
        for (name, ours) in ["mssd", "mspd", "add", "adi"].iter().zip(&o[1..]) {
            let theirs = t[name].as_f64().unwrap();
            let rel = (ours - theirs).abs() / theirs.abs().max(1e-12);
            assert!(
                rel <= 1e-9,
                "case {k} {name}: {ours} vs bop_toolkit {theirs}"
            );
            worst = worst.max(rel);
        }
    }
    eprintln!(
        "{} cases over {} models: largest relative difference {worst:.1e}",
        ours.len(),
        models.len()
    );
}

const PYTHON_VSD: &str = r#"
import json, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from bop_toolkit_lib import pose_error
doc = json.load(open(sys.argv[2]))
w, h = doc["width"], doc["height"]
K = np.array(doc["K"], dtype=np.float64).reshape(3, 3)
images = np.fromfile(sys.argv[3], dtype=np.float32).reshape(-1, 3, h, w)
class Given:
    """bop_toolkit's renderer interface, answering with the given depth: the estimate, then the
    ground truth (the order pose_error.vsd renders them in)."""
    def __init__(self, est, gt): self.queue = [est, gt]
    def render_object(self, obj_id, R, t, fx, fy, cx, cy): return {"depth": self.queue.pop(0)}
taus = list(np.arange(0.05, 0.51, 0.05))
out = []
for c, im in zip(doc["cases"], images):
    test, gt, est = im[0].copy(), im[1], im[2]
    e = pose_error.vsd(np.eye(3), np.zeros((3, 1)), np.eye(3), np.zeros((3, 1)), test, K,
                       c["delta"], taus, True, c["diameter"], Given(est, gt), 1, "step")
    out.append([float(v) for v in e])
print(json.dumps(out))
"#;

/// VSD on the same depth images equals bop_toolkit's `pose_error.vsd` (`step` cost, `bop19`
/// visibility) to 1e-12: depth rasterised from built-in meshes, a scene with an occluder in front,
/// sensor noise and holes (missing depth), estimates from 0.5% to 30% of the diameter off.
#[test]
fn vsd_equals_bop_toolkit() {
    use vapo_synth::eval::vsd::{bop19_fractions, distance_image, vsd};
    use vapo_synth::render::cpu_raster::{rasterise, RasterInstance};
    let Some((toolkit, python)) = reference() else {
        return;
    };
    let camera = Camera {
        fx: 286.2,
        fy: 286.7,
        cx: 159.3,
        cy: 121.4,
        width: 320,
        height: 240,
    };
    let mut rng = common::rng(7);
    let occluder = Builtin::Brick.mesh();
    let mut cases = Vec::new();
    let mut bytes: Vec<u8> = Vec::new();
    let mut ours = Vec::new();
    for b in [Builtin::Can, Builtin::Mug, Builtin::Brick] {
        let mesh = b.mesh();
        let info = b.model_info(&mesh);
        let draw = |pose: Pose| {
            rasterise(
                &camera,
                &[RasterInstance {
                    positions: &mesh.positions,
                    triangles: &mesh.triangles,
                    pose,
                }],
            )
            .depth
        };
        for k in 0..6 {
            let gt = common::random_pose(&mut rng, DVec3::ZERO, 5.0 * info.diameter);
            let near = estimates(&mut rng, &gt, info.diameter);
            let est = near[(k * 5) % near.len()];
            // The scene: the object, a brick in front of part of it, noise and 2% holes.
            let front = Pose::new(
                common::random_rotation(&mut rng),
                gt.t * 0.8 + DVec3::new(rng.random_range(-30.0..30.0), 0.0, 0.0),
            );
            let scene = rasterise(
                &camera,
                &[
                    RasterInstance {
                        positions: &mesh.positions,
                        triangles: &mesh.triangles,
                        pose: gt,
                    },
                    RasterInstance {
                        positions: &occluder.positions,
                        triangles: &occluder.triangles,
                        pose: front,
                    },
                ],
            );
            let test: Vec<f32> = scene
                .depth
                .iter()
                .map(|&z| match () {
                    _ if rng.random::<f64>() < 0.02 => 0.0,
                    _ if z > 0.0 => z + rng.random_range(-4.0f32..4.0),
                    _ => z,
                })
                .collect();
            let (gt_depth, est_depth) = (draw(gt), draw(est));
            let delta = if k % 2 == 0 { 15.0 } else { 5.0 };
            ours.push(vsd(
                &distance_image(&test, &camera),
                &distance_image(&gt_depth, &camera),
                &distance_image(&est_depth, &camera),
                delta,
                &bop19_fractions(),
                Some(info.diameter),
            ));
            for img in [&test, &gt_depth, &est_depth] {
                bytes.extend(img.iter().flat_map(|v| v.to_le_bytes()));
            }
            cases.push(json!({"delta": delta, "diameter": info.diameter}));
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("cases.json");
    let images = dir.path().join("images.f32");
    let doc = json!({"width": camera.width, "height": camera.height,
                     "K": camera.k_row_major(), "cases": cases});
    std::fs::write(&input, serde_json::to_vec(&doc).unwrap()).unwrap();
    std::fs::write(&images, &bytes).unwrap();
    let theirs: Vec<Vec<f64>> = run_python(&python, PYTHON_VSD, &[&toolkit, &input, &images]);
    assert_eq!(theirs.len(), ours.len());
    let mut spread = std::collections::BTreeSet::new();
    for (k, (t, o)) in theirs.iter().zip(&ours).enumerate() {
        for (a, b) in t.iter().zip(o) {
            assert!(
                (a - b).abs() <= 1e-12,
                "case {k}: ours {o:?} vs bop_toolkit {t:?}"
            );
            spread.insert((b * 100.0).round() as i64);
        }
    }
    // The cases are not all 0 or all 1.
    assert!(spread.len() > 10, "VSD values too alike: {spread:?}");
}

const PYTHON_MATCH: &str = r#"
import json, sys
sys.path.insert(0, sys.argv[1])
from bop_toolkit_lib import pose_matching, score
doc = json.load(open(sys.argv[2]))
out = []
for th in doc["thresholds"]:
    matches = []
    for s in doc["scenes"]:
        scene_gt = {int(k): v for k, v in s["gt"].items()}
        scene_gt_info = {int(k): v for k, v in s["gt_info"].items()}
        valid = {int(k): v for k, v in s["valid"].items()}
        errs = [dict(e, errors={int(g): [x] for g, x in e["errors"].items()},
                     gt_visib_fracts={int(g): x for g, x in e["gt_visib_fracts"].items()})
                for e in s["errs"]]
        matches += pose_matching.match_poses_scene(s["scene_id"], scene_gt, scene_gt_info, valid,
                                                   errs, [th], -1)
    sc = score.calc_localization_scores(doc["scene_ids"], doc["obj_ids"], matches, -1, False)
    out.append({"tp": sc["tp_count"], "targets": sc["targets_count"],
                "obj": {str(k): v for k, v in sc["obj_recalls"].items()}})
print(json.dumps(out))
"#;

/// The greedy matching and the recalls equal bop_toolkit's `match_poses_scene` and
/// `calc_localization_scores` on random images: several instances per object, tied scores, errors
/// on and beside the thresholds, infinite errors, instances that are not targets.
#[test]
fn matching_and_recalls_equal_bop_toolkit() {
    use vapo_synth::eval::bop19::{recalls, EstimateErrors, ImageErrors, Instance, Metric};
    let Some((toolkit, python)) = reference() else {
        return;
    };
    let mut rng = common::rng(11);
    let thresholds = [0.05, 0.1, 0.2, 0.3];
    let mut images = Vec::new();
    let mut scenes = Vec::new();
    for scene_id in [1u32, 4] {
        let (mut gt, mut gt_info, mut valid, mut errs) = (
            serde_json::Map::new(),
            serde_json::Map::new(),
            serde_json::Map::new(),
            Vec::new(),
        );
        for im_id in 0..25u32 {
            let n = rng.random_range(1..7usize);
            let instances: Vec<Instance> = (0..n)
                .map(|_| Instance {
                    obj_id: rng.random_range(1..4),
                    visib_fract: (rng.random_range(0..10) as f64) / 10.0,
                    valid: rng.random::<f64>() < 0.8,
                    diameter: 100.0,
                })
                .collect();
            let mut estimates = Vec::new();
            for _ in 0..rng.random_range(0..8usize) {
                let obj_id = rng.random_range(1..4);
                let errors: Vec<(usize, f64)> = instances
                    .iter()
                    .enumerate()
                    .filter(|(_, i)| i.obj_id == obj_id)
                    .map(|(g, _)| {
                        let e = match rng.random_range(0..10) {
                            0 => f64::INFINITY,
                            1 => thresholds[rng.random_range(0..4)],
                            _ => rng.random_range(0.0..0.4),
                        };
                        (g, e)
                    })
                    .collect();
                let score = (rng.random_range(0..5) as f64) / 4.0;
                estimates.push(EstimateErrors {
                    obj_id,
                    score,
                    errors: BTreeMap::from([(Metric::Mssd, errors)]),
                });
            }
            gt.insert(
                im_id.to_string(),
                json!(instances
                    .iter()
                    .map(|i| json!({"obj_id": i.obj_id}))
                    .collect::<Vec<_>>()),
            );
            gt_info.insert(
                im_id.to_string(),
                json!(instances
                    .iter()
                    .map(|i| json!({"visib_fract": i.visib_fract}))
                    .collect::<Vec<_>>()),
            );
            valid.insert(
                im_id.to_string(),
                json!(instances.iter().map(|i| i.valid).collect::<Vec<_>>()),
            );
            for (est_id, e) in estimates.iter().enumerate() {
                let es = &e.errors[&Metric::Mssd];
                errs.push(json!({
                    "im_id": im_id, "obj_id": e.obj_id, "est_id": est_id, "score": e.score,
                    // JSON has no infinity: a large error stands for it on bop_toolkit's side.
                    "errors": es.iter().map(|(g, x)| (g.to_string(), json!(if x.is_finite() { *x } else { 1e30 }))).collect::<serde_json::Map<_, _>>(),
                    "gt_visib_fracts": es.iter().map(|(g, _)| (g.to_string(), json!(instances[*g].visib_fract))).collect::<serde_json::Map<_, _>>(),
                }));
            }
            images.push(ImageErrors {
                scene_id,
                im_id,
                instances,
                estimates,
            });
        }
        scenes.push(json!({"scene_id": scene_id, "gt": gt, "gt_info": gt_info, "valid": valid, "errs": errs}));
    }
    let doc = json!({"thresholds": thresholds, "scenes": scenes, "scene_ids": [1, 4], "obj_ids": [1, 2, 3]});
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("matching.json");
    std::fs::write(&input, serde_json::to_vec(&doc).unwrap()).unwrap();
    let theirs: Vec<serde_json::Value> = run_python(&python, PYTHON_MATCH, &[&toolkit, &input]);
    let all = recalls(&images, Metric::Mssd, &thresholds, &|_| true);
    let mut tps = Vec::new();
    for (k, (t, r)) in theirs.iter().zip(&all).enumerate() {
        assert_eq!(
            t["tp"].as_u64().unwrap(),
            r.true_positives,
            "threshold {}",
            thresholds[k]
        );
        assert_eq!(t["targets"].as_u64().unwrap(), r.targets);
        for obj in 1..4u32 {
            let ours = recalls(&images, Metric::Mssd, &[thresholds[k]], &|i| {
                i.obj_id == obj
            })[0];
            assert_eq!(
                t["obj"][obj.to_string()].as_f64().unwrap(),
                ours.value(),
                "object {obj}"
            );
        }
        tps.push(r.true_positives);
    }
    // The thresholds matter: more matches at each larger one.
    assert!(tps.windows(2).all(|w| w[0] < w[1]), "{tps:?}");
}

const PYTHON_AP: &str = r#"
import json, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from bop_toolkit_lib import score
out = []
for items in json.load(open(sys.argv[2])):
    ranked = sorted(items, key=lambda x: x[0], reverse=True)
    tp = np.cumsum([1 if p else 0 for _, p in ranked]).astype(np.float64)
    fp = np.cumsum([0 if p else 1 for _, p in ranked]).astype(np.float64)
    npos = sum(1 for _, p in items if p)
    out.append(float(score.calc_ap(tp / npos, tp / (tp + fp))))
print(json.dumps(out))
"#;

/// The keypoint visibility AP equals bop_toolkit's `score.calc_ap` (VOC's rule at COCO's 101 recall
/// points) on the same rankings: random scores, ties, rankings from perfect to reversed.
#[test]
fn visibility_ap_equals_bop_toolkit() {
    use vapo_synth::eval::keypoint_metrics::visibility_scores;
    let Some((toolkit, python)) = reference() else {
        return;
    };
    let mut rng = common::rng(5);
    let mut cases: Vec<Vec<(f64, bool)>> = Vec::new();
    for k in 0..40 {
        let n = rng.random_range(2..300);
        let quality = k as f64 / 40.0;
        let items: Vec<(f64, bool)> = (0..n)
            .map(|_| {
                let positive = rng.random::<f64>() < 0.6;
                let signal = if positive { quality } else { -quality };
                // Scores on a coarse grid, so that ties occur.
                let s: f64 = (rng.random::<f64>() + signal).clamp(0.0, 1.0);
                ((s * 20.0).round() / 20.0, positive)
            })
            .collect();
        if items.iter().any(|x| x.1) {
            cases.push(items);
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("ap.json");
    std::fs::write(&input, serde_json::to_vec(&cases).unwrap()).unwrap();
    let theirs: Vec<f64> = run_python(&python, PYTHON_AP, &[&toolkit, &input]);
    let mut spread = Vec::new();
    for (k, (t, items)) in theirs.iter().zip(&cases).enumerate() {
        let ours = visibility_scores(items).ap;
        assert!(
            (ours - t).abs() < 1e-12,
            "case {k}: {ours} vs bop_toolkit {t}"
        );
        spread.push(ours);
    }
    spread.sort_by(f64::total_cmp);
    assert!(
        spread[0] < 0.7 && spread[spread.len() - 1] > 0.99,
        "{spread:?}"
    );
}

/// The average recalls sum as `np.mean` does: `numpy_sum` equals numpy's own sum bit for bit on
/// random arrays of 1 to 400 values (every branch of the pairwise rule).
#[test]
fn recall_means_sum_as_numpy() {
    use vapo_synth::eval::bop19::numpy_sum;
    let Some((_, python)) = reference() else {
        return;
    };
    let mut rng = common::rng(2);
    let arrays: Vec<Vec<f64>> = (0..60)
        .map(|k| {
            let n = 1 + (k * k * 7) % 400;
            (0..n).map(|_| rng.random::<f64>()).collect()
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("arrays.json");
    std::fs::write(&input, serde_json::to_vec(&arrays).unwrap()).unwrap();
    let theirs: Vec<f64> = run_python(&python, "import json, sys, numpy as np; print(json.dumps([float(np.mean(a)) for a in json.load(open(sys.argv[1]))]))", &[&input]);
    for (a, t) in arrays.iter().zip(theirs) {
        assert_eq!(numpy_sum(a) / a.len() as f64, t, "{} values", a.len());
    }
}
