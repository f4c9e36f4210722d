//! BOP datasets: scene files, mask PNGs, depth (PNG, EXR), `scene_gt_info` and the per-image keypoint label files.

pub mod bop;
pub mod depth_exr;
pub mod depth_png;
pub mod gt_info;
pub mod kp_files;
pub mod mask_png;
pub mod visib_bop19;
