//! Failures of the GPU renderer, each saying what the user can do about it.

/// A renderer failure. None of them is a panic or a hang: device errors are captured, and every wait on
/// the GPU has a timeout.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error(
        "no graphics adapter found (backends tried: {backends}). Install a GPU driver, or Mesa's software \
         rasteriser: `apt-get install -y mesa-vulkan-drivers libvulkan1` (lavapipe); select a backend with \
         WGPU_BACKEND=vulkan|gl and an adapter with WGPU_ADAPTER_NAME"
    )]
    NoAdapter { backends: String },
    #[error("no adapter matches WGPU_ADAPTER_NAME={wanted:?}; available: {available}")]
    NoMatchingAdapter { wanted: String, available: String },
    #[error("adapter {adapter} cannot run the geometry passes: {reason}")]
    Unsupported { adapter: String, reason: String },
    #[error("cannot open a device on {adapter}: {message}")]
    RequestDevice { adapter: String, message: String },
    #[error("GPU out of memory on {adapter} while {during}; render smaller images or fewer objects per frame")]
    OutOfMemory { adapter: String, during: String },
    #[error("GPU device lost on {adapter}: {message}")]
    DeviceLost { adapter: String, message: String },
    #[error("GPU error on {adapter} while {during}: {message}")]
    Device {
        adapter: String,
        during: String,
        message: String,
    },
    #[error("the GPU did not finish {during} within {seconds} s on {adapter}; the device is hung or far too slow")]
    Timeout {
        adapter: String,
        during: String,
        seconds: u64,
    },
    #[error("frame request is invalid: {0}")]
    InvalidRequest(String),
}
