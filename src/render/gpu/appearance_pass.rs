//! The appearance pass of `shaders/pbr.wgsl` and the shadow-map pass of `shaders/shadow.wgsl`.
//!
//! Per scene ([`AppearancePass::begin_scene`]): the sky's SH coefficients and prefiltered map are uploaded
//! and the key lights' shadow maps rendered once (a scene's views share its poses and lights). Per view
//! ([`AppearancePass::render_view`]): every instance, then the background where nothing was drawn, 4x MSAA into an sRGB target,
//! resolved and read back as RGB8. Pipelines, targets and buffers are created once and reused.

use super::geometry_pass::FrameContext;
use super::grow_buffer::GrowBuffer;
use super::material_textures::{MaterialImages, MaterialTextures};
use super::mesh_cache::{GpuMesh, MeshCache, ATTRIBUTE_STRIDE, CULL_MODES};
use super::point_shadow::PointShadows;
use super::readback::{copy_texture_rows, padded_bytes_per_row, read_buffers, unpad_rows};
use super::targets::{
    depth_only_pass, layer_view, mipmapped_texture, reversed_z_depth, reversed_z_test, texture_2d,
};
use super::uniforms::{
    mat, size_of, slots, DrawUniform, FrameUniform, ShadowDrawUniform, LIGHTS, POINT_LIGHTS,
    UNIFORM_STRIDE,
};
use super::GpuError;
use crate::geometry::{Camera, Pose};
use crate::render::environment::{EnvironmentLighting, HalfImage, ENV_HEIGHT, ENV_WIDTH, LEVELS};
use crate::render::lighting::{KeyLight, Material, PointLight, Sky};
use crate::render::mip_chain::TextureFiltering;
use crate::render::procedural_texture::Rgba8;
use crate::render::NEAR_MM;
use glam::{DMat4, DVec3, DVec4, Mat4};
use std::sync::Arc;

const SAMPLES: u32 = 4;
const COLOUR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const SHADOW_SIZE: u32 = 2048;
const FRAME_SIZE: u64 = size_of::<FrameUniform>();
const DRAW_SIZE: u64 = size_of::<DrawUniform>();
const SHADOW_DRAW_SIZE: u64 = size_of::<ShadowDrawUniform>();

/// One instance of the appearance pass.
#[derive(Debug, Clone, Copy)]
pub struct AppearanceDraw {
    pub mesh: u64,
    pub model_to_world: Pose,
    pub material: Material,
    /// Texture key to shade with (`None`: the mesh's own, if it has one).
    pub texture: Option<u64>,
    /// For planes: texture coordinates are world xy divided by this many mm.
    pub world_uv_tile: Option<f64>,
    /// Whether it casts shadows.
    pub casts_shadow: bool,
    /// Emitted radiance: drawn unlit as this (a room's ceiling panel); `None` for lit surfaces.
    pub emission: Option<[f32; 3]>,
}

/// What a scene is lit with.
#[derive(Debug, Clone)]
pub struct SceneLighting {
    /// Shadow-casting directional lights, at most [`LIGHTS`].
    pub lights: Vec<KeyLight>,
    /// The procedural sky: image-based lighting and the background unless `environment` is given;
    /// `sky.intensity` scales the image-based lighting in either case.
    pub sky: Sky,
    /// An environment map's lighting (computed once per map), and the map as the background.
    pub environment: Option<Arc<EnvironmentLighting>>,
    /// The environment's yaw about world z (radians): world direction `d` sees the map at `Rz(-yaw) d`.
    pub environment_yaw: f64,
    /// Point lights with cube shadow maps, at most [`POINT_LIGHTS`].
    pub point_lights: Vec<PointLight>,
    /// Centre and radius (mm, world) of what the shadow maps must cover.
    pub centre: DVec3,
    pub radius: f64,
}

