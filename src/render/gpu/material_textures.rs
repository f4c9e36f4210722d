//! The material textures of the appearance pass (group 2 of `shaders/pbr.wgsl`): a colour texture
//! (sRGB) and optionally a tangent-space normal map (OpenGL convention, linear) and an
//! occlusion/roughness/metallic map (linear; R = AO, G = roughness, B = metallic), each with the mip
//! chain and anisotropy of the renderer's [`TextureFiltering`]. Uploaded once per key and reused; a
//! texture without a normal or ORM map binds a flat normal and a white ORM texel.

use super::targets::mipmapped_texture;
use crate::render::mip_chain::{mip_chain, TextureFiltering};
use crate::util::image_file::Rgba8;
use std::collections::HashMap;

/// Which maps of a material the shader uses (`Draw.extra.yzw` of `shaders/pbr.wgsl`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MaterialMaps {
    /// A normal map is bound.
    pub normal: bool,
    /// An ORM map is bound (its R, the occlusion, applies).
    pub orm: bool,
    /// The ORM map's G channel replaces the draw's roughness.
    pub roughness: bool,
    /// The ORM map's B channel replaces the draw's metallic.
    pub metallic: bool,
}

impl MaterialMaps {
    /// The flags as the shader reads them: `extra.y` = 1 (normal map) + 2 (ORM map), `extra.z`,
    /// `extra.w` = 1 where the ORM map's roughness and metallic apply.
    pub fn uniform(&self) -> [f32; 3] {
        let maps = (self.normal as u32 + 2 * self.orm as u32) as f32;
        [
            maps,
            self.roughness as u32 as f32,
            self.metallic as u32 as f32,
        ]
    }
}

/// One material's maps, CPU side.
pub struct MaterialImages<'a> {
    pub colour: &'a Rgba8,
    pub normal: Option<&'a Rgba8>,
    /// With the channels that came from files (`roughness`, `metallic`); AO is always used (1 where
    /// the set has none).
    pub orm: Option<(&'a Rgba8, MaterialMaps)>,
}

/// The group-2 layout, sampler, default maps and every uploaded material.
pub struct MaterialTextures {
    pub layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    filtering: TextureFiltering,
    flat_normal: wgpu::TextureView,
    white: wgpu::TextureView,
    /// The bind group of the white colour texture with the default maps.
    plain: wgpu::BindGroup,
    uploaded: HashMap<u64, (wgpu::BindGroup, MaterialMaps)>,
}

fn one_texel(v: [u8; 4]) -> Rgba8 {
    Rgba8 {
        width: 1,
        height: 1,
        data: v.to_vec(),
    }
}

impl MaterialTextures {
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        filtering: TextureFiltering,
    ) -> MaterialTextures {
        let frag = wgpu::ShaderStages::FRAGMENT;
        let texture = |binding| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: frag,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable: true },
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: false,
            },
            count: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("pbr material"),
            entries: &[
                texture(0),
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: frag,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
                texture(2),
                texture(3),
            ],
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("material"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            anisotropy_clamp: filtering.anisotropy.clamp(1, 16),
            ..Default::default()
        });
        let flat_normal = upload(
            device,
            queue,
            &one_texel([128, 128, 255, 255]),
            filtering,
            false,
        );
        let white = upload(device, queue, &one_texel([255; 4]), filtering, false);
        let white_srgb = upload(device, queue, &one_texel([255; 4]), filtering, true);
        let plain = group(
            device,
            &layout,
            &sampler,
            [&white_srgb, &flat_normal, &white],
        );
        MaterialTextures {
            layout,
            sampler,
            filtering,
            flat_normal,
            white,
            plain,
            uploaded: HashMap::new(),
        }
    }

    /// Uploads (or replaces) the material under `key`.
    pub fn upload(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        key: u64,
        m: &MaterialImages,
    ) {
        let colour = upload(device, queue, m.colour, self.filtering, true);
        let normal = m
            .normal
            .map(|n| upload(device, queue, n, self.filtering, false));
        let orm = m
            .orm
            .map(|(o, _)| upload(device, queue, o, self.filtering, false));
        let maps = MaterialMaps {
            normal: m.normal.is_some(),
            orm: m.orm.is_some(),
            ..m.orm.map(|(_, f)| f).unwrap_or_default()
        };
        let g = group(
            device,
            &self.layout,
            &self.sampler,
            [
                &colour,
                normal.as_ref().unwrap_or(&self.flat_normal),
                orm.as_ref().unwrap_or(&self.white),
            ],
        );
        self.uploaded.insert(key, (g, maps));
    }

    /// The bind group and maps of material `key`, or the plain white material.
    pub fn get(&self, key: Option<u64>) -> Option<(&wgpu::BindGroup, MaterialMaps)> {
        match key {
            None => Some((&self.plain, MaterialMaps::default())),
            Some(k) => self.uploaded.get(&k).map(|(g, m)| (g, *m)),
        }
    }
}

/// A texture with the mip chain `filtering` asks for (`srgb`: colour, sampled as sRGB).
fn upload(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    img: &Rgba8,
    filtering: TextureFiltering,
    srgb: bool,
) -> wgpu::TextureView {
    let mips = mip_chain(img, filtering.mips, srgb);
    let format = if srgb {
        wgpu::TextureFormat::Rgba8UnormSrgb
    } else {
        wgpu::TextureFormat::Rgba8Unorm
    };
    let levels: Vec<(u32, u32, &[u8])> = mips
        .iter()
        .map(|m| (m.width, m.height, m.data.as_slice()))
        .collect();
    let texture = mipmapped_texture(device, queue, "material texture", format, &levels);
    texture.create_view(&Default::default())
}

fn group(
    device: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    sampler: &wgpu::Sampler,
    [colour, normal, orm]: [&wgpu::TextureView; 3],
) -> wgpu::BindGroup {
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("material textures"),
        layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::TextureView(colour),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::Sampler(sampler),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::TextureView(normal),
            },
            wgpu::BindGroupEntry {
                binding: 3,
                resource: wgpu::BindingResource::TextureView(orm),
            },
        ],
    })
}
