//! Workflows over an existing BOP dataset (real LM/LM-O/YCB-V images or official PBR images), which
//! write into its scene folders without touching its own files:
//!
//! - [`label`]: keypoint labels (`kp/`, `scene_kp_info.json`) from `scene_gt.json` and `mask_visib/`;
//! - [`render_gt`]: the ground truth rendered from `scene_gt.json` (`mask/`, `mask_visib/`,
//!   `scene_gt_info.json`, optionally `depth_rendered/`), then the labels;
//! - [`evaluate`]: the BOP19 scores and ADD(-S) of a results file, which [`eval_outputs`] writes as
//!   `eval.json`, `eval.md` and charts into a folder of its own (the dataset is only read).
//!
//! The CLI commands of the same names parse flags into these options and print the summaries.

pub(crate) mod error;
pub mod eval_outputs;
pub mod evaluate;
pub mod evaluate_keypoints;
pub(crate) mod label;
pub(crate) mod render_gt;

pub use error::DatasetError;