/// The reusable resources of the appearance and shadow passes.
pub struct AppearancePass {
    /// The PBR pipeline for each of [`CULL_MODES`]: [`GpuMesh::cull_index`] picks one per mesh (the
    /// sampled scenes' cameras are far outside every object).
    main: [wgpu::RenderPipeline; 3],
    background: wgpu::RenderPipeline,
    shadow: wgpu::RenderPipeline,
    draw_layout: wgpu::BindGroupLayout,
    shadow_layout: wgpu::BindGroupLayout,
    frame_buffer: wgpu::Buffer,
    shadow_texture: wgpu::Texture,
    env_texture: wgpu::Texture,
    frame_layout: wgpu::BindGroupLayout,
    frame_group: wgpu::BindGroup,
    /// The environment map seen as the background (a 1x1 black texture until a map is used), the
    /// lighting it was uploaded from, and its mip levels.
    env_background: (wgpu::Texture, Option<Arc<EnvironmentLighting>>, u32),
    materials: MaterialTextures,
    draws: UniformSlots,
    shadow_draws: UniformSlots,
    targets: Option<(
        u32,
        u32,
        wgpu::TextureView,
        wgpu::Texture,
        wgpu::TextureView,
    )>,
    staging: GrowBuffer,
    scene: Option<SceneState>,
    point_shadows: PointShadows,
}

/// The per-scene values of the frame uniform.
struct SceneState {
    light_clip: [Mat4; LIGHTS],
    light_dir: [[f32; 4]; LIGHTS],
    light_colour: [[f32; 4]; LIGHTS],
    sh: [[f32; 3]; 9],
    sky: Sky,
    environment: [f32; 4],
    point_pos: [[f32; 4]; POINT_LIGHTS],
    point_colour: [[f32; 4]; POINT_LIGHTS],
    point_far: [f32; 4],
}

/// A dynamic-offset uniform buffer of [`UNIFORM_STRIDE`]-byte slots and its bind group (made again
/// whenever the buffer grows).
pub(super) struct UniformSlots {
    buffer: GrowBuffer,
    group: Option<wgpu::BindGroup>,
    /// Bytes of one slot the shader reads.
    size: u64,
}

impl UniformSlots {
    pub(super) const fn new(size: u64) -> UniformSlots {
        UniformSlots {
            buffer: GrowBuffer::new(
                "per-draw uniforms",
                wgpu::BufferUsages::UNIFORM.union(wgpu::BufferUsages::COPY_DST),
            ),
            group: None,
            size,
        }
    }

    /// Writes `bytes` (whole slots) and returns the bind group to draw with.
    pub(super) fn write(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        layout: &wgpu::BindGroupLayout,
        bytes: &[u8],
    ) -> wgpu::BindGroup {
        // Room for twice as many draws, so a growing scene does not recreate the buffer every time.
        let slots = (bytes.len() as u64 / UNIFORM_STRIDE)
            .next_power_of_two()
            .max(8);
        let (buffer, grew) = self.buffer.get(device, slots * UNIFORM_STRIDE);
        if grew || self.group.is_none() {
            self.group = Some(device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("per-draw uniforms"),
                layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                        buffer,
                        offset: 0,
                        size: wgpu::BufferSize::new(self.size),
                    }),
                }],
            }));
        }
        queue.write_buffer(buffer, 0, bytes);
        self.group.clone().expect("created above")
    }
}

