//! The render pipelines of `shaders/geometry.wgsl` and their bind group layout: the id/depth pass and the
//! whole-silhouette pass, each with the three cull modes of [`CULL_MODES`].

use super::mesh_cache::CULL_MODES;
use super::targets::reversed_z_test;
use super::uniforms::{size_of, GeometryDrawUniform};

/// Size of the `Draw` struct of the shader.
pub(super) const DRAW_SIZE: u64 = size_of::<GeometryDrawUniform>();
pub(super) const ID_DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rg32Uint;
pub(super) const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
pub(super) const CANVAS_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;

/// The geometry pipelines and the layout of their one bind group (the per-draw uniform at a dynamic
/// offset, the silhouette bit planes, the per-instance depth planes).
pub(super) struct GeometryPipelines {
    /// One pipeline of each kind per entry of [`CULL_MODES`].
    pub(super) id_depth: [wgpu::RenderPipeline; 3],
    pub(super) silhouette: [wgpu::RenderPipeline; 3],
    pub(super) layout: wgpu::BindGroupLayout,
}

impl GeometryPipelines {
    pub(super) fn new(device: &wgpu::Device) -> GeometryPipelines {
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
        GeometryPipelines {
            id_depth: CULL_MODES.map(id_depth_pipeline),
            silhouette: CULL_MODES.map(silhouette_pipeline),
            layout,
        }
    }
}
