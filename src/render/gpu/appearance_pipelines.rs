//! The render pipelines of the appearance pass (`shaders/pbr.wgsl`): PBR shading with each of the three
//! cull modes, and the background; the shader modules, formats and vertex layouts they are built with.

use super::appearance_layouts::Layouts;
use super::mesh_cache::{ATTRIBUTE_STRIDE, CULL_MODES};
use super::targets::reversed_z_test;

/// MSAA samples of the appearance targets.
pub(super) const SAMPLES: u32 = 4;
pub(super) const COLOUR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
pub(super) const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Vertex buffer 0 of every pass: positions only (`vec3<f32>` at location 0).
pub(super) const POSITIONS: wgpu::VertexBufferLayout<'static> = wgpu::VertexBufferLayout {
    array_stride: 12,
    step_mode: wgpu::VertexStepMode::Vertex,
    attributes: &[wgpu::VertexAttribute {
        format: wgpu::VertexFormat::Float32x3,
        offset: 0,
        shader_location: 0,
    }],
};

/// The render pipelines: PBR with three cull modes and the background; and `shadow.wgsl`.
pub(super) struct Pipelines {
    pub(super) main: [wgpu::RenderPipeline; 3],
    pub(super) background: wgpu::RenderPipeline,
    /// `shadow.wgsl`, for the directional shadow maps and the point lights' cube maps.
    pub(super) shadow_shader: wgpu::ShaderModule,
}

impl Pipelines {
    pub(super) fn new(device: &wgpu::Device, layouts: &Layouts) -> Pipelines {
        let pbr = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("pbr.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../../shaders/pbr.wgsl").into()),
        });
        let shadow_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("shadow.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../../shaders/shadow.wgsl").into()),
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("pbr"),
            bind_group_layouts: &[
                Some(&layouts.frame),
                Some(&layouts.draw),
                Some(&layouts.texture),
            ],
            immediate_size: 0,
        });
        let attrs_rest = [
            wgpu::VertexAttribute {
                format: wgpu::VertexFormat::Float32x3,
                offset: 0,
                shader_location: 1,
            },
            wgpu::VertexAttribute {
                format: wgpu::VertexFormat::Float32x4,
                offset: 12,
                shader_location: 2,
            },
            wgpu::VertexAttribute {
                format: wgpu::VertexFormat::Float32x2,
                offset: 28,
                shader_location: 3,
            },
        ];
        let buffers = [
            Some(POSITIONS),
            Some(wgpu::VertexBufferLayout {
                array_stride: ATTRIBUTE_STRIDE,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &attrs_rest,
            }),
        ];
        let ms = wgpu::MultisampleState {
            count: SAMPLES,
            mask: !0,
            alpha_to_coverage_enabled: false,
        };
        let colour_target = [Some(wgpu::ColorTargetState {
            format: COLOUR_FORMAT,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })];
        let main_with = |cull_mode| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("pbr"),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &pbr,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &buffers,
                },
                primitive: wgpu::PrimitiveState {
                    cull_mode,
                    ..Default::default()
                },
                depth_stencil: Some(reversed_z_test(DEPTH_FORMAT)),
                multisample: ms,
                fragment: Some(wgpu::FragmentState {
                    module: &pbr,
                    entry_point: Some("fs_main"),
                    compilation_options: Default::default(),
                    targets: &colour_target,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let main = CULL_MODES.map(main_with);
        let background = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("background"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &pbr,
                entry_point: Some("vs_background"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: Default::default(),
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(false),
                // Drawn last at depth 0 (infinitely far): only where nothing was drawn, so the early
                // depth test skips the background's shading under the objects and the plane.
                depth_compare: Some(wgpu::CompareFunction::GreaterEqual),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: ms,
            fragment: Some(wgpu::FragmentState {
                module: &pbr,
                entry_point: Some("fs_background"),
                compilation_options: Default::default(),
                targets: &colour_target,
            }),
            multiview_mask: None,
            cache: None,
        });
        Pipelines {
            main,
            background,
            shadow_shader,
        }
    }
}
