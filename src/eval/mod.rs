//! Pose-accuracy metrics as bop_toolkit scores them (issue 32), on plain data: poses in mm, model
//! points in the model frame, cameras as [`Camera`](crate::geometry::Camera).
//!
//! - [`symmetry_set`]: bop_toolkit's set of symmetry transformations of an object (its discrete
//!   symmetries, and its continuous ones discretised by `max_sym_disc_step`).
//! - [`pose_error`]: the per-pose errors MSSD, MSPD, ADD and ADD-S (bop_toolkit's `adi`, nearest
//!   points from the k-d tree of [`nearest`]); [`vsd`]: VSD on depth images the caller renders.
//! - [`matching`]: the targets of an image, the greedy matching by score and the recall.
//! - [`bop19`]: the average recalls (AR, AR_VSD, AR_MSSD, AR_MSPD), the ADD(-S) recall and the AUCs
//!   ([`auc`]) of a set of images' errors, overall or for any subset of the targets.
//! - [`results_csv`]: the reader of BOP19 results files.
//! - [`keypoint_metrics`]: 2D keypoint error, visibility precision/recall/AP and the top-k error
//!   by importance, for models that predict VAPO's outputs.
//!
//! The workflow that reads a dataset, renders VSD's depth and writes `eval.json` is
//! `pipeline::existing_dataset::evaluate`. The layer sits above `render` and `geometry` and below
//! `pipeline` and `commands` (DESIGN section 2). `tests/eval_reference.rs` compares the errors, the
//! matching and the recalls with bop_toolkit's own code.

pub mod auc;
pub mod bop19;
pub mod keypoint_metrics;
pub mod matching;
pub mod nearest;
pub mod pose_error;
pub mod results_csv;
pub mod symmetry_set;
pub mod vsd;
