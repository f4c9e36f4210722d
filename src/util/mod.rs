//! Small format and file utilities shared by every layer: npy/npz containers, PNG frames, image files,
//! atomic writes, canonical tars, peak memory and SIMD dispatch.

pub mod atomic;
pub mod bounded_file;
pub mod capped_alloc;
pub mod file_reference;
pub mod folder_entries;
pub mod image_file;
pub mod io_at;
pub mod json_request;
pub mod npz;
pub mod peak_memory;
pub mod png_frame;
pub mod read_limits;
pub mod simd;
pub mod stage_clock;
pub mod tar;
pub mod upload_tar;
pub mod write_behind;
