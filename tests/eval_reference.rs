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
    let out = Command::new(&python)
        .arg("-c")
        .arg(PYTHON)
        .arg(&toolkit)
        .arg(&input)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let theirs: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap();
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
