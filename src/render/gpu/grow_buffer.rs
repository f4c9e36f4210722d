//! The one growable GPU buffer: created on first use and recreated only when a frame needs it larger,
//! for storage, uniform and staging (readback) buffers alike.

/// A buffer of some usage that grows on demand.
pub struct GrowBuffer {
    label: &'static str,
    usage: wgpu::BufferUsages,
    buffer: Option<wgpu::Buffer>,
}

impl GrowBuffer {
    pub const fn new(label: &'static str, usage: wgpu::BufferUsages) -> GrowBuffer {
        GrowBuffer {
            label,
            usage,
            buffer: None,
        }
    }

    /// A staging buffer for readback (`MAP_READ | COPY_DST`).
    pub const fn staging(label: &'static str) -> GrowBuffer {
        GrowBuffer::new(
            label,
            wgpu::BufferUsages::MAP_READ.union(wgpu::BufferUsages::COPY_DST),
        )
    }

    /// A buffer of at least `size` bytes, and whether it was (re)created by this call (bind groups that
    /// hold it must then be made again).
    pub fn get(&mut self, device: &wgpu::Device, size: u64) -> (&wgpu::Buffer, bool) {
        let size = size.max(16).next_multiple_of(256);
        let grow = self.buffer.as_ref().is_none_or(|b| b.size() < size);
        if grow {
            self.buffer = Some(device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(self.label),
                size,
                usage: self.usage,
                mapped_at_creation: false,
            }));
        }
        (self.buffer.as_ref().expect("just created"), grow)
    }
}