impl AppearancePass {
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        filtering: TextureFiltering,
    ) -> AppearancePass {
        let materials = MaterialTextures::new(device, queue, filtering);
        let layouts = Layouts::new(device, &materials.layout);
        let pipelines = Pipelines::new(device, &layouts);
        let env_background = half_texture(
            device,
            queue,
            &[HalfImage {
                width: 1,
                height: 1,
                data: vec![0; 8],
            }],
        );
        let point_shadows = PointShadows::new(device, &pipelines.shadow_shader);
        let r = SceneResources::new(
            device,
            &layouts.frame,
            &env_background,
            &point_shadows.views,
        );
        AppearancePass {
            main: pipelines.main,
            background: pipelines.background,
            shadow: pipelines.shadow,
            draw_layout: layouts.draw,
            frame_layout: layouts.frame,
            shadow_layout: layouts.shadow,
            frame_buffer: r.frame_buffer,
            shadow_texture: r.shadow_texture,
            env_texture: r.env_texture,
            frame_group: r.frame_group,
            env_background: (env_background, None, 1),
            materials,
            draws: UniformSlots::new(DRAW_SIZE),
            shadow_draws: UniformSlots::new(SHADOW_DRAW_SIZE),
            targets: None,
            staging: GrowBuffer::staging("rgb readback"),
            scene: None,
            point_shadows,
        }
    }

    /// Uploads (or replaces) the texture under `key` (sRGB RGBA8; mipmapped here).
    pub fn upload_texture(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        key: u64,
        img: &Rgba8,
    ) {
        self.upload_material(
            device,
            queue,
            key,
            &MaterialImages {
                colour: img,
                normal: None,
                orm: None,
            },
        );
    }

    /// Uploads (or replaces) the material under `key`: colour, and optionally normal and ORM maps.
    pub fn upload_material(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        key: u64,
        material: &MaterialImages,
    ) {
        self.materials.upload(device, queue, key, material);
    }

    /// Uploads the scene's lighting and renders its shadow maps (once per scene).
    pub fn begin_scene(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        meshes: &MeshCache,
        lighting: &SceneLighting,
        draws: &[AppearanceDraw],
    ) -> Result<(), GpuError> {
        if lighting.point_lights.len() > POINT_LIGHTS {
            return Err(GpuError::InvalidRequest(format!(
                "{} point lights: at most {POINT_LIGHTS} are supported",
                lighting.point_lights.len()
            )));
        }
        if lighting.lights.len() > LIGHTS {
            return Err(GpuError::InvalidRequest(format!(
                "{} directional lights: at most {LIGHTS} are supported",
                lighting.lights.len()
            )));
        }
        let sh = self.upload_environment(device, queue, lighting);
        let rho = lighting.radius.max(1.0);
        let (light_clip, light_dir, light_colour) = directional_lights(lighting, rho);
        // Shadow maps.
        let casters: Vec<(&AppearanceDraw, &GpuMesh)> = draws
            .iter()
            .filter(|d| d.casts_shadow)
            .map(|d| {
                meshes.get(d.mesh).map(|m| (d, m)).ok_or_else(|| {
                    GpuError::InvalidRequest(format!("mesh {} was not uploaded", d.mesh))
                })
            })
            .collect::<Result<_, _>>()?;
        let uniforms: Vec<ShadowDrawUniform> = light_clip
            .iter()
            .take(lighting.lights.len())
            .flat_map(|clip| {
                casters.iter().map(|(d, _)| ShadowDrawUniform {
                    light_clip_from_model: mat(*clip * d.model_to_world.to_mat4().as_mat4()),
                })
            })
            .collect();
        let group = self
            .shadow_draws
            .write(device, queue, &self.shadow_layout, &slots(&uniforms));
        let mut encoder = device.create_command_encoder(&Default::default());
        for k in 0..lighting.lights.len() {
            let view = layer_view(&self.shadow_texture, k as u32);
            let mut pass = depth_only_pass(&mut encoder, "shadow map", &view);
            pass.set_pipeline(&self.shadow);
            for (i, (_, m)) in casters.iter().enumerate() {
                let slot = (k * casters.len() + i) as u64;
                pass.set_bind_group(0, &group, &[(slot * UNIFORM_STRIDE) as u32]);
                pass.set_vertex_buffer(0, m.vertices.slice(..));
                pass.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..m.index_count, 0, 0..1);
            }
        }
        queue.submit([encoder.finish()]);
        let PointLightSet {
            pos: point_pos,
            colour: point_colour,
            far: point_far,
            ranges,
        } = point_lights(lighting, rho);
        if !ranges.is_empty() {
            let world: Vec<(Mat4, &GpuMesh)> = casters
                .iter()
                .map(|(d, m)| (d.model_to_world.to_mat4().as_mat4(), *m))
                .collect();
            self.point_shadows.render(device, queue, &ranges, &world);
        }
        let (sin, cos) = lighting.environment_yaw.sin_cos();
        let environment = match &lighting.environment {
            Some(_) => [cos as f32, sin as f32, 1.0, self.env_background.2 as f32],
            None => [1.0, 0.0, 0.0, 1.0],
        };
        self.scene = Some(SceneState {
            light_clip,
            light_dir,
            light_colour,
            sh,
            sky: lighting.sky,
            environment,
            point_pos,
            point_colour,
            point_far,
        });
        Ok(())
    }

    /// Uploads the prefiltered environment (the map's, or the procedural sky's computed now) and binds
    /// a map's background; returns the irradiance SH.
    fn upload_environment(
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
        self.frame_group = SceneResources::frame_group(
            device,
            &self.frame_layout,
            &self.frame_buffer,
            &self.shadow_texture,
            &self.env_texture,
            &texture,
            &self.point_shadows.views,
        );
        self.env_background = (texture, Some(env.clone()), mips.len() as u32);
    }

    /// The frame uniform of a view of the current scene.
    fn frame_uniform(
        &self,
        clip_from_world: Mat4,
        camera_pos: DVec3,
        background_texture: bool,
    ) -> FrameUniform {
        let s = self.scene.as_ref().expect("begin_scene first");
        let rgb1 = |c: [f32; 3]| [c[0], c[1], c[2], 1.0];
        FrameUniform {
            clip_from_world: mat(clip_from_world),
            world_from_clip: mat(clip_from_world.inverse()),
            light_clip_from_world: s.light_clip.map(mat),
            camera_pos: [
                camera_pos.x as f32,
                camera_pos.y as f32,
                camera_pos.z as f32,
                1.0,
            ],
            light_dir: s.light_dir,
            light_colour: s.light_colour,
            sh: s.sh.map(|c| [c[0], c[1], c[2], 0.0]),
            params: [
                s.sky.intensity,
                1.0,
                if background_texture { 1.0 } else { 0.0 },
                1.0 / SHADOW_SIZE as f32,
            ],
            sky_zenith: rgb1(s.sky.zenith),
            sky_horizon: rgb1(s.sky.horizon),
            sky_ground: rgb1(s.sky.ground),
            environment: s.environment,
            point_pos: s.point_pos,
            point_colour: s.point_colour,
            point_far: s.point_far,
        }
    }

    /// Renders one view of the scene begun with [`Self::begin_scene`]: RGB8, row-major.
    pub fn render_view(
        &mut self,
        gpu: &FrameContext,
        meshes: &MeshCache,
        camera: &Camera,
        world_to_camera: &Pose,
        draws: &[AppearanceDraw],
        background: Option<u64>,
    ) -> Result<Vec<u8>, GpuError> {
        if self.scene.is_none() {
            return Err(GpuError::InvalidRequest(
                "render_view before begin_scene".into(),
            ));
        }
        let (device, queue) = (gpu.device, gpu.queue);
        let (w, h) = (camera.width, camera.height);
        let clip =
            (camera.clip_from_camera(0, 0, w, h, NEAR_MM) * world_to_camera.to_mat4()).as_mat4();
        let eye = world_to_camera.camera_centre_in_model();
        let bg_group = self.texture_for(background)?.0.clone();
        let (planned, uniforms) = self.plan_draws(meshes, world_to_camera, draws)?;
        let draw_group = self
            .draws
            .write(device, queue, &self.draw_layout, &slots(&uniforms));
        let frame = self.frame_uniform(clip, eye, background.is_some());
        queue.write_buffer(&self.frame_buffer, 0, bytemuck::bytes_of(&frame));
        self.ensure_targets(device, w, h);
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let mut encoder = device.create_command_encoder(&Default::default());
        let (_, _, _, resolve, _) = self.targets.as_ref().expect("just created");
        let resolve = resolve.clone();
        self.record_view(&mut encoder, &planned, &draw_group, &bg_group);
        let pitch = padded_bytes_per_row(w, 4);
        let size = pitch as u64 * h as u64;
        let staging = self.staging.get(device, size).0.clone();
        copy_texture_rows(&mut encoder, &resolve, &staging, w, h, pitch);
        queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(oom.pop()) {
            return Err(GpuError::OutOfMemory {
                adapter: gpu.adapter.into(),
                during: format!("rendering a {w}x{h} appearance frame: {e}"),
            });
        }
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Device {
                adapter: gpu.adapter.into(),
                during: "recording an appearance frame".into(),
                message: e.to_string(),
            });
        }
        let bytes = read_buffers(device, &[(&staging, size)], gpu.timeout, gpu.adapter)?;
        let rgba = unpad_rows(&bytes[0], w as usize * 4, pitch as usize, h as usize);
        Ok(rgba
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect())
    }

    /// The bind group and maps of texture `key`, or of the white texture.
    fn texture_for(
        &self,
        key: Option<u64>,
    ) -> Result<(&wgpu::BindGroup, super::material_textures::MaterialMaps), GpuError> {
        self.materials.get(key).ok_or_else(|| {
            GpuError::InvalidRequest(format!("texture {} was not uploaded", key.unwrap_or(0)))
        })
    }

    /// Each draw's mesh, attributes, texture and pipeline, and its uniforms.
    fn plan_draws<'m>(
        &self,
        meshes: &'m MeshCache,
        world_to_camera: &Pose,
        draws: &[AppearanceDraw],
    ) -> Result<(Vec<PlannedDraw<'m>>, Vec<DrawUniform>), GpuError> {
        let mut planned = Vec::with_capacity(draws.len());
        let mut uniforms = Vec::with_capacity(draws.len());
        for d in draws {
            let m = meshes.get(d.mesh).ok_or_else(|| {
                GpuError::InvalidRequest(format!("mesh {} was not uploaded", d.mesh))
            })?;
            let attrs = m.attributes.as_ref().ok_or_else(|| {
                GpuError::InvalidRequest(format!("mesh {} has no shading attributes", d.mesh))
            })?;
            let tex_key = d.texture.or(if m.textured { Some(d.mesh) } else { None });
            let (group, maps) = self.texture_for(tex_key)?;
            let group = group.clone();
            let [normal_map, rough_map, metal_map] = maps.uniform();
            let c = d.material.base_color;
            uniforms.push(DrawUniform {
                world_from_model: mat(d.model_to_world.to_mat4().as_mat4()),
                normal_from_model: mat(Mat4::from_mat3(d.model_to_world.r.as_mat3())),
                base_color: [c[0], c[1], c[2], 1.0],
                material: [
                    d.material.roughness,
                    d.material.metallic,
                    if tex_key.is_some() { 1.0 } else { 0.0 },
                    if d.world_uv_tile.is_some() { 1.0 } else { 0.0 },
                ],
                extra: [
                    d.world_uv_tile.unwrap_or(1.0) as f32,
                    normal_map,
                    rough_map,
                    metal_map,
                ],
                emission: match d.emission {
                    Some(e) => [e[0], e[1], e[2], 1.0],
                    None => [0.0; 4],
                },
            });
            // A reflection (negative determinant) reverses the winding on screen.
            let mirrored = d.model_to_world.r.determinant() * world_to_camera.r.determinant() < 0.0;
            planned.push(PlannedDraw {
                mesh: m,
                attributes: attrs.clone(),
                texture: group,
                pipeline: m.cull_index(mirrored, true),
            });
        }
        Ok((planned, uniforms))
    }

    /// The multisampled colour and depth targets and the resolve texture for `w x h` frames.
    fn ensure_targets(&mut self, device: &wgpu::Device, w: u32, h: u32) {
        if self.targets.as_ref().is_some_and(|t| t.0 == w && t.1 == h) {
            return;
        }
        let make = |format, samples, usage| {
            texture_2d(device, "appearance target", (w, h), format, samples, usage)
        };
        let ms = make(
            COLOUR_FORMAT,
            SAMPLES,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let resolve = make(
            COLOUR_FORMAT,
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        let depth = make(
            DEPTH_FORMAT,
            SAMPLES,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        self.targets = Some((
            w,
            h,
            ms.create_view(&Default::default()),
            resolve,
            depth.create_view(&Default::default()),
        ));
    }

    /// Every instance, then the background where nothing was drawn, 4x MSAA resolved.
    fn record_view(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        planned: &[PlannedDraw],
        draw_group: &wgpu::BindGroup,
        bg_group: &wgpu::BindGroup,
    ) {
        let (_, _, ms_view, resolve, depth_view) = self.targets.as_ref().expect("just created");
        let resolve_view = resolve.create_view(&Default::default());
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("appearance"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: if SAMPLES > 1 { ms_view } else { &resolve_view },
                depth_slice: None,
                resolve_target: if SAMPLES > 1 {
                    Some(&resolve_view)
                } else {
                    None
                },
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                    store: if SAMPLES > 1 {
                        wgpu::StoreOp::Discard
                    } else {
                        wgpu::StoreOp::Store
                    },
                },
            })],
            depth_stencil_attachment: Some(reversed_z_depth(depth_view)),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, &self.frame_group, &[]);
        pass.set_bind_group(1, draw_group, &[0]);
        for (i, d) in planned.iter().enumerate() {
            pass.set_pipeline(&self.main[d.pipeline]);
            pass.set_bind_group(1, draw_group, &[(i as u64 * UNIFORM_STRIDE) as u32]);
            pass.set_bind_group(2, &d.texture, &[]);
            pass.set_vertex_buffer(0, d.mesh.vertices.slice(..));
            pass.set_vertex_buffer(1, d.attributes.slice(..));
            pass.set_index_buffer(d.mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..d.mesh.index_count, 0, 0..1);
        }
        pass.set_bind_group(1, draw_group, &[0]);
        pass.set_bind_group(2, bg_group, &[]);
        pass.set_pipeline(&self.background);
        pass.draw(0..3, 0..1);
    }
}

