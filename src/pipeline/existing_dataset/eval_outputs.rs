//! The files of `eval`: `eval.json` (the scores, every key in docs/eval.md), `eval.md` (the same as
//! tables) and two charts, each as SVG and PNG: `recall_vs_threshold` (the recall of VSD, MSSD and
//! MSPD at each of their ten thresholds) and `recall_vs_visibility` (AR and the ADD(-S) recall per
//! `visib_fract` band). Each file is written under a temporary name and renamed when complete.

use crate::eval::bop19::{Scores, Thresholds};
use crate::eval::keypoint_metrics::KeypointScores;
use crate::pipeline::existing_dataset::error::{err, DatasetError};
use crate::pipeline::existing_dataset::evaluate::{EvalReport, PoseReport};
use crate::pipeline::existing_dataset::evaluate_keypoints::KeypointReport;
use crate::report::chart::{BarChart, BarGroup};
use serde_json::{json, Value};
use std::path::Path;

/// The `bop19` and `add` objects and the curves of one set of targets.
fn scores_json(s: &Scores) -> Value {
    json!({
        "targets": s.targets,
        "bop19": {"ar": s.ar, "ar_vsd": s.ar_vsd, "ar_mssd": s.ar_mssd, "ar_mspd": s.ar_mspd},
        "add": {
            "recall_add_s_or_add_0.1d": s.recall_add_s_or_add_01d,
            "auc_add_s": s.auc_add_s,
            "auc_add_s_or_add": s.auc_add_s_or_add,
        },
        "recall_vsd": s.recall_vsd,
        "recall_mssd": s.recall_mssd,
        "recall_mspd": s.recall_mspd,
    })
}

/// `eval.json`: the pose scores at the top level (with `--results`), the keypoint scores under
/// `keypoints` (with `--keypoints`).
pub fn eval_json(r: &EvalReport) -> Value {
    let mut v = match &r.pose {
        Some(p) => pose_json(p),
        None => json!({}),
    };
    v["dataset"] = json!(r.dataset);
    v["split"] = json!(r.split);
    v["seconds"] = json!(r.seconds);
    if let Some(k) = &r.keypoints {
        v["keypoints"] = keypoint_json(k);
    }
    v
}

fn keypoint_scores_json(s: &KeypointScores) -> Value {
    json!({
        "instances": s.instances,
        "visible_keypoints": s.visible_keypoints,
        "error_px_mean": s.error_px_mean,
        "error_px_median": s.error_px_median,
        "visibility": s.visibility.iter().map(|(k, v)| (k.clone(), json!(v))).collect::<serde_json::Map<_, _>>(),
        "top_k_error_px": s.top_k_error_px.iter().map(|(k, v)| (k.clone(), json!(v))).collect::<serde_json::Map<_, _>>(),
    })
}

fn keypoint_json(k: &KeypointReport) -> Value {
    let mut v = keypoint_scores_json(&k.overall);
    v["predictions"] = json!(k.predictions);
    v["images"] = json!(k.images);
    v["instances_missing"] = json!(k.instances_missing);
    v["per_visibility"] = json!(k
        .per_visibility
        .iter()
        .map(|((lo, hi), s)| {
            let mut b = keypoint_scores_json(s);
            b["visib_fract"] = json!([lo, hi]);
            b
        })
        .collect::<Vec<_>>());
    v
}

fn pose_json(r: &PoseReport) -> Value {
    let th = Thresholds::bop19();
    let o = scores_json(&r.overall);
    json!({
        "bop19": o["bop19"],
        "add": o["add"],
        "targets": r.targets,
        "recall_vsd": o["recall_vsd"],
        "recall_mssd": o["recall_mssd"],
        "recall_mspd": o["recall_mspd"],
        "per_object": r.per_object.iter().map(|(k, s)| (k.to_string(), scores_json(s))).collect::<serde_json::Map<_, _>>(),
        "per_visibility": r.per_visibility.iter().map(|((lo, hi), s)| {
            let mut v = scores_json(s);
            v["visib_fract"] = json!([lo, hi]);
            v
        }).collect::<Vec<_>>(),
        "thresholds": {
            "vsd_tau": th.vsd_taus,
            "vsd_mssd_correct": th.fractions,
            "mspd_px_at_640": th.mspd_px,
            "add_s_or_add": 0.1,
            "auc_max_mm": crate::eval::bop19::AUC_MAX_MM,
        },
        "vsd_delta_mm": r.vsd_delta_mm,
        "results": r.results,
        "models": r.models,
        "targets_from": r.targets_from,
        "images": r.images,
        "estimates": r.estimates,
        "estimates_ignored": r.estimates_ignored,
        "adapter": r.adapter.as_ref().map(|a| a.to_string()),
        "render_seconds": r.render_seconds,
        "pose_seconds": r.seconds,
    })
}

fn pct(v: f64) -> String {
    format!("{:.1}", 100.0 * v)
}

fn row(name: &str, s: &Scores) -> String {
    format!(
        "| {name} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
        s.targets,
        pct(s.ar),
        pct(s.ar_vsd),
        pct(s.ar_mssd),
        pct(s.ar_mspd),
        pct(s.recall_add_s_or_add_01d),
        pct(s.auc_add_s),
        pct(s.auc_add_s_or_add)
    )
}

/// `eval.md`: the scores in percent, overall, per object and per band.
pub fn eval_md(e: &EvalReport) -> String {
    let mut s = format!("# Evaluation of split `{}` of `{}`\n\n", e.split, e.dataset);
    if let Some(p) = &e.pose {
        s.push_str(&pose_md(p));
    }
    if let Some(k) = &e.keypoints {
        s.push_str(&keypoint_md(k));
    }
    s
}

