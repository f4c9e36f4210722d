//! `eval` through the real binary on a split that `render` wrote: ground truth scores 1 everywhere,
//! ground truth shifted by 0.05 d is correct for ADD at 0.1 d and shifted by 0.15 d is not, the
//! recalls fall with the shift in between; bad results files are refused naming the line; a
//! webdataset output is refused. And the depth VSD renders with (the geometry pass) against the CPU
//! rasteriser, pixel by pixel.

mod common;

use common::bin;
use std::path::Path;
use std::process::Command;

/// Asymmetric objects only, so ADD(-S) is ADD for every instance and a shift of `s` is an ADD of `s`.
const SPEC: &str = r#"{
  "objects": [{"builtin": "mug"}, {"builtin": "rock"}],
  "counts": {"images": 8, "views_per_scene": 2, "objects_per_scene": [2, 3]},
  "camera": {"fx": 300, "fy": 300, "cx": 160.5, "cy": 120.5, "width": 320, "height": 240},
  "scene": {"camera_distance": [350, 500]},
  "keypoints": {"n": 32, "k": 8},
  "seed": 5
}"#;

/// A results file of every ground-truth pose of `split`, each shifted by `frac` of its object's
/// diameter in a direction drawn from `seed`, with scores that differ.
fn shifted_results(ds: &Path, frac: f64, seed: u64) -> String {
    use rand::Rng;
    let mut rng = common::rng(seed);
    let info: serde_json::Value =
        serde_json::from_slice(&std::fs::read(ds.join("models/models_info.json")).unwrap())
            .unwrap();
    let mut out = String::from("scene_id,im_id,obj_id,score,R,t,time\n");
    let mut scenes: Vec<_> = std::fs::read_dir(ds.join("train_pbr"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    scenes.sort();
    for dir in scenes {
        let scene: u32 = dir.file_name().unwrap().to_str().unwrap().parse().unwrap();
        let gt: serde_json::Map<String, serde_json::Value> =
            serde_json::from_slice(&std::fs::read(dir.join("scene_gt.json")).unwrap()).unwrap();
        for (im, insts) in gt {
            for g in insts.as_array().unwrap() {
                let obj = g["obj_id"].as_u64().unwrap();
                let d = info[obj.to_string()]["diameter"].as_f64().unwrap() * frac;
                let dir = common::random_rotation(&mut rng) * glam::DVec3::X;
                let r: Vec<String> = g["cam_R_m2c"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap().to_string())
                    .collect();
                let t: Vec<String> = g["cam_t_m2c"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .enumerate()
                    .map(|(k, v)| (v.as_f64().unwrap() + d * dir[k]).to_string())
                    .collect();
                let score: f64 = rng.random_range(0.1..1.0);
                out.push_str(&format!(
                    "{scene},{im},{obj},{score},{},{},0.25\n",
                    r.join(" "),
                    t.join(" ")
                ));
            }
        }
    }
    out
}

/// Renders [`SPEC`] into `tmp/ds` with the real binary; returns the dataset folder.
fn render_split(tmp: &Path) -> std::path::PathBuf {
    let spec = tmp.join("spec.json");
    std::fs::write(&spec, SPEC).unwrap();
    let ds = tmp.join("ds");
    let o = Command::new(bin())
        .arg("render")
        .arg(&spec)
        .arg("--out")
        .arg(&ds)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    ds
}

fn eval(ds: &Path, results: &Path, out: &Path) -> std::process::Output {
    Command::new(bin())
        .args(["eval", "--dataset"])
        .arg(ds)
        .args(["--split", "train_pbr", "--results"])
        .arg(results)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn scores(ds: &Path, tmp: &Path, frac: f64) -> serde_json::Value {
    let name = format!("r{frac}");
    let csv = tmp.join(format!("{name}.csv"));
    std::fs::write(&csv, shifted_results(ds, frac, 3)).unwrap();
    let out = tmp.join(&name);
    let o = eval(ds, &csv, &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "eval.md",
        "recall_vs_threshold.svg",
        "recall_vs_threshold.png",
        "recall_vs_visibility.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    serde_json::from_slice(&std::fs::read(out.join("eval.json")).unwrap()).unwrap()
}

#[test]
fn shifted_ground_truth_scores_as_its_shift() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = render_split(tmp.path());

    let exact = scores(&ds, tmp.path(), 0.0);
    let n = exact["targets"].as_u64().unwrap();
    assert!(n >= 16, "{exact}");
    for k in ["ar", "ar_vsd", "ar_mssd", "ar_mspd"] {
        assert_eq!(exact["bop19"][k], 1.0, "{k}: {exact}");
    }
    assert_eq!(exact["add"]["recall_add_s_or_add_0.1d"], 1.0);
    // The AUCs integrate errors of 1e-13 mm (rounding): 1 to 1e-12.
    for k in ["auc_add_s", "auc_add_s_or_add"] {
        assert!(
            (exact["add"][k].as_f64().unwrap() - 1.0).abs() < 1e-12,
            "{k}"
        );
    }
    let near = scores(&ds, tmp.path(), 0.05);
    assert_eq!(near["add"]["recall_add_s_or_add_0.1d"], 1.0, "{near}");
    // MSSD of a shift is the shift: correct at every θ from 0.1 (at 0.05 the strict threshold meets
    // the shift itself, so rounding decides).
    let mssd = near["recall_mssd"].as_array().unwrap();
    assert!(mssd[1..].iter().all(|r| r == 1.0), "{mssd:?}");
    let far = scores(&ds, tmp.path(), 0.15);
    assert_eq!(far["add"]["recall_add_s_or_add_0.1d"], 0.0, "{far}");
    // Between the two, AR falls with the shift; the curve is drawn into the test's target folder
    // (`target/tmp/eval_shift_curve.{svg,png}`).
    let mut last = 1.0 + 1e-9;
    let mut curve = Vec::new();
    for k in 5..=15 {
        let frac = k as f64 / 100.0;
        let s = scores(&ds, tmp.path(), frac);
        let ar = s["bop19"]["ar"].as_f64().unwrap();
        assert!(ar < last, "AR {ar} at {frac} after {last}");
        last = ar;
        curve.push((
            frac,
            ar,
            s["add"]["recall_add_s_or_add_0.1d"].as_f64().unwrap(),
        ));
    }
    eprintln!("shift / d, AR, ADD 0.1d: {curve:?}");
    let chart = vapo_synth::report::chart::BarChart {
        title: "eval of ground truth shifted by a fraction of the diameter".into(),
        series: vec![
            ("AR".into(), [66, 133, 244]),
            ("ADD 0.1d".into(), [219, 68, 55]),
        ],
        groups: curve
            .iter()
            .map(|&(f, ar, add)| vapo_synth::report::chart::BarGroup {
                label: format!("{f:.2}"),
                values: vec![Some(100.0 * ar), Some(100.0 * add)],
            })
            .collect(),
    };
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"));
    std::fs::write(dir.join("eval_shift_curve.svg"), chart.to_svg()).unwrap();
    std::fs::write(dir.join("eval_shift_curve.png"), chart.to_png()).unwrap();
    // Per object and per band: the keys the docs give, values in [0, 1].
    for (_, o) in near["per_object"].as_object().unwrap() {
        assert!((0.0..=1.0).contains(&o["bop19"]["ar"].as_f64().unwrap()));
    }
    let bands = near["per_visibility"].as_array().unwrap();
    assert_eq!(bands.len(), 6);
    let counted: u64 = bands.iter().map(|b| b["targets"].as_u64().unwrap()).sum();
    assert_eq!(counted, n, "every target in one band");

    // Bad results: named by line, nothing written.
    let good = shifted_results(&ds, 0.0, 3);
    let mut lines: Vec<String> = good.lines().map(String::from).collect();
    let field = |line: &str, k: usize, v: &str| {
        let mut f: Vec<&str> = line.split(',').collect();
        f[k] = v;
        f.join(",")
    };
    let cases = [
        (field(&lines[2], 2, "999"), "obj_id 999 is not in"),
        (field(&lines[2], 0, "77"), "scene 77 image"),
        (field(&lines[2], 6, "0.5"), "differs from 0.25"),
    ];
    let first = lines[2].clone();
    for (bad, says) in cases {
        lines[2] = bad;
        let csv = tmp.path().join("bad.csv");
        std::fs::write(&csv, lines.join("\n")).unwrap();
        let out = tmp.path().join("bad_out");
        let o = eval(&ds, &csv, &out);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success());
        assert!(err.contains("line 3") && err.contains(says), "{err}");
        assert!(!out.exists(), "nothing written for a refused file");
        lines[2] = first.clone();
    }
}

#[test]
fn a_webdataset_output_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("shard-000000.tar"), b"").unwrap();
    let csv = tmp.path().join("r.csv");
    std::fs::write(&csv, "").unwrap();
    let o = eval(tmp.path(), &csv, &tmp.path().join("out"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("webdataset output"), "{err}");
}

/// Keypoint predictions made from the labels: positions shifted by (3, 4) px are 5 px off, the
/// labels' own `v` as the score ranks perfectly against `v`; a prediction row for an instance
/// without labels is refused naming the file; an image left out counts its instances as missing.
#[test]
fn keypoint_predictions_score_against_the_labels() {
    use vapo_synth::util::npz::{read_npz, write_npz, Array};
    let tmp = tempfile::tempdir().unwrap();
    let ds = render_split(tmp.path());
    let preds = tmp.path().join("preds");
    let (mut instances, mut skipped) = (0usize, 0usize);
    let mut first: Option<std::path::PathBuf> = None;
    for scene in std::fs::read_dir(ds.join("train_pbr")).unwrap().flatten() {
        let name = scene.file_name();
        std::fs::create_dir_all(preds.join(&name)).unwrap();
        for kp in std::fs::read_dir(scene.path().join("kp"))
            .unwrap()
            .flatten()
        {
            let labels = read_npz(&std::fs::read(kp.path()).unwrap()).unwrap();
            let gt = labels["gt_ids"].clone();
            if instances > 0 && skipped == 0 {
                // Leave one image out: its instances are missing.
                skipped = gt.shape[0];
                continue;
            }
            let uv: Vec<f32> = labels["uv"]
                .to_f32()
                .unwrap()
                .iter()
                .enumerate()
                .map(|(i, &x)| {
                    if x.is_finite() {
                        x + if i % 2 == 0 { 3.0 } else { 4.0 }
                    } else {
                        0.0
                    }
                })
                .collect();
            let score: Vec<f32> = labels["v"]
                .to_u8()
                .unwrap()
                .iter()
                .map(|&x| x as f32)
                .collect();
            let uv = Array::from_f32(&labels["uv"].shape, &uv);
            let score = Array::from_f32(&labels["v"].shape, &score);
            let path = preds.join(&name).join(kp.file_name());
            std::fs::write(
                &path,
                write_npz(&[("gt_ids", &gt), ("uv", &uv), ("vis_score", &score)]),
            )
            .unwrap();
            instances += gt.shape[0];
            first.get_or_insert(path);
        }
    }
    let out = tmp.path().join("out");
    let run = |out: &Path| {
        Command::new(bin())
            .args(["eval", "--dataset"])
            .arg(&ds)
            .args(["--split", "train_pbr", "--keypoints"])
            .arg(&preds)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap()
    };
    let o = run(&out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("eval.json")).unwrap()).unwrap();
    let k = &j["keypoints"];
    assert_eq!(k["instances"].as_u64().unwrap() as usize, instances, "{k}");
    assert_eq!(k["instances_missing"].as_u64().unwrap() as usize, skipped);
    assert!(
        (k["error_px_mean"].as_f64().unwrap() - 5.0).abs() < 1e-4,
        "{k}"
    );
    assert!((k["top_k_error_px"]["n_selected"].as_f64().unwrap() - 5.0).abs() < 1e-4);
    assert_eq!(k["visibility"]["v"]["ap"], 1.0);
    assert_eq!(k["visibility"]["v"]["recall_at_0_5"], 1.0);
    assert!(
        j.get("bop19").is_none(),
        "no pose metrics without --results"
    );
    // A prediction row for an instance the labels do not have.
    let path = first.unwrap();
    let mut p = read_npz(&std::fs::read(&path).unwrap()).unwrap();
    let mut ids = p["gt_ids"].to_i32().unwrap();
    ids[0] = 99;
    p.insert("gt_ids".into(), Array::from_i32(&[ids.len()], &ids));
    std::fs::write(
        &path,
        write_npz(&[
            ("gt_ids", &p["gt_ids"]),
            ("uv", &p["uv"]),
            ("vis_score", &p["vis_score"]),
        ]),
    )
    .unwrap();
    let o = run(&tmp.path().join("bad"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success()
            && err.contains("gt_id 99 has no labels")
            && err.contains(path.to_str().unwrap()),
        "{err}"
    );
}
