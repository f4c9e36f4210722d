//! The keypoint part of `eval` (`--keypoints DIR`): predictions `DIR/{scene:06d}/{im:06d}.npz` with
//! `gt_ids` (int, instances), `uv` (float, instances × N × 2, px) and `vis_score` (float, instances × N),
//! scored against the split's labels `kp/{im:06d}.npz` with [`crate::eval::keypoint_metrics`], overall
//! and per `visib_fract` band. A labelled instance without a prediction is counted as missing; a
//! prediction file, row or value the labels cannot score is an error naming the file.

use crate::dataset::bop::{list_scenes, read_scene_visib_fract, split_folder};
use crate::eval::keypoint_metrics::{KeypointAccumulator, KeypointCase, KeypointScores};
use crate::pipeline::existing_dataset::error::{err, DatasetError};
use crate::pipeline::existing_dataset::evaluate::VISIBILITY_BANDS;
use crate::util::npz::{read_npz, Array, Dtype};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The keypoint scores of `eval`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct KeypointReport {
    pub predictions: String,
    pub images: usize,
    /// Labelled instances of the predicted images with no prediction row.
    pub instances_missing: u64,
    pub overall: KeypointScores,
    pub per_visibility: Vec<((f64, f64), KeypointScores)>,
}

fn read(path: &Path) -> Result<BTreeMap<String, Array>, DatasetError> {
    let bytes = crate::util::bounded_file::read_regular(path)
        .map_err(|e| err(path, format!("cannot read: {e}")))?;
    read_npz(&bytes).map_err(|e| err(path, e))
}

/// `key` of `npz` as f64 with the shape `shape`.
fn floats(
    npz: &BTreeMap<String, Array>,
    key: &str,
    shape: &[usize],
    path: &Path,
) -> Result<Vec<f64>, DatasetError> {
    let a = npz
        .get(key)
        .ok_or_else(|| err(path, format!("has no `{key}`")))?;
    if a.shape != shape {
        return Err(err(
            path,
            format!("`{key}` has shape {:?}, expected {shape:?}", a.shape),
        ));
    }
    let v: Vec<f64> = match a.dtype {
        Dtype::F32 => a
            .to_f32()
            .expect("f32")
            .into_iter()
            .map(f64::from)
            .collect(),
        Dtype::F64 => a.to_f64().expect("f64"),
        d => {
            return Err(err(
                path,
                format!("`{key}` is {d:?}, expected float32 or float64"),
            ))
        }
    };
    if v.iter().any(|x| !x.is_finite()) {
        return Err(err(path, format!("`{key}` has NaN or infinite values")));
    }
    Ok(v)
}

fn ints(npz: &BTreeMap<String, Array>, key: &str, path: &Path) -> Result<Vec<i64>, DatasetError> {
    let a = npz
        .get(key)
        .ok_or_else(|| err(path, format!("has no `{key}`")))?;
    match a.dtype {
        Dtype::I32 => Ok(a
            .to_i32()
            .expect("i32")
            .into_iter()
            .map(i64::from)
            .collect()),
        Dtype::I64 => Ok(a.to_i64().expect("i64")),
        d => Err(err(
            path,
            format!("`{key}` is {d:?}, expected int32 or int64"),
        )),
    }
}

/// One labelled image's arrays.
struct Labels {
    n: usize,
    gt_ids: Vec<i64>,
    uv: Vec<f32>,
    v: Vec<u8>,
    v_ex: Vec<u8>,
    v_in: Vec<u8>,
    importance: Vec<f32>,
    selected: usize,
}

fn read_labels(path: &Path) -> Result<Labels, DatasetError> {
    let npz = read(path)?;
    let get = |k: &str| npz.get(k).ok_or_else(|| err(path, format!("has no `{k}`")));
    let v = get("v")?;
    let (m, n) = match v.shape[..] {
        [m, n] => (m, n),
        _ => return Err(err(path, "`v` is not (instances, N)")),
    };
    let u8s = |k: &str| get(k)?.to_u8().map_err(|e| err(path, e));
    Ok(Labels {
        n,
        gt_ids: ints(&npz, "gt_ids", path)?,
        uv: get("uv")?.to_f32().map_err(|e| err(path, e))?,
        v: u8s("v")?,
        v_ex: u8s("v_ex")?,
        v_in: u8s("v_in")?,
        importance: get("importance")?.to_f32().map_err(|e| err(path, e))?,
        selected: get("selected")?.shape.get(1).copied().unwrap_or(n / 2),
    })
    .and_then(|l: Labels| {
        let ok = l.gt_ids.len() == m
            && l.uv.len() == m * n * 2
            && l.v_ex.len() == m * n
            && l.v_in.len() == m * n
            && l.importance.len() == m * n;
        if ok {
            Ok(l)
        } else {
            Err(err(path, "arrays of differing instance or keypoint counts"))
        }
    })
}