/// A pixel error with two decimals, "–" for none.
fn px(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else {
        "–".into()
    }
}

fn keypoint_row(name: &str, k: &KeypointScores) -> String {
    let mut r = format!(
        "| {name} | {} | {} | {} | {} |",
        k.instances,
        k.visible_keypoints,
        px(k.error_px_mean),
        px(k.error_px_median)
    );
    for (_, v) in &k.visibility {
        r.push_str(&format!(
            " {} / {} / {} |",
            pct(v.precision_at_0_5),
            pct(v.recall_at_0_5),
            pct(v.ap)
        ));
    }
    for (_, t) in &k.top_k_error_px {
        r.push_str(&format!(" {} |", px(*t)));
    }
    r + "\n"
}

fn keypoint_md(k: &KeypointReport) -> String {
    let mut s = format!(
        "## Keypoints\n\nPredictions `{}`: {} images, {} labelled instances without a prediction. Errors in px; visibility as precision / recall / AP (%) at score 0.5.\n\n| | instances | visible keypoints | error mean | error median | `v` | `v_ex` | `v_in` | top N_vis/2 | top N' | top 128 |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
        k.predictions, k.images, k.instances_missing
    );
    s.push_str(&keypoint_row("all", &k.overall));
    for ((lo, hi), b) in &k.per_visibility {
        s.push_str(&keypoint_row(
            &format!(
                "visib_fract [{lo}, {hi}{}",
                if *hi >= 1.0 { "]" } else { ")" }
            ),
            b,
        ));
    }
    s + "\n"
}

fn pose_md(r: &PoseReport) -> String {
    let head = "| | targets | AR | AR_VSD | AR_MSSD | AR_MSPD | ADD(-S) 0.1d | AUC ADD-S | AUC ADD(-S) |\n|---|---|---|---|---|---|---|---|---|\n";
    let mut s = format!(
        "## Poses\n\nResults `{}`, models from `{}/`, targets: {}. {} images, {} estimates ({} not taken). VSD δ = {} mm. Scores in percent.\n\n### Overall\n\n{head}",
        r.results, r.models, r.targets_from, r.images, r.estimates, r.estimates_ignored, r.vsd_delta_mm
    );
    s.push_str(&row("all", &r.overall));
    s.push_str(&format!("\n### Per object\n\n{head}"));
    for (k, sc) in &r.per_object {
        s.push_str(&row(&format!("obj {k}"), sc));
    }
    s.push_str(&format!("\n### Per visibility (`visib_fract`)\n\n{head}"));
    for ((lo, hi), sc) in &r.per_visibility {
        s.push_str(&row(
            &format!("[{lo}, {hi}{}", if *hi >= 1.0 { "]" } else { ")" }),
            sc,
        ));
    }
    s
}

fn percent(v: &[f64]) -> Vec<Option<f64>> {
    v.iter().map(|x| Some(100.0 * x)).collect()
}

/// Recall (%) of VSD, MSSD and MSPD at their k-th thresholds.
pub fn threshold_chart(r: &PoseReport) -> BarChart {
    let th = Thresholds::bop19();
    let o = &r.overall;
    BarChart {
        title: "Recall per threshold (VSD and MSSD at 0.05-0.5 d, MSPD at 5-50 px)".into(),
        series: vec![
            ("VSD".into(), [66, 133, 244]),
            ("MSSD".into(), [219, 68, 55]),
            ("MSPD".into(), [15, 157, 88]),
        ],
        groups: (0..th.fractions.len())
            .map(|k| BarGroup {
                label: format!("{:.2}/{}", th.fractions[k], th.mspd_px[k]),
                values: percent(&[o.recall_vsd[k], o.recall_mssd[k], o.recall_mspd[k]]),
            })
            .collect(),
    }
}

/// AR and the ADD(-S) recall (%) per `visib_fract` band (bands without targets left empty).
pub fn visibility_chart(r: &PoseReport) -> BarChart {
    BarChart {
        title: "Recall per visib_fract band".into(),
        series: vec![
            ("AR".into(), [66, 133, 244]),
            ("AR_VSD".into(), [251, 188, 5]),
            ("ADD(-S) 0.1d".into(), [219, 68, 55]),
        ],
        groups: r
            .per_visibility
            .iter()
            .map(|((lo, hi), s)| BarGroup {
                label: format!("{lo}-{hi}"),
                values: if s.targets == 0 {
                    vec![None; 3]
                } else {
                    percent(&[s.ar, s.ar_vsd, s.recall_add_s_or_add_01d])
                },
            })
            .collect(),
    }
}

/// Writes every file of the report into `out` (created if missing).
pub fn write_eval_outputs(r: &EvalReport, out: &Path) -> Result<(), DatasetError> {
    std::fs::create_dir_all(out).map_err(|e| err(out, format!("cannot create: {e}")))?;
    let json = serde_json::to_string_pretty(&eval_json(r)).expect("plain data serialises") + "\n";
    let charts = match &r.pose {
        Some(p) => vec![
            ("recall_vs_threshold", threshold_chart(p)),
            ("recall_vs_visibility", visibility_chart(p)),
        ],
        None => vec![],
    };
    let mut files: Vec<(String, Vec<u8>)> = vec![
        ("eval.json".into(), json.into_bytes()),
        ("eval.md".into(), eval_md(r).into_bytes()),
    ];
    for (name, c) in &charts {
        files.push((format!("{name}.svg"), c.to_svg().into_bytes()));
        files.push((format!("{name}.png"), c.to_png()));
    }
    for (name, bytes) in files {
        let p = out.join(&name);
        crate::util::atomic::write_atomic(&p, &bytes)
            .map_err(|e| err(&p, format!("cannot write: {e}")))?;
    }
    Ok(())
}
