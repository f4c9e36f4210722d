//! The geometry passes of `shaders/geometry.wgsl`: pipelines, bind group layout, targets and buffers,
//! created once and reused (targets and buffers are recreated only when a frame needs them larger).

use super::mesh_cache::{GpuMesh, MeshCache};
use super::readback::{
    copy_texture_rows, padded_bytes_per_row, read_buffers, unpad_rows, StagingBuffer,
};
use super::targets::texture_2d;
use super::GpuError;
use crate::geometry::Camera;
use crate::render::frame::{
    silhouette_window, BitMask, DrawInstance, FullSilhouette, GeometryFrame, SilhouetteWindow,
};
use std::time::Duration;

/// Near plane (mm) of the geometry passes; surfaces closer than this are clipped.
pub const NEAR_MM: f64 = 1.0;
/// Stride of the per-draw uniforms (WebGPU's largest `min_uniform_buffer_offset_alignment`).
const DRAW_STRIDE: u64 = 256;
/// Size of the `Draw` struct of the shader.
const DRAW_SIZE: u64 = 80;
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

/// A storage buffer that grows on demand.
struct GrowBuffer {
    label: &'static str,
    usage: wgpu::BufferUsages,
    buffer: Option<wgpu::Buffer>,
}

impl GrowBuffer {
    fn get(&mut self, device: &wgpu::Device, size: u64) -> (&wgpu::Buffer, bool) {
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

/// One draw of a frame: which mesh, where its uniforms and planes live.
struct PlannedDraw<'a> {
    mesh: &'a GpuMesh,
    clip_from_model: [f32; 16],
    canvas_width: u32,
    plane_word: u32,
    id: u32,
    depth_plane: u32,
}

/// The geometry pipelines and their reusable resources.
pub struct GeometryPass {
    id_depth_pipeline: wgpu::RenderPipeline,
    silhouette_pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    targets: Option<Targets>,
    canvas: Option<(u32, u32, wgpu::TextureView)>,
    uniforms: GrowBuffer,
    bits: GrowBuffer,
    instance_depth: GrowBuffer,
    bind_group: Option<wgpu::BindGroup>,
    staging_image: StagingBuffer,
    staging_bits: StagingBuffer,
    staging_depth: StagingBuffer,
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
        let primitive = wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            // Both faces: meshes with inconsistent winding still give closed silhouettes.
            cull_mode: None,
            ..Default::default()
        };
        let vertex = wgpu::VertexState {
            module: &shader,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &vertex_layout,
        };
        let id_depth_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("id + depth + silhouettes"),
            layout: Some(&pipeline_layout),
            vertex: vertex.clone(),
            primitive,
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                // Reversed Z: larger is nearer; strict, so the earlier (lower) instance wins exact ties.
                depth_compare: Some(wgpu::CompareFunction::Greater),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_id_depth"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: ID_DEPTH_FORMAT,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let silhouette_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("whole silhouettes"),
            layout: Some(&pipeline_layout),
            vertex,
            primitive,
            depth_stencil: None,
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_silhouette"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format: CANVAS_FORMAT,
                    blend: None,
                    write_mask: wgpu::ColorWrites::empty(),
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let storage_usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
        GeometryPass {
            id_depth_pipeline,
            silhouette_pipeline,
            layout,
            targets: None,
            canvas: None,
            uniforms: GrowBuffer {
                label: "per-draw uniforms",
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                buffer: None,
            },
            bits: GrowBuffer {
                label: "silhouette bits",
                usage: storage_usage | wgpu::BufferUsages::COPY_DST,
                buffer: None,
            },
            instance_depth: GrowBuffer {
                label: "instance depth",
                usage: storage_usage | wgpu::BufferUsages::COPY_DST,
                buffer: None,
            },
            bind_group: None,
            staging_image: StagingBuffer::new("id/depth readback"),
            staging_bits: StagingBuffer::new("silhouette readback"),
            staging_depth: StagingBuffer::new("instance depth readback"),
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
        let FrameContext {
            device,
            queue,
            timeout,
            adapter,
        } = *gpu;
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

        // Plan: one id/depth draw per instance, plus a whole-silhouette draw for those that can leave the
        // image. Bit planes: first the in-image ones, then one per window.
        let mut draws = Vec::with_capacity(instances.len());
        let mut windows = Vec::new();
        let mut words = plane_words as u64 * instances.len() as u64;
        let mut canvas_size = (1u32, 1u32);
        let mut fulls = vec![None; instances.len()];
        for (k, inst) in instances.iter().enumerate() {
            let mesh = meshes.get(inst.mesh).ok_or_else(|| {
                GpuError::InvalidRequest(format!(
                    "instance {k} uses mesh {} which was not uploaded",
                    inst.mesh
                ))
            })?;
            let model = inst.pose.to_mat4();
            draws.push(PlannedDraw {
                mesh,
                clip_from_model: (image_clip * model).as_mat4().to_cols_array(),
                canvas_width: w,
                plane_word: (plane_words as u64 * k as u64) as u32,
                id: k as u32 + 1,
                depth_plane: if options.instance_depth {
                    (k as u64 * w as u64 * h as u64) as u32
                } else {
                    u32::MAX
                },
            });
            let window = if options.annotated.is_some_and(|n| k >= n) {
                SilhouetteWindow::InsideImage
            } else {
                silhouette_window(camera, &inst.pose, mesh.bbox.0, mesh.bbox.1, NEAR_MM)
            };
            match window {
                SilhouetteWindow::InsideImage => {}
                SilhouetteWindow::Empty => {
                    fulls[k] = Some(FullSilhouette {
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
                    windows.push((
                        k,
                        ox,
                        oy,
                        ww,
                        wh,
                        PlannedDraw {
                            mesh,
                            clip_from_model: (clip * model).as_mat4().to_cols_array(),
                            canvas_width: ww,
                            plane_word: words as u32,
                            id: k as u32 + 1,
                            depth_plane: u32::MAX,
                        },
                    ));
                    words += BitMask::word_count(ww, wh) as u64;
                    canvas_size = (canvas_size.0.max(ww), canvas_size.1.max(wh));
                }
            }
        }
        if words > u32::MAX as u64 / 2 {
            return Err(GpuError::InvalidRequest(format!(
                "{} instances at {w}x{h} need too many silhouette words",
                instances.len()
            )));
        }
        let bits_bytes = words * 4;
        let depth_bytes = if options.instance_depth {
            instances.len() as u64 * w as u64 * h as u64 * 4
        } else {
            4
        };
        for (what, bytes) in [
            ("silhouette planes", bits_bytes),
            ("per-instance depth", depth_bytes),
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

        // Uniforms, one 256-byte slot per draw.
        let n_draws = draws.len() + windows.len();
        let mut uniform_bytes = vec![0u8; (n_draws.max(1) as u64 * DRAW_STRIDE) as usize];
        for (slot, d) in draws.iter().chain(windows.iter().map(|w| &w.5)).enumerate() {
            let o = slot * DRAW_STRIDE as usize;
            for (e, v) in d.clip_from_model.iter().enumerate() {
                uniform_bytes[o + 4 * e..o + 4 * e + 4].copy_from_slice(&v.to_le_bytes());
            }
            for (e, v) in [d.canvas_width, d.plane_word, d.id, d.depth_plane]
                .iter()
                .enumerate()
            {
                let at = o + 64 + 4 * e;
                uniform_bytes[at..at + 4].copy_from_slice(&v.to_le_bytes());
            }
        }

        let oom_scope = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation_scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let (uniforms, g1) = self.uniforms.get(device, uniform_bytes.len() as u64);
        let uniforms = uniforms.clone();
        let (bits, g2) = self.bits.get(device, bits_bytes);
        let bits = bits.clone();
        let (inst_depth, g3) = self.instance_depth.get(device, depth_bytes);
        let inst_depth = inst_depth.clone();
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
                        resource: inst_depth.as_entire_binding(),
                    },
                ],
            }));
        }
        queue.write_buffer(&uniforms, 0, &uniform_bytes);
        let canvas = if windows.is_empty() {
            None
        } else {
            Some(self.canvas(device, canvas_size.0, canvas_size.1).clone())
        };
        let targets = self.targets(device, w, h);
        let (id_depth_view, depth_view) = (targets.id_depth.clone(), targets.depth.clone());
        let id_depth_texture = targets.id_depth_texture.clone();
        let bind_group = self.bind_group.clone().expect("created above");

        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("geometry frame"),
        });
        encoder.clear_buffer(&bits, 0, Some(bits_bytes.next_multiple_of(4)));
        if options.instance_depth {
            encoder.clear_buffer(&inst_depth, 0, Some(depth_bytes));
        }
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("id + depth"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &id_depth_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &depth_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(0.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.id_depth_pipeline);
            for (slot, d) in draws.iter().enumerate() {
                draw_mesh(&mut pass, &bind_group, slot, d);
            }
        }
        if let Some(canvas) = &canvas {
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
            pass.set_pipeline(&self.silhouette_pipeline);
            for (n, (_, _, _, ww, wh, d)) in windows.iter().enumerate() {
                pass.set_viewport(0.0, 0.0, *ww as f32, *wh as f32, 0.0, 1.0);
                pass.set_scissor_rect(0, 0, *ww, *wh);
                draw_mesh(&mut pass, &bind_group, draws.len() + n, d);
            }
        }
        let pitch = padded_bytes_per_row(w, 8);
        let image_bytes = pitch as u64 * h as u64;
        let staging_image = self.staging_image.get(device, image_bytes).clone();
        let staging_bits = self.staging_bits.get(device, bits_bytes).clone();
        let staging_depth = self.staging_depth.get(device, depth_bytes).clone();
        copy_texture_rows(&mut encoder, &id_depth_texture, &staging_image, w, h, pitch);
        let bits_copy = bits_bytes.next_multiple_of(4);
        encoder.copy_buffer_to_buffer(&bits, 0, &staging_bits, 0, Some(bits_copy));
        if options.instance_depth {
            encoder.copy_buffer_to_buffer(&inst_depth, 0, &staging_depth, 0, Some(depth_bytes));
        }
        queue.submit([encoder.finish()]);
        let validation = pollster::block_on(validation_scope.pop());
        let oom = pollster::block_on(oom_scope.pop());
        if let Some(e) = oom {
            return Err(GpuError::OutOfMemory {
                adapter: adapter.to_string(),
                during: format!(
                    "rendering a {w}x{h} frame of {} instances: {e}",
                    instances.len()
                ),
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
        if options.instance_depth {
            reads.push((&staging_depth, depth_bytes));
        }
        let bytes = read_buffers(device, &reads, timeout, adapter)?;

        // CPU assembly.
        let image = unpad_rows(&bytes[0], w as usize * 8, pitch as usize, h as usize);
        let n_px = w as usize * h as usize;
        let mut ids = Vec::with_capacity(n_px);
        let mut depth = Vec::with_capacity(n_px);
        for px in image.chunks_exact(8) {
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
        let masks: Vec<BitMask> = (0..instances.len())
            .map(|k| plane(k * plane_words as usize, w, h))
            .collect();
        for (k, ox, oy, ww, wh, d) in &windows {
            let m = plane(d.plane_word as usize, *ww, *wh);
            fulls[*k] = Some(FullSilhouette {
                px_count: m.count(),
                bbox: m.bbox(*ox, *oy),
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
        let instance_depth = options.instance_depth.then(|| {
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
        Ok(GeometryFrame {
            width: w,
            height: h,
            ids,
            depth,
            masks,
            full,
            instance_depth,
        })
    }
}

fn draw_mesh(
    pass: &mut wgpu::RenderPass,
    bind_group: &wgpu::BindGroup,
    slot: usize,
    d: &PlannedDraw,
) {
    pass.set_bind_group(0, bind_group, &[(slot as u64 * DRAW_STRIDE) as u32]);
    pass.set_vertex_buffer(0, d.mesh.vertices.slice(..));
    pass.set_index_buffer(d.mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
    pass.draw_indexed(0..d.mesh.index_count, 0, 0..1);
}