/// The directional lights' shadow projections (orthographic over `rho` mm around the scene's centre),
/// directions and colours, as the frame uniform holds them.
fn directional_lights(
    lighting: &SceneLighting,
    rho: f64,
) -> ([Mat4; LIGHTS], [[f32; 4]; LIGHTS], [[f32; 4]; LIGHTS]) {
    let mut light_clip = [Mat4::IDENTITY; LIGHTS];
    let mut light_dir = [[0f32; 4]; LIGHTS];
    let mut light_colour = [[0f32; 4]; LIGHTS];
    for (k, l) in lighting.lights.iter().enumerate() {
        let d = l.direction.normalize();
        let eye = lighting.centre + d * (2.0 * rho);
        let up = if d.z.abs() > 0.99 { DVec3::X } else { DVec3::Z };
        let view = Pose::look_at(eye, lighting.centre, up).to_mat4();
        // Orthographic: x, y in [-rho, rho] -> ndc (y up), depth = distance / (4 rho).
        let ortho = DMat4::from_cols(
            DVec4::new(1.0 / rho, 0.0, 0.0, 0.0),
            DVec4::new(0.0, -1.0 / rho, 0.0, 0.0),
            DVec4::new(0.0, 0.0, 1.0 / (4.0 * rho), 0.0),
            DVec4::new(0.0, 0.0, 0.0, 1.0),
        );
        light_clip[k] = (ortho * view).as_mat4();
        light_dir[k] = [d.x as f32, d.y as f32, d.z as f32, 1.0];
        light_colour[k] = [
            l.colour[0] * l.intensity,
            l.colour[1] * l.intensity,
            l.colour[2] * l.intensity,
            0.0,
        ];
    }
    (light_clip, light_dir, light_colour)
}

