//! Pose-accuracy metrics as bop_toolkit scores them (issue 32), on plain data: poses in mm, model
//! points in the model frame, cameras as [`Camera`](crate::geometry::Camera).
//!
//! - [`symmetry_set`]: bop_toolkit's set of symmetry transformations of an object (its discrete
//!   symmetries, and its continuous ones discretised by `max_sym_disc_step`).
//! - [`pose_error`]: the per-pose errors MSSD, MSPD, ADD and ADD-S (bop_toolkit's `adi`).
//! - [`auc`]: the area under the accuracy-threshold curve of ADD(-S) errors up to 10 cm, as YCB-V
//!   papers report it.
//!
//! The layer sits above `render` and `geometry` and below `commands` (DESIGN section 2). The tests in
//! `tests/eval_reference.rs` compare every function with bop_toolkit's own code.

pub mod auc;
pub mod pose_error;
pub mod symmetry_set;
