//! The geometry passes of `shaders/geometry.wgsl`: targets and buffers, created once and reused
//! (recreated only when a frame needs them larger); each frame planned on the CPU
//! ([`super::geometry_plan`]), recorded with the pipelines of [`super::geometry_pipelines`], and read back.

use super::frame_context::FrameContext;
use super::geometry_pipelines::{
    GeometryPipelines, CANVAS_FORMAT, DEPTH_FORMAT, DRAW_SIZE, ID_DEPTH_FORMAT,
};
use super::geometry_plan::{assemble_frame, FramePlan, PlanLimits, PlannedDraw};
use super::grow_buffer::GrowBuffer;
use super::mesh_cache::MeshCache;
use super::readback::{copy_texture_rows, padded_bytes_per_row, read_buffers, unpad_rows};
use super::targets::{reversed_z_depth, texture_2d};
use super::uniforms::{slots, GeometryDrawUniform, UNIFORM_STRIDE};
use super::GpuError;
use crate::geometry::Camera;
use crate::render::frame::{DrawInstance, GeometryFrame};

/// What a frame should also produce.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GeometryOptions {
    /// Each instance's own depth (Z of the instance drawn alone), for bop_toolkit's visibility rule.
    pub instance_depth: bool,
    /// Only the first this-many instances are annotated: the others (distractors, the ground plane)
    /// occlude and give depth, but their whole silhouettes are not drawn (their `full` entries are
    /// then those of their in-image silhouettes). `None`: all.
    pub annotated: Option<usize>,
}

/// Render targets of one size.
struct Targets {
    width: u32,
    height: u32,
    id_depth: wgpu::TextureView,
    id_depth_texture: wgpu::Texture,
    depth: wgpu::TextureView,
}

/// The error scopes a frame is recorded under (popped in reverse order of pushing).
struct ErrorScopes {
    oom: wgpu::ErrorScopeGuard,
    validation: wgpu::ErrorScopeGuard,
}

/// The buffers and bind group a frame is recorded with.
struct FrameBuffers {
    bits: wgpu::Buffer,
    instance_depth: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
}

/// The geometry pipelines and their reusable resources.
pub struct GeometryPass {
    /// One pipeline of each kind per entry of [`CULL_MODES`](super::mesh_cache::CULL_MODES), and
    /// their bind group layout.
    pipelines: GeometryPipelines,
    targets: Option<Targets>,
    canvas: Option<(u32, u32, wgpu::TextureView)>,
    uniforms: GrowBuffer,
    bits: GrowBuffer,
    instance_depth: GrowBuffer,
    bind_group: Option<wgpu::BindGroup>,
    staging_image: GrowBuffer,
    staging_bits: GrowBuffer,
    staging_depth: GrowBuffer,
    limits: PlanLimits,
}

impl GeometryPass {
    pub fn new(device: &wgpu::Device) -> GeometryPass {
        let storage_usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
        GeometryPass {
            pipelines: GeometryPipelines::new(device),
            targets: None,
            canvas: None,
            uniforms: GrowBuffer::new(
                "per-draw uniforms",
                wgpu::BufferUsages::UNIFORM.union(wgpu::BufferUsages::COPY_DST),
            ),
            bits: GrowBuffer::new(
                "silhouette bits",
                storage_usage | wgpu::BufferUsages::COPY_DST,
            ),
            instance_depth: GrowBuffer::new(
                "instance depth",
                storage_usage | wgpu::BufferUsages::COPY_DST,
            ),
            bind_group: None,
            staging_image: GrowBuffer::staging("id/depth readback"),
            staging_bits: GrowBuffer::staging("silhouette readback"),
            staging_depth: GrowBuffer::staging("instance depth readback"),
            limits: PlanLimits {
                max_texture: device.limits().max_texture_dimension_2d,
                max_storage: device
                    .limits()
                    .max_storage_buffer_binding_size
                    .min(device.limits().max_buffer_size),
            },
        }
    }

