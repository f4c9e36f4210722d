//! Small format and file utilities shared by every layer: npy/npz containers, PNG frames, atomic writes
//! and SIMD dispatch.

pub mod atomic;
pub mod npz;
pub mod png_frame;
pub mod simd;
