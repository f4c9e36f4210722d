//! Small format and file utilities shared by every layer: npy/npz containers, PNG frames, image files,
//! atomic writes, canonical tars, peak memory and SIMD dispatch.

pub(crate) mod atomic;
pub(crate) mod bounded_file;
pub mod capped_alloc;
pub(crate) mod file_reference;
pub(crate) mod folder_entries;
pub mod image_file;
pub(crate) mod io_at;
pub(crate) mod json_request;
pub mod npz;
pub(crate) mod peak_memory;
pub mod png_frame;
pub mod read_limits;
pub(crate) mod simd;
pub(crate) mod stage_clock;
pub mod tar;
#[cfg(test)]
pub(crate) mod test_data;
pub(crate) mod upload_tar;
pub(crate) mod write_behind;
