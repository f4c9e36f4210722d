//! The geometry passes of `shaders/geometry.wgsl`: pipelines, bind group layout, targets and buffers,
//! created once and reused (targets and buffers are recreated only when a frame needs them larger).

use super::grow_buffer::GrowBuffer;
use super::mesh_cache::{GpuMesh, MeshCache, CULL_MODES};
use super::readback::{copy_texture_rows, padded_bytes_per_row, read_buffers, unpad_rows};
use super::targets::{reversed_z_depth, reversed_z_test, texture_2d};
use super::uniforms::{mat, size_of, slots, GeometryDrawUniform, UNIFORM_STRIDE};
use super::GpuError;
use crate::geometry::Camera;
use crate::render::frame::{
    beyond_near_plane, silhouette_window, BitMask, DrawInstance, FullSilhouette, GeometryFrame,
    SilhouetteWindow,
};
use crate::render::NEAR_MM;
use std::time::Duration;

/// Size of the `Draw` struct of the shader.
const DRAW_SIZE: u64 = size_of::<GeometryDrawUniform>();
const ID_DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rg32Uint;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const CANVAS_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;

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

/// One draw of a frame: which mesh, its uniforms (where its planes live) and its cull mode (an index
/// into [`CULL_MODES`]).
struct PlannedDraw<'a> {
    mesh: &'a GpuMesh,
    uniform: GeometryDrawUniform,
    cull: usize,
}

/// A whole-silhouette draw of instance `k` into the window `(ox, oy, w, h)` around it.
struct WindowDraw<'a> {
    k: usize,
    ox: i64,
    oy: i64,
    w: u32,
    h: u32,
    draw: PlannedDraw<'a>,
}

/// What a frame draws and reads back, planned on the CPU before anything is recorded.
struct FramePlan<'a> {
    width: u32,
    height: u32,
    /// One id/depth draw per instance.
    draws: Vec<PlannedDraw<'a>>,
    /// A whole-silhouette draw for each annotated instance that can leave the image.
    windows: Vec<WindowDraw<'a>>,
    /// Whole silhouettes known without drawing (empty windows).
    fulls: Vec<Option<FullSilhouette>>,
    plane_words: u32,
    canvas_size: (u32, u32),
    bits_bytes: u64,
    depth_bytes: u64,
    instance_depth: bool,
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
    /// One pipeline of each kind per entry of [`CULL_MODES`].
    id_depth_pipeline: [wgpu::RenderPipeline; 3],
    silhouette_pipeline: [wgpu::RenderPipeline; 3],
    layout: wgpu::BindGroupLayout,
    targets: Option<Targets>,
    canvas: Option<(u32, u32, wgpu::TextureView)>,
    uniforms: GrowBuffer,
    bits: GrowBuffer,
    instance_depth: GrowBuffer,
    bind_group: Option<wgpu::BindGroup>,
    staging_image: GrowBuffer,
    staging_bits: GrowBuffer,
    staging_depth: GrowBuffer,
    max_texture: u32,
    max_storage: u64,
}