    fn targets(&mut self, device: &wgpu::Device, width: u32, height: u32) -> &Targets {
        if self
            .targets
            .as_ref()
            .is_none_or(|t| t.width != width || t.height != height)
        {
            let make =
                |label, format, usage| texture_2d(device, label, (width, height), format, 1, usage);
            let id_depth_texture = make(
                "id + depth target",
                ID_DEPTH_FORMAT,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            );
            let depth_texture = make(
                "depth test",
                DEPTH_FORMAT,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
            );
            self.targets = Some(Targets {
                width,
                height,
                id_depth: id_depth_texture.create_view(&Default::default()),
                id_depth_texture,
                depth: depth_texture.create_view(&Default::default()),
            });
        }
        self.targets.as_ref().expect("just created")
    }

    /// The attachment of the whole-silhouette passes: large enough for every window of this frame.
    fn canvas(&mut self, device: &wgpu::Device, width: u32, height: u32) -> &wgpu::TextureView {
        if self
            .canvas
            .as_ref()
            .is_none_or(|c| c.0 < width || c.1 < height)
        {
            let t = texture_2d(
                device,
                "silhouette canvas",
                (width, height),
                CANVAS_FORMAT,
                1,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
            );
            self.canvas = Some((width, height, t.create_view(&Default::default())));
        }
        &self.canvas.as_ref().expect("just created").2
    }

