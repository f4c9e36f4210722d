//! The appearance pass of `shaders/pbr.wgsl`.
//!
//! Per scene ([`AppearancePass::begin_scene`]): the sky's SH coefficients and prefiltered map are uploaded
//! ([`super::scene_resources`]) and the key lights' shadow maps rendered once ([`super::shadow_pass`],
//! [`super::point_shadow`]; a scene's views share its poses and lights). Per view
//! ([`AppearancePass::render_view`]): every instance, then the background where nothing was drawn, 4x MSAA into an sRGB target,
//! resolved and read back as RGB8. Pipelines ([`super::appearance_pipelines`]), targets and buffers are
//! created once and reused.

use super::appearance_layouts::{Layouts, DRAW_SIZE};
use super::appearance_pipelines::{Pipelines, COLOUR_FORMAT, DEPTH_FORMAT, SAMPLES};
use super::frame_context::FrameContext;
use super::grow_buffer::GrowBuffer;
use super::light_packing::{directional_lights, point_lights, PointLightSet};
use super::material_textures::{MaterialImages, MaterialMaps, MaterialTextures};
use super::mesh_cache::{GpuMesh, MeshCache};
use super::point_shadow::PointShadows;
use super::readback::{copy_texture_rows, padded_bytes_per_row, read_buffers, unpad_rows};
use super::scene_resources::SceneResources;
use super::shadow_pass::{ShadowPass, SHADOW_SIZE};
use super::targets::{reversed_z_depth, texture_2d};
use super::uniform_slots::UniformSlots;
use super::uniforms::{
    mat, slots, DrawUniform, FrameUniform, LIGHTS, POINT_LIGHTS, UNIFORM_STRIDE,
};
use super::GpuError;
use crate::geometry::{Camera, Pose};
use crate::render::lighting::{Material, SceneLighting, Sky};
use crate::render::mip_chain::TextureFiltering;
use crate::render::procedural_texture::Rgba8;
use crate::render::NEAR_MM;
use glam::{DVec3, Mat4};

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

/// The reusable resources of the appearance pass and its shadow maps.
pub struct AppearancePass {
    /// The PBR pipeline for each of [`CULL_MODES`](super::mesh_cache::CULL_MODES):
    /// [`GpuMesh::cull_index`] picks one per mesh (the sampled scenes' cameras are far outside every
    /// object).
    main: [wgpu::RenderPipeline; 3],
    background: wgpu::RenderPipeline,
    draw_layout: wgpu::BindGroupLayout,
    /// The frame uniform, environment textures and group 0.
    resources: SceneResources,
    materials: MaterialTextures,
    draws: UniformSlots,
    targets: Option<(
        u32,
        u32,
        wgpu::TextureView,
        wgpu::Texture,
        wgpu::TextureView,
    )>,
    staging: GrowBuffer,
    scene: Option<SceneState>,
    shadow: ShadowPass,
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

impl AppearancePass {
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        filtering: TextureFiltering,
    ) -> AppearancePass {
        let materials = MaterialTextures::new(device, queue, filtering);
        let layouts = Layouts::new(device, &materials.layout);
        let pipelines = Pipelines::new(device, &layouts);
        let shadow = ShadowPass::new(device, &pipelines.shadow_shader);
        let point_shadows = PointShadows::new(device, &pipelines.shadow_shader);
        let resources = SceneResources::new(
            device,
            queue,
            layouts.frame,
            &shadow.texture,
            &point_shadows.views,
        );
        AppearancePass {
            main: pipelines.main,
            background: pipelines.background,
            draw_layout: layouts.draw,
            resources,
            materials,
            draws: UniformSlots::new(DRAW_SIZE),
            targets: None,
            staging: GrowBuffer::staging("rgb readback"),
            scene: None,
            shadow,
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
        let sh = self.resources.upload_environment(device, queue, lighting);
        let rho = lighting.radius.max(1.0);
        let (light_clip, light_dir, light_colour) = directional_lights(lighting, rho);
        // Shadow maps: the casters, world from model.
        let casters: Vec<(Mat4, &GpuMesh)> = draws
            .iter()
            .filter(|d| d.casts_shadow)
            .map(|d| {
                let m = meshes.get(d.mesh).ok_or_else(|| {
                    GpuError::InvalidRequest(format!("mesh {} was not uploaded", d.mesh))
                })?;
                Ok((d.model_to_world.to_mat4().as_mat4(), m))
            })
            .collect::<Result<_, GpuError>>()?;
        self.shadow.render(
            device,
            queue,
            &light_clip[..lighting.lights.len()],
            &casters,
        );
        let PointLightSet {
            pos: point_pos,
            colour: point_colour,
            far: point_far,
            ranges,
        } = point_lights(lighting, rho);
        if !ranges.is_empty() {
            self.point_shadows.render(device, queue, &ranges, &casters);
        }
        let (sin, cos) = lighting.environment_yaw.sin_cos();
        let environment = match &lighting.environment {
            Some(_) => [
                cos as f32,
                sin as f32,
                1.0,
                self.resources.background_levels() as f32,
            ],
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
        queue.write_buffer(&self.resources.frame_buffer, 0, bytemuck::bytes_of(&frame));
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
    fn texture_for(&self, key: Option<u64>) -> Result<(&wgpu::BindGroup, MaterialMaps), GpuError> {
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
        pass.set_bind_group(0, &self.resources.frame_group, &[]);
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

/// One instance of a view: its mesh, shading attributes, texture and pipeline.
struct PlannedDraw<'m> {
    mesh: &'m GpuMesh,
    attributes: wgpu::Buffer,
    texture: wgpu::BindGroup,
    /// Index into [`AppearancePass::main`].
    pipeline: usize,
}
