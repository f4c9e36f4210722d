//! The directional lights' shadow maps (`vs_shadow` of `shaders/shadow.wgsl`): one layer of a depth
//! texture array per key light, rendered once per scene with every caster, orthographic over the scene
//! ([`super::light_packing::directional_lights`]), and sampled by `pbr.wgsl` (group 0, binding 1).

use super::appearance_pipelines::{DEPTH_FORMAT, POSITIONS};
use super::mesh_cache::GpuMesh;
use super::targets::{depth_only_pass, layer_view};
use super::uniform_slots::UniformSlots;
use super::uniforms::{mat, size_of, slots, ShadowDrawUniform, LIGHTS, UNIFORM_STRIDE};
use glam::Mat4;

/// Side of each shadow map (texels).
pub(super) const SHADOW_SIZE: u32 = 2048;
const SHADOW_DRAW_SIZE: u64 = size_of::<ShadowDrawUniform>();

/// The shadow maps of up to [`LIGHTS`] directional lights, their pipeline and uniforms.
pub(super) struct ShadowPass {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    draws: UniformSlots,
    /// One layer per light.
    pub(super) texture: wgpu::Texture,
}

impl ShadowPass {
    /// The pipeline of `shader` (`shadow.wgsl`), its layout and the shadow-map array.
    pub(super) fn new(device: &wgpu::Device, shader: &wgpu::ShaderModule) -> ShadowPass {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow draw"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: wgpu::BufferSize::new(SHADOW_DRAW_SIZE),
                },
                count: None,
            }],
        });
        let pipeline = shadow_pipeline(device, &layout, shader, &[Some(POSITIONS)]);
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("shadow maps"),
            size: wgpu::Extent3d {
                width: SHADOW_SIZE,
                height: SHADOW_SIZE,
                depth_or_array_layers: LIGHTS as u32,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        ShadowPass {
            pipeline,
            layout,
            draws: UniformSlots::new(SHADOW_DRAW_SIZE),
            texture,
        }
    }

    /// Renders layer `k` for each light's `light_clip[k]` (clip from world) with `casters` (world from
    /// model, mesh).
    pub(super) fn render(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        light_clip: &[Mat4],
        casters: &[(Mat4, &GpuMesh)],
    ) {
        let uniforms: Vec<ShadowDrawUniform> = light_clip
            .iter()
            .flat_map(|clip| {
                casters.iter().map(|(world, _)| ShadowDrawUniform {
                    light_clip_from_model: mat(*clip * *world),
                })
            })
            .collect();
        let group = self
            .draws
            .write(device, queue, &self.layout, &slots(&uniforms));
        let mut encoder = device.create_command_encoder(&Default::default());
        for k in 0..light_clip.len() {
            let view = layer_view(&self.texture, k as u32);
            let mut pass = depth_only_pass(&mut encoder, "shadow map", &view);
            pass.set_pipeline(&self.pipeline);
            for (i, (_, m)) in casters.iter().enumerate() {
                let slot = (k * casters.len() + i) as u64;
                pass.set_bind_group(0, &group, &[(slot * UNIFORM_STRIDE) as u32]);
                pass.set_vertex_buffer(0, m.vertices.slice(..));
                pass.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..m.index_count, 0, 0..1);
            }
        }
        queue.submit([encoder.finish()]);
    }
}

/// The shadow-map pipeline: positions only, depth with a slope-scaled bias, no colour.
fn shadow_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    shadow_shader: &wgpu::ShaderModule,
    buffers: &[Option<wgpu::VertexBufferLayout>],
) -> wgpu::RenderPipeline {
    let shadow_pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some("shadow"),
        bind_group_layouts: &[Some(layout)],
        immediate_size: 0,
    });
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("shadow map"),
        layout: Some(&shadow_pl),
        vertex: wgpu::VertexState {
            module: shadow_shader,
            entry_point: Some("vs_shadow"),
            compilation_options: Default::default(),
            buffers,
        },
        primitive: wgpu::PrimitiveState {
            cull_mode: None,
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::LessEqual),
            stencil: Default::default(),
            bias: wgpu::DepthBiasState {
                constant: 2,
                slope_scale: 2.0,
                clamp: 0.0,
            },
        }),
        multisample: Default::default(),
        fragment: None,
        multiview_mask: None,
        cache: None,
    })
}