impl GeometryPass {
    pub fn new(device: &wgpu::Device) -> GeometryPass {
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("geometry.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../../shaders/geometry.wgsl").into()),
        });
        let storage = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only: false },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("geometry bind group layout"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: true,
                        min_binding_size: wgpu::BufferSize::new(DRAW_SIZE),
                    },
                    count: None,
                },
                storage(1),
                storage(2),
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("geometry pipeline layout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let vertex_layout = [Some(wgpu::VertexBufferLayout {
            array_stride: 12,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &[wgpu::VertexAttribute {
                format: wgpu::VertexFormat::Float32x3,
                offset: 0,
                shader_location: 0,
            }],
        })];
        // Both faces for open meshes (inconsistent winding still gives closed silhouettes); closed
        // surfaces seen from outside lose only faces that no pixel's first hit and no silhouette needs:
        // every point a back face covers on screen a front face covers too.
        let primitive = |cull_mode| wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            cull_mode,
            ..Default::default()
        };
        let vertex = wgpu::VertexState {
            module: &shader,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &vertex_layout,
        };
        // The id/depth pass (reversed-Z test, earlier instance wins exact ties) and the silhouette-only
        // pass (no depth, no colour writes: only the fragment shader's bits).
        let pipeline = |label, entry, target: wgpu::ColorTargetState, depth, cull| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&pipeline_layout),
                vertex: vertex.clone(),
                primitive: primitive(cull),
                depth_stencil: depth,
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    targets: &[Some(target)],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let target = |format, write_mask| wgpu::ColorTargetState {
            format,
            blend: None,
            write_mask,
        };
        let id_depth_pipeline = |cull| {
            pipeline(
                "id + depth + silhouettes",
                "fs_id_depth",
                target(ID_DEPTH_FORMAT, wgpu::ColorWrites::ALL),
                Some(reversed_z_test(DEPTH_FORMAT)),
                cull,
            )
        };
        let silhouette_pipeline = |cull| {
            pipeline(
                "whole silhouettes",
                "fs_silhouette",
                target(CANVAS_FORMAT, wgpu::ColorWrites::empty()),
                None,
                cull,
            )
        };
        let storage_usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
        GeometryPass {
            id_depth_pipeline: CULL_MODES.map(id_depth_pipeline),
            silhouette_pipeline: CULL_MODES.map(silhouette_pipeline),
            layout,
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
            max_texture: device.limits().max_texture_dimension_2d,
            max_storage: device
                .limits()
                .max_storage_buffer_binding_size
                .min(device.limits().max_buffer_size),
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
        let plan = self.plan(gpu.adapter, meshes, camera, instances, options)?;
        // Buffer creation and recording both fall under the scopes.
        let scopes = ErrorScopes {
            oom: gpu.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory),
            validation: gpu.device.push_error_scope(wgpu::ErrorFilter::Validation),
        };
        let buffers = self.buffers(gpu, &plan);
        let bytes = self.record_and_read(gpu, &plan, &buffers, scopes, instances.len())?;
        Ok(assemble_frame(plan, &bytes))
    }

    /// Plans the draws of a frame: one id/depth draw per instance, plus a whole-silhouette draw for
    /// those that can leave the image. Bit planes: first the in-image ones, then one per window.
    fn plan<'m>(
        &self,
        adapter: &str,
        meshes: &'m MeshCache,
        camera: &Camera,
        instances: &[DrawInstance],
        options: GeometryOptions,
    ) -> Result<FramePlan<'m>, GpuError> {
        let (w, h) = (camera.width, camera.height);
        if w == 0 || h == 0 || 3 * w.max(h) > self.max_texture {
            return Err(GpuError::InvalidRequest(format!(
                "image size {w}x{h}: each side must be at least 1 and at most {} (a third of the adapter's \
                 largest texture, for the whole-silhouette canvas)",
                self.max_texture / 3
            )));
        }
        if instances.len() >= u32::MAX as usize / 2 {
            return Err(GpuError::InvalidRequest("too many instances".into()));
        }
        let plane_words = BitMask::word_count(w, h) as u32;
        let image_clip = camera.clip_from_camera(0, 0, w, h, NEAR_MM);
        let mut plan = FramePlan {
            width: w,
            height: h,
            draws: Vec::with_capacity(instances.len()),
            windows: Vec::new(),
            fulls: vec![None; instances.len()],
            plane_words,
            canvas_size: (1, 1),
            bits_bytes: 0,
            depth_bytes: 4,
            instance_depth: options.instance_depth,
        };
        let mut words = plane_words as u64 * instances.len() as u64;
        for (k, inst) in instances.iter().enumerate() {
            let mesh = meshes.get(inst.mesh).ok_or_else(|| {
                GpuError::InvalidRequest(format!(
                    "instance {k} uses mesh {} which was not uploaded",
                    inst.mesh
                ))
            })?;
            let model = inst.pose.to_mat4();
            let cull = mesh.cull_index(
                inst.pose.r.determinant() < 0.0,
                beyond_near_plane(&inst.pose, mesh.bbox.0, mesh.bbox.1, NEAR_MM),
            );
            let depth_plane = if options.instance_depth {
                (k as u64 * w as u64 * h as u64) as u32
            } else {
                u32::MAX
            };
            plan.draws.push(PlannedDraw {
                mesh,
                uniform: GeometryDrawUniform {
                    clip_from_model: mat((image_clip * model).as_mat4()),
                    canvas_width: w,
                    plane_word: (plane_words as u64 * k as u64) as u32,
                    id: k as u32 + 1,
                    depth_plane,
                },
                cull,
            });
            let window = if options.annotated.is_some_and(|n| k >= n) {
                SilhouetteWindow::InsideImage
            } else {
                silhouette_window(camera, &inst.pose, mesh.bbox.0, mesh.bbox.1, NEAR_MM)
            };
            match window {
                SilhouetteWindow::InsideImage => {}
                SilhouetteWindow::Empty => {
                    plan.fulls[k] = Some(FullSilhouette {
                        px_count: 0,
                        bbox: None,
                    })
                }
                SilhouetteWindow::Window {
                    ox,
                    oy,
                    w: ww,
                    h: wh,
                } => {
                    let clip = camera.clip_from_camera(ox, oy, ww, wh, NEAR_MM);
                    let uniform = GeometryDrawUniform {
                        clip_from_model: mat((clip * model).as_mat4()),
                        canvas_width: ww,
                        plane_word: words as u32,
                        id: k as u32 + 1,
                        depth_plane: u32::MAX,
                    };
                    plan.windows.push(WindowDraw {
                        k,
                        ox,
                        oy,
                        w: ww,
                        h: wh,
                        draw: PlannedDraw {
                            mesh,
                            uniform,
                            cull,
                        },
                    });
                    words += BitMask::word_count(ww, wh) as u64;
                    plan.canvas_size = (plan.canvas_size.0.max(ww), plan.canvas_size.1.max(wh));
                }
            }
        }
        if words > u32::MAX as u64 / 2 {
            return Err(GpuError::InvalidRequest(format!(
                "{} instances at {w}x{h} need too many silhouette words",
                instances.len()
            )));
        }
        plan.bits_bytes = words * 4;
        if options.instance_depth {
            plan.depth_bytes = instances.len() as u64 * w as u64 * h as u64 * 4;
        }
        for (what, bytes) in [
            ("silhouette planes", plan.bits_bytes),
            ("per-instance depth", plan.depth_bytes),
        ] {
            if bytes > self.max_storage {
                return Err(GpuError::InvalidRequest(format!(
                    "{} instances at {w}x{h} need {bytes} bytes of {what}; {adapter} allows {} per buffer \
                     (render fewer instances per frame or smaller images)",
                    instances.len(),
                    self.max_storage
                )));
            }
        }
        Ok(plan)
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
                layout: &self.layout,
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
            pass.set_pipeline(&self.id_depth_pipeline[d.cull]);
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
            pass.set_pipeline(&self.silhouette_pipeline[win.draw.cull]);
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

