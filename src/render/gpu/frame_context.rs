//! What a pass records a frame with: the device and queue, the bound on the wait for the GPU, and the
//! adapter's name for errors. Shared by the geometry and appearance passes.

use std::time::Duration;

/// The device a frame is recorded on, and how failures are reported.
#[derive(Clone, Copy)]
pub struct FrameContext<'a> {
    pub device: &'a wgpu::Device,
    pub queue: &'a wgpu::Queue,
    /// Bound on the wait for the frame.
    pub timeout: Duration,
    /// The adapter, as named in errors.
    pub adapter: &'a str,
}
