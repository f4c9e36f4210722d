//! BOP datasets and webdataset shards: scene files, mask PNGs, depth (PNG, EXR), `scene_gt_info`, the
//! per-image keypoint label files, RLE masks, shard paths and manifests.

pub mod bop;
pub mod depth_exr;
pub mod depth_png;
pub mod gt_info;
pub mod kp_files;
pub mod manifest;
pub mod mask_deflate;
pub mod mask_png;
pub mod recon_view;
pub mod rgb_jpeg;
pub mod rle;
pub mod shard_writer;
pub mod shards;
pub mod visib_bop19;