/// The frame from the read-back bytes (the unpadded id/depth image, the bit planes, the per-instance
/// depth planes).
fn assemble_frame(plan: FramePlan, bytes: &[Vec<u8>]) -> GeometryFrame {
    let (w, h) = (plan.width, plan.height);
    let n_px = w as usize * h as usize;
    let mut ids = Vec::with_capacity(n_px);
    let mut depth = Vec::with_capacity(n_px);
    for px in bytes[0].chunks_exact(8) {
        let id = u32::from_le_bytes(px[0..4].try_into().expect("4 bytes"));
        ids.push(id);
        depth.push(if id == 0 {
            0.0
        } else {
            f32::from_bits(u32::from_le_bytes(px[4..8].try_into().expect("4 bytes")))
        });
    }
    let all_words: Vec<u32> = bytes[1]
        .chunks_exact(4)
        .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")))
        .collect();
    let plane = |start: usize, ww: u32, wh: u32| {
        let n = BitMask::word_count(ww, wh);
        BitMask::from_words(ww, wh, all_words[start..start + n].to_vec()).expect("sized")
    };
    let masks: Vec<BitMask> = (0..plan.draws.len())
        .map(|k| plane(k * plan.plane_words as usize, w, h))
        .collect();
    let mut fulls = plan.fulls;
    for win in &plan.windows {
        let m = plane(win.draw.uniform.plane_word as usize, win.w, win.h);
        fulls[win.k] = Some(FullSilhouette {
            px_count: m.count(),
            bbox: m.bbox(win.ox, win.oy),
        });
    }
    let full = fulls
        .into_iter()
        .zip(&masks)
        .map(|(f, m)| {
            f.unwrap_or_else(|| FullSilhouette {
                px_count: m.count(),
                bbox: m.bbox(0, 0),
            })
        })
        .collect();
    let instance_depth = plan.instance_depth.then(|| {
        bytes[2]
            .chunks_exact(4)
            .map(|b| {
                let inv = u32::from_le_bytes(b.try_into().expect("4 bytes"));
                if inv == 0 {
                    0.0
                } else {
                    f32::from_bits(!inv)
                }
            })
            .collect::<Vec<f32>>()
            .chunks_exact(n_px)
            .map(|c| c.to_vec())
            .collect()
    });
    GeometryFrame {
        width: w,
        height: h,
        ids,
        depth,
        masks,
        full,
        instance_depth,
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