/// The point lights as the frame uniform holds them, and each light's (position, range) for its cube map.
struct PointLightSet {
    pos: [[f32; 4]; POINT_LIGHTS],
    /// Colour x intensity per mm^2; w: 1 = downward.
    colour: [[f32; 4]; POINT_LIGHTS],
    far: [f32; 4],
    ranges: Vec<(DVec3, f64)>,
}

/// The point lights of `lighting`, with shadow ranges that reach every caster within `rho` mm of the
/// scene's centre.
fn point_lights(lighting: &SceneLighting, rho: f64) -> PointLightSet {
    let mut point_pos = [[0f32; 4]; POINT_LIGHTS];
    let mut point_colour = [[0f32; 4]; POINT_LIGHTS];
    let mut point_far = [1f32; 4];
    let mut ranges = Vec::new();
    for (k, l) in lighting.point_lights.iter().enumerate() {
        let p = l.position;
        // Far enough for every caster: they lie within the scene's radius of its centre.
        let far = (p - lighting.centre).length() + 2.0 * rho + 1000.0;
        ranges.push((p, far));
        point_pos[k] = [p.x as f32, p.y as f32, p.z as f32, 1.0];
        // Radiant intensity per m^2 to per mm^2.
        let c = l.colour.map(|c| c * l.intensity * 1e6);
        point_colour[k] = [c[0], c[1], c[2], if l.downward { 1.0 } else { 0.0 }];
        point_far[k] = far as f32;
    }
    PointLightSet {
        pos: point_pos,
        colour: point_colour,
        far: point_far,
        ranges,
    }
}

