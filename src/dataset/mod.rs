//! BOP datasets and webdataset shards: scene files, mask PNGs, depth (PNG, EXR), `scene_gt_info`, the
//! per-image keypoint label files, RLE masks, shard paths and manifests, and the output sink: a local
//! folder, or an object store the finished shards are uploaded to (`output_url`, `store_output`,
//! `store_shards`).

pub(crate) mod aws_profile;
pub mod bop;
pub(crate) mod depth_exr;
pub mod depth_png;
pub mod gt_info;
pub(crate) mod kp_files;
pub mod manifest;
pub(crate) mod mask_deflate;
pub mod mask_png;
pub mod output_url;
pub(crate) mod recon_view;
pub mod rgb_jpeg;
pub mod rle;
pub mod shard_writer;
pub mod shards;
pub mod store_output;
pub mod store_shards;
pub(crate) mod visib_bop19;

pub use depth_exr::{decode_depth_exr, encode_depth_exr, DepthExrError};
