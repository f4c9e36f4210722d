//! BOP datasets: scene files, mask PNGs, and the per-image keypoint label files.

pub mod bop;
pub mod depth_png;
pub mod kp_files;
pub mod mask_png;
