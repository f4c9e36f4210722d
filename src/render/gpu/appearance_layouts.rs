//! The bind group layouts of `shaders/pbr.wgsl`: group 0 (the frame uniform, shadow maps, environment),
//! group 1 (the per-draw uniform) and group 2 (the material textures).

use super::uniforms::{size_of, DrawUniform, FrameUniform};

/// Bytes of the frame uniform (group 0, binding 0).
pub(super) const FRAME_SIZE: u64 = size_of::<FrameUniform>();
/// Bytes of one per-draw uniform (group 1).
pub(super) const DRAW_SIZE: u64 = size_of::<DrawUniform>();

/// The bind group layouts of the appearance pass.
pub(super) struct Layouts {
    /// Group 0 of `pbr.wgsl`: the frame uniform, shadow maps and the prefiltered environment.
    pub(super) frame: wgpu::BindGroupLayout,
    /// Group 1: the per-draw uniform (dynamic offset).
    pub(super) draw: wgpu::BindGroupLayout,
    /// Group 2: the material textures
    /// ([`MaterialTextures::layout`](super::material_textures::MaterialTextures::layout)).
    pub(super) texture: wgpu::BindGroupLayout,
}

impl Layouts {
    pub(super) fn new(device: &wgpu::Device, texture: &wgpu::BindGroupLayout) -> Layouts {
        let uniform = |binding, dynamic, size, vis| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: vis,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: dynamic,
                min_binding_size: wgpu::BufferSize::new(size),
            },
            count: None,
        };
        let vf = wgpu::ShaderStages::VERTEX_FRAGMENT;
        let frag = wgpu::ShaderStages::FRAGMENT;
        let cube = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: frag,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Depth,
                view_dimension: wgpu::TextureViewDimension::Cube,
                multisampled: false,
            },
            count: None,
        };
        let frame_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("pbr frame"),
            entries: &[
                uniform(0, false, FRAME_SIZE, vf),
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: frag,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Depth,
                        view_dimension: wgpu::TextureViewDimension::D2Array,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: frag,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison),
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 3,
                    visibility: frag,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2Array,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 4,
                    visibility: frag,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 5,
                    visibility: frag,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                cube(6),
                cube(7),
            ],
        });
        let draw_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("pbr draw"),
            entries: &[uniform(0, true, DRAW_SIZE, vf)],
        });
        Layouts {
            frame: frame_layout,
            draw: draw_layout,
            texture: texture.clone(),
        }
    }
}
