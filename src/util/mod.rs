//! Small format and file utilities shared by every layer: npy/npz containers and atomic writes.

pub mod atomic;
pub mod npz;
pub mod simd;