/// One instance of a view: its mesh, shading attributes, texture and pipeline.
struct PlannedDraw<'m> {
    mesh: &'m GpuMesh,
    attributes: wgpu::Buffer,
    texture: wgpu::BindGroup,
    /// Index into [`AppearancePass::main`].
    pipeline: usize,
}

/// The bind group layouts of the appearance and shadow passes.
struct Layouts {
    /// Group 0 of `pbr.wgsl`: the frame uniform, shadow maps and the prefiltered environment.
    frame: wgpu::BindGroupLayout,
    /// Group 1: the per-draw uniform (dynamic offset).
    draw: wgpu::BindGroupLayout,
    /// Group 2: the material textures ([`MaterialTextures::layout`]).
    texture: wgpu::BindGroupLayout,
    /// Group 0 of `shadow.wgsl`.
    shadow: wgpu::BindGroupLayout,
}

impl Layouts {
    fn new(device: &wgpu::Device, texture: &wgpu::BindGroupLayout) -> Layouts {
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
        let shadow_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow draw"),
            entries: &[uniform(
                0,
                true,
                SHADOW_DRAW_SIZE,
                wgpu::ShaderStages::VERTEX,
            )],
        });
        Layouts {
            frame: frame_layout,
            draw: draw_layout,
            texture: texture.clone(),
            shadow: shadow_layout,
        }
    }
}