    /// Renders the geometry buffers of one frame (see [`GeometryFrame`]).
    pub fn render(
        &mut self,
        gpu: &FrameContext,
        meshes: &MeshCache,
        camera: &Camera,
        instances: &[DrawInstance],
        options: GeometryOptions,
    ) -> Result<GeometryFrame, GpuError> {
        let plan = self
            .limits
            .plan(gpu.adapter, meshes, camera, instances, options)?;
        // Buffer creation and recording both fall under the scopes.
        let scopes = ErrorScopes {
            oom: gpu.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory),
            validation: gpu.device.push_error_scope(wgpu::ErrorFilter::Validation),
        };
        let buffers = self.buffers(gpu, &plan);
        let bytes = self.record_and_read(gpu, &plan, &buffers, scopes, instances.len())?;
        Ok(assemble_frame(plan, &bytes))
    }

    /// The frame's uniforms (one slot per draw), storage buffers and bind group, grown as needed.
    fn buffers(&mut self, gpu: &FrameContext, plan: &FramePlan) -> FrameBuffers {
        let device = gpu.device;
        let uniforms: Vec<GeometryDrawUniform> = plan
            .draws
            .iter()
            .chain(plan.windows.iter().map(|w| &w.draw))
            .map(|d| d.uniform)
            .collect();
        let uniform_bytes = slots(&uniforms);
        let (uniforms, g1) = self.uniforms.get(device, uniform_bytes.len() as u64);
        let uniforms = uniforms.clone();
        let (bits, g2) = self.bits.get(device, plan.bits_bytes);
        let bits = bits.clone();
        let (instance_depth, g3) = self.instance_depth.get(device, plan.depth_bytes);
        let instance_depth = instance_depth.clone();
        if g1 || g2 || g3 || self.bind_group.is_none() {
            self.bind_group = Some(device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("geometry bind group"),
                layout: &self.pipelines.layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                            buffer: &uniforms,
                            offset: 0,
                            size: wgpu::BufferSize::new(DRAW_SIZE),
                        }),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: bits.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: instance_depth.as_entire_binding(),
                    },
                ],
            }));
        }
        gpu.queue.write_buffer(&uniforms, 0, &uniform_bytes);
        FrameBuffers {
            bits,
            instance_depth,
            bind_group: self.bind_group.clone().expect("created above"),
        }
    }

    /// Records the id/depth pass and the whole-silhouette passes, copies the results to staging
    /// buffers, submits, and reads them back: the id/depth image, the bit planes and (if asked) the
    /// per-instance depth planes.
    fn record_and_read(
        &mut self,
        gpu: &FrameContext,
        plan: &FramePlan,
        buffers: &FrameBuffers,
        scopes: ErrorScopes,
        instances: usize,
    ) -> Result<Vec<Vec<u8>>, GpuError> {
        let FrameContext {
            device,
            queue,
            timeout,
            adapter,
        } = *gpu;
        let (w, h) = (plan.width, plan.height);
        let canvas = if plan.windows.is_empty() {
            None
        } else {
            Some(
                self.canvas(device, plan.canvas_size.0, plan.canvas_size.1)
                    .clone(),
            )
        };
        let targets = self.targets(device, w, h);
        let (id_depth_view, depth_view) = (targets.id_depth.clone(), targets.depth.clone());
        let id_depth_texture = targets.id_depth_texture.clone();
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("geometry frame"),
        });
        encoder.clear_buffer(&buffers.bits, 0, Some(plan.bits_bytes.next_multiple_of(4)));
        if plan.instance_depth {
            encoder.clear_buffer(&buffers.instance_depth, 0, Some(plan.depth_bytes));
        }
        self.id_depth_pass(&mut encoder, (&id_depth_view, &depth_view), plan, buffers);
        if let Some(canvas) = &canvas {
            self.silhouette_pass(&mut encoder, canvas, plan, buffers);
        }
        let pitch = padded_bytes_per_row(w, 8);
        let image_bytes = pitch as u64 * h as u64;
        let staging_image = self.staging_image.get(device, image_bytes).0.clone();
        let staging_bits = self.staging_bits.get(device, plan.bits_bytes).0.clone();
        let staging_depth = self.staging_depth.get(device, plan.depth_bytes).0.clone();
        copy_texture_rows(&mut encoder, &id_depth_texture, &staging_image, w, h, pitch);
        let bits_copy = plan.bits_bytes.next_multiple_of(4);
        encoder.copy_buffer_to_buffer(&buffers.bits, 0, &staging_bits, 0, Some(bits_copy));
        if plan.instance_depth {
            encoder.copy_buffer_to_buffer(
                &buffers.instance_depth,
                0,
                &staging_depth,
                0,
                Some(plan.depth_bytes),
            );
        }
        queue.submit([encoder.finish()]);
        let validation = pollster::block_on(scopes.validation.pop());
        let oom = pollster::block_on(scopes.oom.pop());
        if let Some(e) = oom {
            return Err(GpuError::OutOfMemory {
                adapter: adapter.to_string(),
                during: format!("rendering a {w}x{h} frame of {instances} instances: {e}"),
            });
        }
        if let Some(e) = validation {
            return Err(GpuError::Device {
                adapter: adapter.to_string(),
                during: "recording a geometry frame".into(),
                message: e.to_string(),
            });
        }
        let mut reads = vec![(&staging_image, image_bytes), (&staging_bits, bits_copy)];
        if plan.instance_depth {
            reads.push((&staging_depth, plan.depth_bytes));
        }
        let mut bytes = read_buffers(device, &reads, timeout, adapter)?;
        bytes[0] = unpad_rows(&bytes[0], w as usize * 8, pitch as usize, h as usize);
        Ok(bytes)
    }

    /// Ids and depth of the nearest surface, and the in-image silhouette planes.
    fn id_depth_pass(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        (id_depth, depth): (&wgpu::TextureView, &wgpu::TextureView),
        plan: &FramePlan,
        buffers: &FrameBuffers,
    ) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("id + depth"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: id_depth,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(reversed_z_depth(depth)),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        for (slot, d) in plan.draws.iter().enumerate() {
            pass.set_pipeline(&self.pipelines.id_depth[d.cull]);
            draw_mesh(&mut pass, &buffers.bind_group, slot, d);
        }
    }

    /// Whole silhouettes of the instances that can leave the image, each in its own window.
    fn silhouette_pass(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        canvas: &wgpu::TextureView,
        plan: &FramePlan,
        buffers: &FrameBuffers,
    ) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("whole silhouettes"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: canvas,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                    store: wgpu::StoreOp::Discard,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        for (n, win) in plan.windows.iter().enumerate() {
            pass.set_pipeline(&self.pipelines.silhouette[win.draw.cull]);
            pass.set_viewport(0.0, 0.0, win.w as f32, win.h as f32, 0.0, 1.0);
            pass.set_scissor_rect(0, 0, win.w, win.h);
            draw_mesh(
                &mut pass,
                &buffers.bind_group,
                plan.draws.len() + n,
                &win.draw,
            );
        }
    }
}

fn draw_mesh(
    pass: &mut wgpu::RenderPass,
    bind_group: &wgpu::BindGroup,
    slot: usize,
    d: &PlannedDraw,
) {
    pass.set_bind_group(0, bind_group, &[(slot as u64 * UNIFORM_STRIDE) as u32]);
    pass.set_vertex_buffer(0, d.mesh.vertices.slice(..));
    pass.set_index_buffer(d.mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
    pass.draw_indexed(0..d.mesh.index_count, 0, 0..1);
}
