//! Cube shadow maps of point lights (`vs_point_shadow` / `fs_point_shadow` of `shaders/shadow.wgsl`):
//! each face renders the casters with a 90-degree projection and stores the distance to the light over
//! its range, which `point_shadow` of `shaders/pbr.wgsl` compares with a point's own distance.
//!
//! Face `i` is layer `i` of the cube (+X, -X, +Y, -Y, +Z, -Z) and maps a direction to the texel that
//! WebGPU's (Vulkan's) cube sampling reads for it: for +X, s = -z / |x| and t = -y / |x|, and so on
//! ([`face_axes`]).

use super::mesh_cache::GpuMesh;
use super::targets::{depth_only_pass, layer_view};
use super::uniform_slots::UniformSlots;
use super::uniforms::{mat, size_of, slots, PointShadowDrawUniform, POINT_LIGHTS, UNIFORM_STRIDE};
use glam::{DMat4, DVec3, DVec4, Mat4};

/// Side of each cube face (texels).
pub const POINT_SHADOW_SIZE: u32 = 1024;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Nearest distance (mm) a face's projection keeps.
const NEAR_MM: f64 = 1.0;

/// The right, up and forward axes of cube face `i` (+X, -X, +Y, -Y, +Z, -Z): a direction `d` lands at
/// NDC `(right.d, up.d) / forward.d`, the texel WebGPU samples for `d`.
pub fn face_axes(i: usize) -> [DVec3; 3] {
    match i {
        0 => [-DVec3::Z, DVec3::Y, DVec3::X],
        1 => [DVec3::Z, DVec3::Y, -DVec3::X],
        2 => [DVec3::X, -DVec3::Z, DVec3::Y],
        3 => [DVec3::X, DVec3::Z, -DVec3::Y],
        4 => [DVec3::X, DVec3::Y, DVec3::Z],
        _ => [-DVec3::X, DVec3::Y, -DVec3::Z],
    }
}

/// Clip from world for face `i` of a light at `light` with range `far`.
pub fn face_clip(i: usize, light: DVec3, far: f64) -> DMat4 {
    let [r, u, f] = face_axes(i);
    let a = far / (far - NEAR_MM);
    let b = -far * NEAR_MM / (far - NEAR_MM);
    // Rows: right, up, depth, forward (w), each of (p - light).
    let row = |v: DVec3, c: f64| DVec4::new(v.x, v.y, v.z, c);
    let rows = [
        row(r, -r.dot(light)),
        row(u, -u.dot(light)),
        row(a * f, -a * f.dot(light) + b),
        row(f, -f.dot(light)),
    ];
    DMat4::from_cols(rows[0], rows[1], rows[2], rows[3]).transpose()
}

/// The point lights' cube maps, their pipeline and uniforms.
pub struct PointShadows {
    cubes: Vec<wgpu::Texture>,
    /// Cube views for sampling (group 0, bindings 6 and 7 of `pbr.wgsl`).
    pub views: Vec<wgpu::TextureView>,
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    slots: UniformSlots,
}