/// The render pipelines: PBR with three cull modes, the background, the shadow map.
struct Pipelines {
    main: [wgpu::RenderPipeline; 3],
    background: wgpu::RenderPipeline,
    shadow: wgpu::RenderPipeline,
    /// `shadow.wgsl`, for the point lights' cube maps too.
    shadow_shader: wgpu::ShaderModule,
}

impl Pipelines {
    fn new(device: &wgpu::Device, layouts: &Layouts) -> Pipelines {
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
        let attrs_pos = [wgpu::VertexAttribute {
            format: wgpu::VertexFormat::Float32x3,
            offset: 0,
            shader_location: 0,
        }];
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
            Some(wgpu::VertexBufferLayout {
                array_stride: 12,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &attrs_pos,
            }),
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
        let shadow = shadow_pipeline(device, &layouts.shadow, &shadow_shader, &buffers[..1]);
        Pipelines {
            main,
            background,
            shadow,
            shadow_shader,
        }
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

/// The per-scene textures (shadow maps, prefiltered environment), the samplers and the frame's
/// uniform buffer with its bind group.
struct SceneResources {
    frame_buffer: wgpu::Buffer,
    shadow_texture: wgpu::Texture,
    env_texture: wgpu::Texture,
    frame_group: wgpu::BindGroup,
}

impl SceneResources {
    fn new(
        device: &wgpu::Device,
        frame_layout: &wgpu::BindGroupLayout,
        env_background: &wgpu::Texture,
        point_views: &[wgpu::TextureView],
    ) -> SceneResources {
        let frame_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("pbr frame uniforms"),
            size: FRAME_SIZE,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let shadow_texture = device.create_texture(&wgpu::TextureDescriptor {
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
            frame_layout,
            &frame_buffer,
            &shadow_texture,
            &env_texture,
            env_background,
            point_views,
        );
        SceneResources {
            frame_buffer,
            shadow_texture,
            env_texture,
            frame_group,
        }
    }
}

impl SceneResources {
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

/// The ground plane: a square of half-size `half` mm at z = 0, normal +z.
pub fn plane_mesh(half: f64) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    (
        vec![
            DVec3::new(-half, -half, 0.0),
            DVec3::new(half, -half, 0.0),
            DVec3::new(half, half, 0.0),
            DVec3::new(-half, half, 0.0),
        ],
        vec![[0, 1, 2], [0, 2, 3]],
    )
}
