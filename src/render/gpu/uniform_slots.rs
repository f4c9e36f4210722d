//! A dynamic-offset uniform buffer of per-draw slots and its bind group, shared by the appearance pass,
//! the directional shadow maps and the point lights' cube maps.

use super::grow_buffer::GrowBuffer;
use super::uniforms::UNIFORM_STRIDE;

/// A dynamic-offset uniform buffer of [`UNIFORM_STRIDE`]-byte slots and its bind group (made again
/// whenever the buffer grows).
pub(super) struct UniformSlots {
    buffer: GrowBuffer,
    group: Option<wgpu::BindGroup>,
    /// Bytes of one slot the shader reads.
    size: u64,
}

impl UniformSlots {
    pub(super) const fn new(size: u64) -> UniformSlots {
        UniformSlots {
            buffer: GrowBuffer::new(
                "per-draw uniforms",
                wgpu::BufferUsages::UNIFORM.union(wgpu::BufferUsages::COPY_DST),
            ),
            group: None,
            size,
        }
    }

    /// Writes `bytes` (whole slots) and returns the bind group to draw with.
    pub(super) fn write(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        layout: &wgpu::BindGroupLayout,
        bytes: &[u8],
    ) -> wgpu::BindGroup {
        // Room for twice as many draws, so a growing scene does not recreate the buffer every time.
        let slots = (bytes.len() as u64 / UNIFORM_STRIDE)
            .next_power_of_two()
            .max(8);
        let (buffer, grew) = self.buffer.get(device, slots * UNIFORM_STRIDE);
        if grew || self.group.is_none() {
            self.group = Some(device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("per-draw uniforms"),
                layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer,
                        offset: 0,
                        size: wgpu::BufferSize::new(self.size),
                    }),
                }],
            }));
        }
        queue.write_buffer(buffer, 0, bytes);
        self.group.clone().expect("created above")
    }
}