/// The image ids of the `{im:06d}.npz` files in `dir` (none when `dir` does not exist).
fn npz_ids(dir: &Path) -> Result<BTreeSet<u32>, DatasetError> {
    if !dir.is_dir() {
        return Ok(BTreeSet::new());
    }
    let mut ids = BTreeSet::new();
    for entry in std::fs::read_dir(dir).map_err(|e| err(dir, e))?.flatten() {
        let p = entry.path();
        if p.extension().is_some_and(|e| e == "npz") {
            if let Some(id) = p
                .file_stem()
                .and_then(|s| s.to_str())
                .and_then(|s| s.parse().ok())
            {
                ids.insert(id);
            }
        }
    }
    Ok(ids)
}

/// Scores the predictions in `dir` against the labels of `split`; every labelled instance without
/// a prediction (no file for its image, or no row for it) counts as missing.
pub fn evaluate_keypoints(
    root: &Path,
    split: &str,
    dir: &Path,
) -> Result<KeypointReport, DatasetError> {
    if !dir.is_dir() {
        return Err(err(
            dir,
            "is not a folder (expected {scene:06d}/{im:06d}.npz predictions)",
        ));
    }
    let split_dir = split_folder(root, split)?;
    let mut overall = KeypointAccumulator::default();
    let mut bands = vec![KeypointAccumulator::default(); VISIBILITY_BANDS.len()];
    let (mut images, mut missing) = (0usize, 0u64);
    for (scene_id, scene_dir) in list_scenes(&split_dir)? {
        let pred_dir = dir.join(format!("{scene_id:06}"));
        let predicted = npz_ids(&pred_dir)?;
        let kp_dir = scene_dir.join("kp");
        let labelled = npz_ids(&kp_dir)?;
        if let Some(im) = predicted.iter().find(|im| !labelled.contains(im)) {
            let label_path = kp_dir.join(format!("{im:06}.npz"));
            return Err(err(
                &pred_dir.join(format!("{im:06}.npz")),
                format!(
                    "has no labels to score against: {} is missing",
                    label_path.display()
                ),
            ));
        }
        if labelled.is_empty() {
            continue;
        }
        let info_path = scene_dir.join("scene_gt_info.json");
        let visib = read_scene_visib_fract(&info_path)?;
        for &im_id in &labelled {
            let label_path = kp_dir.join(format!("{im_id:06}.npz"));
            let pred_path = pred_dir.join(format!("{im_id:06}.npz"));
            let labels = read_labels(&label_path)?;
            if !predicted.contains(&im_id) {
                missing += labels.gt_ids.len() as u64;
                continue;
            }
            let v_im = visib
                .get(&im_id)
                .ok_or_else(|| err(&info_path, format!("has no image {im_id}")))?;
            let pred = read(&pred_path)?;
            let pred_gt = ints(&pred, "gt_ids", &pred_path)?;
            let (m, n) = (pred_gt.len(), labels.n);
            let uv = floats(&pred, "uv", &[m, n, 2], &pred_path)?;
            let score = floats(&pred, "vis_score", &[m, n], &pred_path)?;
            let rows: BTreeMap<i64, usize> =
                pred_gt.iter().enumerate().map(|(r, &g)| (g, r)).collect();
            if let Some(g) = pred_gt.iter().find(|g| !labels.gt_ids.contains(g)) {
                return Err(err(
                    &pred_path,
                    format!("gt_id {g} has no labels in {}", label_path.display()),
                ));
            }
            images += 1;
            for (row, &gt) in labels.gt_ids.iter().enumerate() {
                let Some(&p) = rows.get(&gt) else {
                    missing += 1;
                    continue;
                };
                let uv_l: Vec<[f32; 2]> = labels.uv[row * n * 2..(row + 1) * n * 2]
                    .chunks_exact(2)
                    .map(|c| [c[0], c[1]])
                    .collect();
                let uv_p: Vec<[f64; 2]> = uv[p * n * 2..(p + 1) * n * 2]
                    .chunks_exact(2)
                    .map(|c| [c[0], c[1]])
                    .collect();
                let r = row * n..(row + 1) * n;
                let case = KeypointCase {
                    uv: &uv_l,
                    v: &labels.v[r.clone()],
                    v_ex: &labels.v_ex[r.clone()],
                    v_in: &labels.v_in[r.clone()],
                    importance: &labels.importance[r],
                    selected: labels.selected,
                    uv_pred: &uv_p,
                    vis_score: &score[p * n..(p + 1) * n],
                };
                overall.add(&case);
                let f = v_im.get(gt as usize).copied().unwrap_or(0.0);
                if let Some(b) = VISIBILITY_BANDS
                    .iter()
                    .position(|&(lo, hi)| f >= lo && (f < hi || hi >= 1.0))
                {
                    bands[b].add(&case);
                }
            }
        }
    }
    if images == 0 {
        return Err(err(
            dir,
            format!("holds no {{scene:06d}}/{{im:06d}}.npz prediction for split {split}"),
        ));
    }
    Ok(KeypointReport {
        predictions: dir.display().to_string(),
        images,
        instances_missing: missing,
        overall: overall.finish(),
        per_visibility: VISIBILITY_BANDS
            .iter()
            .copied()
            .zip(bands.iter().map(|b| b.finish()))
            .collect(),
    })
}
