//! `eval`: scores a BOP19 results file against a BOP-layout dataset (BOP19's VSD, MSSD, MSPD and AR
//! as bop_toolkit computes them, ADD(-S) and its AUC) and writes `eval.json`, `eval.md` and charts.
//! The command parses its flags and prints the headline; the workflow is
//! [`crate::pipeline::existing_dataset::evaluate`].

use crate::commands::error::CommandError;
use crate::pipeline::existing_dataset::eval_outputs::write_eval_outputs;
use crate::pipeline::existing_dataset::evaluate::{evaluate, EvalOptions};
use std::path::PathBuf;

/// The arguments of `eval`.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// Dataset root (camera.json, models_eval/ or models/, the split folder).
    #[arg(long)]
    dataset: PathBuf,
    /// Split folder, e.g. test or train_pbr.
    #[arg(long)]
    split: String,
    /// BOP19 results file (scene_id,im_id,obj_id,score,R,t,time): the pose metrics.
    #[arg(long)]
    results: Option<PathBuf>,
    /// Folder of keypoint predictions {scene:06d}/{im:06d}.npz (gt_ids, uv, vis_score): the
    /// keypoint metrics against the split's kp/ labels.
    #[arg(long)]
    keypoints: Option<PathBuf>,
    /// Output folder for eval.json, eval.md and the charts.
    #[arg(long)]
    out: PathBuf,
    /// Targets file in test_targets_bop19.json's format (default: the dataset's, for a test split;
    /// else every instance with visib_fract >= 0.1).
    #[arg(long)]
    targets: Option<PathBuf>,
    /// Comma-separated object ids scored with ADD-S in ADD(-S) (default: objects with symmetries in
    /// models_info.json; PoseCNN's YCB-V list is 13,16,19,20,21).
    #[arg(long, value_delimiter = ',')]
    symmetric_ids: Option<Vec<u32>>,
    /// VSD's visibility tolerance δ in mm (default as BOP19: 5 when the dataset folder is named
    /// itodd, else 15).
    #[arg(long)]
    vsd_delta: Option<f64>,
}

/// Runs `eval` and prints the headline scores.
pub fn run(a: EvalArgs) -> crate::commands::error::Result<()> {
    let name = a
        .dataset
        .components()
        .next_back()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .unwrap_or_default();
    let vsd_delta = a
        .vsd_delta
        .unwrap_or_else(|| crate::eval::vsd::bop19_delta_mm(&name));
    if !(vsd_delta.is_finite() && vsd_delta > 0.0) {
        return Err(CommandError::argument(
            "--vsd-delta",
            format!("must be a positive number of mm, got {vsd_delta}"),
        ));
    }
    if a.results.is_none() && a.keypoints.is_none() {
        return Err(CommandError::argument(
            "--results",
            "or --keypoints is needed: a BOP19 results file, a folder of keypoint predictions, or both",
        ));
    }
    let opts = EvalOptions {
        root: a.dataset,
        split: a.split,
        results: a.results,
        keypoints: a.keypoints,
        targets: a.targets,
        symmetric_ids: a.symmetric_ids.map(|v| v.into_iter().collect()),
        vsd_delta_mm: vsd_delta,
    };
    let r = evaluate(&opts)?;
    write_eval_outputs(&r, &a.out)?;
    if let Some(p) = &r.pose {
        let o = &p.overall;
        eprintln!(
            "poses: {} targets in {} images: AR {:.4} (VSD {:.4}, MSSD {:.4}, MSPD {:.4}); ADD(-S) 0.1d {:.4}, AUC ADD-S {:.4}, AUC ADD(-S) {:.4} ({:.2} s rendering)",
            p.targets, p.images, o.ar, o.ar_vsd, o.ar_mssd, o.ar_mspd, o.recall_add_s_or_add_01d,
            o.auc_add_s, o.auc_add_s_or_add, p.render_seconds
        );
    }
    if let Some(k) = &r.keypoints {
        let o = &k.overall;
        eprintln!(
            "keypoints: {} instances in {} images ({} without a prediction): error {:.2} px mean, {:.2} median; visibility AP {:.4} (v)",
            o.instances, k.images, k.instances_missing, o.error_px_mean, o.error_px_median, o.visibility[0].1.ap
        );
    }
    eprintln!("{:.2} s -> {}", r.seconds, a.out.display());
    Ok(())
}
