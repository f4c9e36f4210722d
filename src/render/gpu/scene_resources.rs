//! The per-scene resources of `shaders/pbr.wgsl`'s group 0: the frame uniform buffer, the prefiltered
//! environment, the environment map seen as the background, the samplers, and the bind group that
//! holds them with the shadow maps ([`super::shadow_pass`]) and the point lights' cube maps
//! ([`super::point_shadow`]).

use super::appearance_layouts::FRAME_SIZE;
use super::targets::mipmapped_texture;
use crate::render::environment::{EnvironmentLighting, HalfImage, ENV_HEIGHT, ENV_WIDTH, LEVELS};
use crate::render::lighting::SceneLighting;
use std::sync::Arc;

/// The frame's uniform buffer, the environment textures and group 0 of `pbr.wgsl`.
pub(super) struct SceneResources {
    pub(super) frame_buffer: wgpu::Buffer,
    env_texture: wgpu::Texture,
    frame_layout: wgpu::BindGroupLayout,
    pub(super) frame_group: wgpu::BindGroup,
    /// The environment map seen as the background (a 1x1 black texture until a map is used), the
    /// lighting it was uploaded from, and its mip levels.
    env_background: (wgpu::Texture, Option<Arc<EnvironmentLighting>>, u32),
    /// Bound in group 0 beside this struct's own textures.
    shadow_texture: wgpu::Texture,
    point_views: Vec<wgpu::TextureView>,
}

impl SceneResources {
    pub(super) fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        frame_layout: wgpu::BindGroupLayout,
        shadow_texture: &wgpu::Texture,
        point_views: &[wgpu::TextureView],
    ) -> SceneResources {
        let env_background = half_texture(
            device,
            queue,
            &[HalfImage {
                width: 1,
                height: 1,
                data: vec![0; 8],
            }],
        );
        let frame_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("pbr frame uniforms"),
            size: FRAME_SIZE,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let env_texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("prefiltered environment"),
            size: wgpu::Extent3d {
                width: ENV_WIDTH,
                height: ENV_HEIGHT,
                depth_or_array_layers: LEVELS as u32,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba16Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        let frame_group = Self::frame_group(
            device,
            &frame_layout,
            &frame_buffer,
            shadow_texture,
            &env_texture,
            &env_background,
            point_views,
        );
        SceneResources {
            frame_buffer,
            env_texture,
            frame_layout,
            frame_group,
            env_background: (env_background, None, 1),
            shadow_texture: shadow_texture.clone(),
            point_views: point_views.to_vec(),
        }
    }

    /// The mip levels of the background environment map.
    pub(super) fn background_levels(&self) -> u32 {
        self.env_background.2
    }

    /// Uploads the prefiltered environment (the map's, or the procedural sky's computed now) and binds
    /// a map's background; returns the irradiance SH.
    pub(super) fn upload_environment(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        lighting: &SceneLighting,
    ) -> [[f32; 3]; 9] {
        let sky_lighting;
        let env = match &lighting.environment {
            Some(e) => {
                self.use_env_background(device, queue, e);
                e.as_ref()
            }
            None => {
                sky_lighting = EnvironmentLighting::from_sky(&lighting.sky);
                &sky_lighting
            }
        };
        queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &self.env_texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            &env.prefiltered,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(8 * ENV_WIDTH),
                rows_per_image: Some(ENV_HEIGHT),
            },
            wgpu::Extent3d {
                width: ENV_WIDTH,
                height: ENV_HEIGHT,
                depth_or_array_layers: LEVELS as u32,
            },
        );
        env.sh
    }

    /// Uploads `env`'s background (when it is not the one uploaded last) and binds it.
    fn use_env_background(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        env: &Arc<EnvironmentLighting>,
    ) {
        if self
            .env_background
            .1
            .as_ref()
            .is_some_and(|e| Arc::ptr_eq(e, env))
        {
            return;
        }
        let Some(mips) = &env.background else {
            return;
        };
        let texture = half_texture(device, queue, mips);
        self.frame_group = Self::frame_group(
            device,
            &self.frame_layout,
            &self.frame_buffer,
            &self.shadow_texture,
            &self.env_texture,
            &texture,
            &self.point_views,
        );
        self.env_background = (texture, Some(env.clone()), mips.len() as u32);
    }

    /// Group 0 of `pbr.wgsl`: the frame uniform, shadow maps, prefiltered environment and the
    /// environment's background, with their samplers.
    fn frame_group(
        device: &wgpu::Device,
        layout: &wgpu::BindGroupLayout,
        frame_buffer: &wgpu::Buffer,
        shadow_texture: &wgpu::Texture,
        env_texture: &wgpu::Texture,
        env_background: &wgpu::Texture,
        point_views: &[wgpu::TextureView],
    ) -> wgpu::BindGroup {
        let compare = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shadow compare"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            compare: Some(wgpu::CompareFunction::LessEqual),
            ..Default::default()
        });
        let env_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("environment"),
            address_mode_u: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let array = |t: &wgpu::Texture| {
            t.create_view(&wgpu::TextureViewDescriptor {
                dimension: Some(wgpu::TextureViewDimension::D2Array),
                ..Default::default()
            })
        };
        let (shadow_view, env_view) = (array(shadow_texture), array(env_texture));
        let background_view = env_background.create_view(&Default::default());
        let entries = [
            wgpu::BindGroupEntry {
                binding: 0,
                resource: frame_buffer.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::TextureView(&shadow_view),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::Sampler(&compare),
            },
            wgpu::BindGroupEntry {
                binding: 3,
                resource: wgpu::BindingResource::TextureView(&env_view),
            },
            wgpu::BindGroupEntry {
                binding: 4,
                resource: wgpu::BindingResource::Sampler(&env_sampler),
            },
            wgpu::BindGroupEntry {
                binding: 5,
                resource: wgpu::BindingResource::TextureView(&background_view),
            },
            wgpu::BindGroupEntry {
                binding: 6,
                resource: wgpu::BindingResource::TextureView(&point_views[0]),
            },
            wgpu::BindGroupEntry {
                binding: 7,
                resource: wgpu::BindingResource::TextureView(&point_views[1]),
            },
        ];
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("pbr frame"),
            layout,
            entries: &entries,
        })
    }
}

/// An RGBA16F texture with the mip chain `mips` (level 0 first).
fn half_texture(device: &wgpu::Device, queue: &wgpu::Queue, mips: &[HalfImage]) -> wgpu::Texture {
    let levels: Vec<(u32, u32, &[u8])> = mips
        .iter()
        .map(|m| (m.width, m.height, m.data.as_slice()))
        .collect();
    mipmapped_texture(
        device,
        queue,
        "environment background",
        wgpu::TextureFormat::Rgba16Float,
        &levels,
    )
}