impl PointShadows {
    pub fn new(device: &wgpu::Device, shader: &wgpu::ShaderModule) -> PointShadows {
        let cubes: Vec<wgpu::Texture> = (0..POINT_LIGHTS)
            .map(|_| {
                device.create_texture(&wgpu::TextureDescriptor {
                    label: Some("point shadow cube"),
                    size: wgpu::Extent3d {
                        width: POINT_SHADOW_SIZE,
                        height: POINT_SHADOW_SIZE,
                        depth_or_array_layers: 6,
                    },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format: DEPTH_FORMAT,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                        | wgpu::TextureUsages::TEXTURE_BINDING,
                    view_formats: &[],
                })
            })
            .collect();
        let views = cubes
            .iter()
            .map(|c| {
                c.create_view(&wgpu::TextureViewDescriptor {
                    dimension: Some(wgpu::TextureViewDimension::Cube),
                    ..Default::default()
                })
            })
            .collect();
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("point shadow draw"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: wgpu::BufferSize::new(size_of::<PointShadowDrawUniform>()),
                },
                count: None,
            }],
        });
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("point shadow"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let attrs = [wgpu::VertexAttribute {
            format: wgpu::VertexFormat::Float32x3,
            offset: 0,
            shader_location: 0,
        }];
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("point shadow"),
            layout: Some(&pl),
            vertex: wgpu::VertexState {
                module: shader,
                entry_point: Some("vs_point_shadow"),
                compilation_options: Default::default(),
                buffers: &[Some(wgpu::VertexBufferLayout {
                    array_stride: 12,
                    step_mode: wgpu::VertexStepMode::Vertex,
                    attributes: &attrs,
                })],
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
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: shader,
                entry_point: Some("fs_point_shadow"),
                compilation_options: Default::default(),
                targets: &[],
            }),
            multiview_mask: None,
            cache: None,
        });
        PointShadows {
            cubes,
            views,
            pipeline,
            layout,
            slots: UniformSlots::new(size_of::<PointShadowDrawUniform>()),
        }
    }

    /// Renders the cube maps of `lights` (position, range) with `casters` (world from model, mesh).
    pub fn render(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        lights: &[(DVec3, f64)],
        casters: &[(Mat4, &GpuMesh)],
    ) {
        let mut uniforms = Vec::new();
        for &(p, far) in lights.iter().take(POINT_LIGHTS) {
            for face in 0..6 {
                let clip = face_clip(face, p, far).as_mat4();
                for (world, _) in casters {
                    uniforms.push(PointShadowDrawUniform {
                        face_clip_from_model: mat(clip * *world),
                        world_from_model: mat(*world),
                        light: [p.x as f32, p.y as f32, p.z as f32, far as f32],
                    });
                }
            }
        }
        let group = self
            .slots
            .write(device, queue, &self.layout, &slots(&uniforms));
        let mut encoder = device.create_command_encoder(&Default::default());
        for (k, _) in lights.iter().take(POINT_LIGHTS).enumerate() {
            for face in 0..6 {
                let view = layer_view(&self.cubes[k], face as u32);
                let mut pass = depth_only_pass(&mut encoder, "point shadow face", &view);
                pass.set_pipeline(&self.pipeline);
                for (i, (_, m)) in casters.iter().enumerate() {
                    let slot = ((k * 6 + face) * casters.len() + i) as u64;
                    pass.set_bind_group(0, &group, &[(slot * UNIFORM_STRIDE) as u32]);
                    pass.set_vertex_buffer(0, m.vertices.slice(..));
                    pass.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
                    pass.draw_indexed(0..m.index_count, 0, 0..1);
                }
            }
        }
        queue.submit([encoder.finish()]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// WebGPU's cube face selection and (s, t) for direction `d` (the WebGPU / Vulkan table).
    fn sampled_texel(d: DVec3) -> (usize, f64, f64) {
        let (ax, ay, az) = (d.x.abs(), d.y.abs(), d.z.abs());
        let (face, sc, tc, ma) = if ax >= ay && ax >= az {
            if d.x > 0.0 {
                (0, -d.z, -d.y, ax)
            } else {
                (1, d.z, -d.y, ax)
            }
        } else if ay >= az {
            if d.y > 0.0 {
                (2, d.x, d.z, ay)
            } else {
                (3, d.x, -d.z, ay)
            }
        } else if d.z > 0.0 {
            (4, d.x, -d.y, az)
        } else {
            (5, -d.x, -d.y, az)
        };
        (face, 0.5 * (sc / ma + 1.0), 0.5 * (tc / ma + 1.0))
    }

    #[test]
    fn each_face_renders_a_direction_where_the_sampler_reads_it() {
        let light = DVec3::new(10.0, -20.0, 300.0);
        for d in [
            DVec3::new(1.0, 0.3, -0.2),
            DVec3::new(-1.0, 0.5, 0.4),
            DVec3::new(0.2, 1.0, -0.6),
            DVec3::new(-0.3, -1.0, 0.1),
            DVec3::new(0.4, -0.2, 1.0),
            DVec3::new(-0.5, 0.6, -1.0),
        ] {
            let (face, s, t) = sampled_texel(d);
            let clip = face_clip(face, light, 5000.0) * (light + 200.0 * d).extend(1.0);
            let ndc = clip.truncate() / clip.w;
            // Framebuffer: x right from s = 0, y down from t = 0.
            assert!((0.5 * (ndc.x + 1.0) - s).abs() < 1e-9, "{d}");
            assert!((0.5 * (1.0 - ndc.y) - t).abs() < 1e-9, "{d}");
            assert!(ndc.z > 0.0 && ndc.z < 1.0);
        }
    }
}
