//! Ray tracing on the CPU (obvhs-built BVH, eight wide; f64 triangle tests): exact self-occlusion of keypoints, and
//! reference instance-id / depth buffers that the renderer is checked against.

pub mod flat_bvh;
pub(crate) mod mesh_bvh;
pub mod reference_buffers;
pub mod triangle;
pub(crate) mod triangle_packet;
pub mod visibility;
pub(crate) mod wide_bvh;

pub use mesh_bvh::MeshBvh;
