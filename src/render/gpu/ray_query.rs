//! Closest-hit ray queries on the GPU (the first part of issue 30's path tracer): a compute pipeline
//! over a [`FlatBvh`] in storage buffers (`shaders/ray_query.wgsl` after the traversal of
//! `shaders/bvh.wgsl`, [`SHADER`]), one invocation per ray, created
//! once per renderer and reused. Rays go in batches of at most [`BATCH`] per submission, so each one
//! stays well under the readback timeout on a software adapter.

use crate::raytrace::flat_bvh::FlatBvh;
use crate::render::gpu::error::GpuError;
use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

/// The shader: the BVH traversal library, then the ray query's entry point.
pub const SHADER: &str = concat!(
    include_str!("../../../shaders/bvh.wgsl"),
    include_str!("../../../shaders/ray_query.wgsl")
);

/// Rays per submission.
pub const BATCH: usize = 1 << 18;
/// Invocations per workgroup (the shader's `@workgroup_size`).
const WORKGROUP: usize = 64;

/// A ray as the shader reads it: `origin + t dir` for `0 < t < t_max`.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct GpuRay {
    pub origin: [f32; 3],
    pub t_max: f32,
    pub dir: [f32; 3],
    pub pad: u32,
}

/// A ray's nearest hit: `id` is the triangle's index in the mesh, [`GpuHit::NONE`] for a miss (then
/// `t` is the ray's `t_max`).
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct GpuHit {
    pub t: f32,
    pub id: u32,
}

impl GpuHit {
    pub const NONE: u32 = u32::MAX;
}

/// The compute pipeline and its bind group layout.
pub struct RayQuery {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
}

fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl RayQuery {
    /// The pipeline, with the traversal's stack in `stack` memory.
    pub fn new(
        device: &wgpu::Device,
        stack: crate::render::gpu::bvh_stack::StackMemory,
    ) -> RayQuery {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("ray_query.wgsl"),
            source: wgpu::ShaderSource::Wgsl(stack.shader(SHADER).into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("ray query"),
            entries: &[
                storage_entry(0, true),
                storage_entry(1, true),
                storage_entry(2, true),
                storage_entry(3, false),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("ray query"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("ray query"),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some("closest_hit"),
            compilation_options: Default::default(),
            cache: None,
        });
        RayQuery { pipeline, layout }
    }

    /// The nearest hit of every ray against `bvh`, in ray order.
    pub fn closest_hits(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        bvh: &FlatBvh,
        rays: &[GpuRay],
        timeout: std::time::Duration,
        adapter: &str,
    ) -> Result<Vec<GpuHit>, GpuError> {
        // An empty storage buffer cannot be bound: an empty tree is one node that no ray enters.
        let empty_node = [crate::raytrace::flat_bvh::FlatNode::zeroed()];
        let nodes: &[_] = if bvh.nodes.is_empty() {
            &empty_node
        } else {
            &bvh.nodes
        };
        let storage = |label: &str, bytes: &[u8]| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytes,
                usage: wgpu::BufferUsages::STORAGE,
            })
        };
        let node_buf = storage("bvh nodes", bytemuck::cast_slice(nodes));
        let zero_tri = [crate::raytrace::flat_bvh::FlatTriangle::zeroed()];
        let tris: &[_] = if bvh.triangles.is_empty() {
            &zero_tri
        } else {
            &bvh.triangles
        };
        let tri_buf = storage("bvh triangles", bytemuck::cast_slice(tris));
        let mut out = Vec::with_capacity(rays.len());
        for batch in rays.chunks(BATCH) {
            out.extend(self.batch(device, queue, &node_buf, &tri_buf, batch, timeout, adapter)?);
        }
        Ok(out)
    }

    #[allow(clippy::too_many_arguments)]
    fn batch(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        nodes: &wgpu::Buffer,
        tris: &wgpu::Buffer,
        rays: &[GpuRay],
        timeout: std::time::Duration,
        adapter: &str,
    ) -> Result<Vec<GpuHit>, GpuError> {
        let ray_buf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("rays"),
            contents: bytemuck::cast_slice(rays),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let size = (rays.len() * std::mem::size_of::<GpuHit>()) as u64;
        let hit_buf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("hits"),
            size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let read_buf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("hits readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("ray query"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: nodes.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: tris.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: ray_buf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: hit_buf.as_entire_binding(),
                },
            ],
        });
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("ray query"),
        });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("ray query"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups(rays.len().div_ceil(WORKGROUP) as u32, 1, 1);
        }
        encoder.copy_buffer_to_buffer(&hit_buf, 0, &read_buf, 0, size);
        queue.submit([encoder.finish()]);
        let bytes = crate::render::gpu::readback::read_buffers(
            device,
            &[(&read_buf, size)],
            timeout,
            adapter,
        )?;
        Ok(bytemuck::pod_collect_to_vec(&bytes[0]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::raytrace::flat_bvh::{FlatNode, FlatTriangle};
    use crate::render::gpu::uniforms::reflect;
    use std::mem::{offset_of, size_of};

    fn fields(f: &[(&str, usize)], size: usize) -> (Vec<(String, u32)>, u32) {
        (
            f.iter().map(|(n, o)| (n.to_string(), *o as u32)).collect(),
            size as u32,
        )
    }

    #[test]
    fn the_buffers_match_ray_query_wgsl() {
        let node = fields(
            &[
                ("head", offset_of!(FlatNode, head)),
                ("links", offset_of!(FlatNode, links)),
                ("qx", offset_of!(FlatNode, qx)),
                ("qy", offset_of!(FlatNode, qy)),
                ("qz", offset_of!(FlatNode, qz)),
            ],
            size_of::<FlatNode>(),
        );
        assert_eq!(node, reflect(SHADER, "Node"));
        // The shader reads a triangle as three 16-byte words; the id is the first one's w.
        let tri = fields(
            &[
                ("v0_id", offset_of!(FlatTriangle, v0)),
                ("v1", offset_of!(FlatTriangle, v1)),
                ("v2", offset_of!(FlatTriangle, v2)),
            ],
            size_of::<FlatTriangle>(),
        );
        assert_eq!(offset_of!(FlatTriangle, id), 12);
        assert_eq!(tri, reflect(SHADER, "Tri"));
        let ray = fields(
            &[
                ("origin", offset_of!(GpuRay, origin)),
                ("t_max", offset_of!(GpuRay, t_max)),
                ("dir", offset_of!(GpuRay, dir)),
                ("pad", offset_of!(GpuRay, pad)),
            ],
            size_of::<GpuRay>(),
        );
        assert_eq!(ray, reflect(SHADER, "Ray"));
        let hit = fields(
            &[("t", offset_of!(GpuHit, t)), ("id", offset_of!(GpuHit, id))],
            size_of::<GpuHit>(),
        );
        assert_eq!(hit, reflect(SHADER, "Hit"));
    }
}
