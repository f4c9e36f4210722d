//! BOP scene files: `scene_gt.json`, `scene_camera.json`, dataset `camera.json`, and folder names.

use crate::geometry::{Camera, Pose};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The folder of split `split` under dataset `root`, or why it cannot be used.
pub fn split_folder(root: &Path, split: &str) -> Result<PathBuf, BopError> {
    let dir = root.join(split);
    if dir.is_dir() {
        Ok(dir)
    } else {
        Err(BopError::NoSplit {
            path: dir,
            split: split.to_string(),
        })
    }
}

/// An error reading a BOP file: the file and where in it.
#[derive(Debug, thiserror::Error)]
pub enum BopError {
    /// The OS error is part of the message (not a `source`), so it is printed once.
    #[error("{path}: cannot read: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    /// `path` (the split's folder under the dataset root) is not a folder.
    #[error("{path}: is not a folder: no split `{split}` in this dataset")]
    NoSplit { path: PathBuf, split: String },
    #[error("{path}: {location}: {message}")]
    Malformed {
        path: PathBuf,
        location: String,
        message: String,
    },
}

impl BopError {
    pub fn malformed(path: &Path, location: impl Into<String>, message: impl Into<String>) -> Self {
        BopError::Malformed {
            path: path.to_path_buf(),
            location: location.into(),
            message: message.into(),
        }
    }
}

/// One ground-truth instance of `scene_gt.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[allow(non_snake_case)] // field names are BOP's JSON keys
pub struct GtInstance {
    pub cam_R_m2c: [f64; 9],
    pub cam_t_m2c: [f64; 3],
    pub obj_id: u32,
}

impl GtInstance {
    pub fn pose(&self) -> Pose {
        Pose::from_bop(&self.cam_R_m2c, &self.cam_t_m2c)
    }
}

/// One image of `scene_camera.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[allow(non_snake_case)] // field names are BOP's JSON keys
pub struct ImageCamera {
    pub cam_K: [f64; 9],
    #[serde(default = "one")]
    pub depth_scale: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cam_R_w2c: Option<[f64; 9]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cam_t_w2c: Option<[f64; 3]>,
}

fn one() -> f64 {
    1.0
}

/// A dataset's `camera.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetCamera {
    pub cx: f64,
    pub cy: f64,
    pub fx: f64,
    pub fy: f64,
    pub width: u32,
    pub height: u32,
    #[serde(default = "one")]
    pub depth_scale: f64,
}

impl DatasetCamera {
    pub fn camera(&self) -> Camera {
        Camera {
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            width: self.width,
            height: self.height,
        }
    }
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, BopError> {
    let text = crate::util::bounded_file::read_regular_text(path).map_err(|e| BopError::Io {
        path: path.to_path_buf(),
        error: e,
    })?;
    serde_json::from_str(&text).map_err(|e| {
        BopError::malformed(
            path,
            format!("line {} column {}", e.line(), e.column()),
            e.to_string(),
        )
    })
}

/// Parses the unpadded image-id keys of a scene file.
fn by_image_id<T>(path: &Path, raw: BTreeMap<String, T>) -> Result<BTreeMap<u32, T>, BopError> {
    raw.into_iter()
        .map(|(k, v)| {
            k.parse::<u32>().map(|id| (id, v)).map_err(|_| {
                BopError::malformed(path, format!("key \"{k}\""), "image ids must be integers")
            })
        })
        .collect()
}

pub fn read_scene_gt(path: &Path) -> Result<BTreeMap<u32, Vec<GtInstance>>, BopError> {
    by_image_id(path, read_json(path)?)
}

pub fn read_scene_camera(path: &Path) -> Result<BTreeMap<u32, ImageCamera>, BopError> {
    by_image_id(path, read_json(path)?)
}

/// The `visib_fract` of every instance of `scene_gt_info.json`, per image (the other keys are not
/// read).
pub fn read_scene_visib_fract(path: &Path) -> Result<BTreeMap<u32, Vec<f64>>, BopError> {
    #[derive(Deserialize)]
    struct Entry {
        visib_fract: f64,
    }
    let raw: BTreeMap<u32, Vec<Entry>> = by_image_id(path, read_json(path)?)?;
    Ok(raw
        .into_iter()
        .map(|(k, v)| (k, v.into_iter().map(|e| e.visib_fract).collect()))
        .collect())
}

pub fn read_dataset_camera(path: &Path) -> Result<DatasetCamera, BopError> {
    read_json(path)
}

/// Writes a map keyed by image id as BOP does: keys in numeric order, one image per line.
pub fn scene_json<T: Serialize>(map: &BTreeMap<u32, T>) -> String {
    let mut s = String::from("{\n");
    let n = map.len();
    for (i, (k, v)) in map.iter().enumerate() {
        let v = serde_json::to_string(v).expect("plain data serialises");
        s.push_str(&format!("  \"{k}\": {v}"));
        s.push_str(if i + 1 < n { ",\n" } else { "\n" });
    }
    s.push_str("}\n");
    s
}

/// `mask_visib/{im:06}_{gt:06}.png` (or `mask/`) in a scene folder.
pub fn mask_path(scene_dir: &Path, kind: &str, im_id: u32, gt_id: usize) -> PathBuf {
    scene_dir
        .join(kind)
        .join(format!("{im_id:06}_{gt_id:06}.png"))
}

/// The scene folders (`{scene:06}`) of a split, sorted.
pub fn list_scenes(split_dir: &Path) -> Result<Vec<(u32, PathBuf)>, BopError> {
    let rd = std::fs::read_dir(split_dir).map_err(|e| BopError::Io {
        path: split_dir.to_path_buf(),
        error: e,
    })?;
    let mut out = Vec::new();
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.len() == 6 && e.path().is_dir() {
            if let Ok(id) = name.parse::<u32>() {
                out.push((id, e.path()));
            }
        }
    }
    out.sort();
    Ok(out)
}
