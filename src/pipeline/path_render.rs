//! The path-traced appearance of a job (`render.appearance: "path"`, issue 30): CPU copies of the
//! meshes and textures the raster pass uploads ([`PathAssets`], keyed alike), each scene's lights as
//! the path tracer takes them, and one view's RGB: the scene packed and uploaded when its mesh list
//! changes ([`crate::render::path_scene`]), traced, denoised, put over the background image and
//! tone-mapped ([`crate::render::tone_curve`]).
//!
//! The scene is the raster mode's, with two lights replaced by what they stand for: an environment
//! map's extracted sun is no key light here (the whole map, sun included, is importance-sampled, so
//! the sun is a disc of its true size), and the room's ceiling panel is no point light (its emissive
//! mesh is an area light).

use crate::pipeline::environment_maps::PreparedMap;
use crate::pipeline::spec::render::{Denoise, RenderSpec, ToneCurve as SpecCurve};
use crate::render::atrous::{atrous_denoise, AtrousParams, Guides};
use crate::render::environment::sky_radiance;
use crate::render::environment_map::EquirectMap;
use crate::render::gpu::material_textures::MaterialMaps;
use crate::render::gpu::path_trace::{PathImage, PathSettings, UploadedScene};
use crate::render::gpu::{AppearanceDraw, GpuError, GpuRenderer, SceneLighting};
use crate::render::lighting::{KeyLight, Sky};
use crate::render::mip_chain::{linear_to_srgb, srgb_to_linear};
use crate::render::path_scene::{
    PathEnvironment, PathInstance, PathMaterial, PathMesh, PathScene, SphereLight,
};
use crate::render::procedural_texture::Rgba8;
use crate::render::tone_curve::{display_linear, ToneCurve};
use glam::DVec3;
use std::collections::HashMap;
use std::sync::Arc;

/// The procedural sky is baked into a map of this size for importance sampling.
const SKY_MAP: (u32, u32) = (128, 64);

/// Leaf size of the per-scene BVH (a CWBVH leaf holds at most 3).
const MAX_LEAF: u32 = 3;

/// A mesh as the path tracer needs it (positions, normals, colours, uvs, triangles).
#[derive(Debug, Clone, Default)]
pub struct CpuMesh {
    pub positions: Vec<DVec3>,
    pub normals: Vec<DVec3>,
    pub colors: Option<Vec<[f32; 4]>>,
    pub uvs: Option<Vec<[f32; 2]>>,
    pub triangles: Vec<[u32; 3]>,
}

impl CpuMesh {
    fn path_mesh(&self) -> PathMesh<'_> {
        PathMesh {
            positions: &self.positions,
            normals: &self.normals,
            colors: self.colors.as_deref(),
            uvs: self.uvs.as_deref(),
            triangles: &self.triangles,
        }
    }
}

/// A material set's maps.
#[derive(Debug, Clone)]
struct MaterialCopy {
    colour: Arc<Rgba8>,
    normal: Option<Arc<Rgba8>>,
    orm: Option<(Arc<Rgba8>, MaterialMaps)>,
}

/// CPU copies of what the raster pass has on the GPU, under the same keys.
#[derive(Debug, Default)]
pub struct PathAssets {
    meshes: HashMap<u64, Arc<CpuMesh>>,
    /// A mesh's own texture, by mesh key.
    mesh_textures: HashMap<u64, Arc<Rgba8>>,
    /// Plane, wall and background textures, by texture key.
    textures: HashMap<u64, Arc<Rgba8>>,
    materials: HashMap<u64, MaterialCopy>,
}

impl PathAssets {
    pub fn add_mesh(&mut self, key: u64, mesh: CpuMesh, texture: Option<&Rgba8>) {
        self.meshes.insert(key, Arc::new(mesh));
        match texture {
            Some(t) => self.mesh_textures.insert(key, Arc::new(t.clone())),
            None => self.mesh_textures.remove(&key),
        };
    }

    pub fn add_texture(&mut self, key: u64, image: &Rgba8) {
        self.textures.insert(key, Arc::new(image.clone()));
    }

    pub fn add_material(
        &mut self,
        key: u64,
        colour: &Rgba8,
        normal: Option<&Rgba8>,
        orm: Option<(&Rgba8, MaterialMaps)>,
    ) {
        let copy = MaterialCopy {
            colour: Arc::new(colour.clone()),
            normal: normal.map(|n| Arc::new(n.clone())),
            orm: orm.map(|(o, m)| (Arc::new(o.clone()), m)),
        };
        self.materials.insert(key, copy);
    }
}

/// Where a scene's environment light comes from.
enum Environment {
    Map {
        map: Arc<PreparedMap>,
        yaw: f64,
    },
    /// The procedural sky, baked.
    Sky(EquirectMap),
}

/// One scene's lights as the path tracer takes them.
struct SceneLights {
    key_lights: Vec<KeyLight>,
    point_lights: Vec<SphereLight>,
    environment: Environment,
    intensity: f32,
}

/// The procedural sky as an equirectangular map (z up), for importance sampling.
pub fn bake_sky(sky: &Sky) -> EquirectMap {
    let (w, h) = SKY_MAP;
    let mut map = EquirectMap {
        width: w,
        height: h,
        rgb: Vec::with_capacity((w * h) as usize),
    };
    for y in 0..h {
        for x in 0..w {
            let c = sky_radiance(sky, map.direction(x, y));
            map.rgb.push(c.map(|v| v as f32));
        }
    }
    map
}

/// How a scene's lights differ from the raster mode's, from [`crate::pipeline::gpu_scene::GpuScene`].
pub struct LightChanges {
    /// `lighting.lights[0]` is an environment map's extracted light.
    pub map_light_first: bool,
    /// `lighting.point_lights[0]` is a room's ceiling panel.
    pub panel_light_first: bool,
}

/// A job's path-traced appearance.
pub struct PathRender {
    spec: RenderSpec,
    /// The room's point light radius (mm).
    point_radius_mm: f64,
    seed: u64,
    pub assets: PathAssets,
    lights: Option<SceneLights>,
    uploaded: Option<(Vec<u64>, UploadedScene)>,
}

impl PathRender {
    pub fn new(spec: RenderSpec, point_radius_mm: f64, seed: u64) -> PathRender {
        PathRender {
            spec,
            point_radius_mm,
            seed,
            assets: PathAssets::default(),
            lights: None,
            uploaded: None,
        }
    }

    /// Takes a new scene's lights (the raster mode's, with [`LightChanges`]).
    pub fn begin_scene(
        &mut self,
        lighting: &SceneLighting,
        map: Option<(Arc<PreparedMap>, f64)>,
        changes: LightChanges,
    ) {
        let skip_key = usize::from(changes.map_light_first);
        let skip_point = usize::from(changes.panel_light_first);
        let environment = match map {
            Some((map, yaw)) => Environment::Map { map, yaw },
            None => Environment::Sky(bake_sky(&lighting.sky)),
        };
        let radius = self.point_radius_mm;
        self.lights = Some(SceneLights {
            key_lights: lighting.lights.iter().skip(skip_key).copied().collect(),
            point_lights: lighting
                .point_lights
                .iter()
                .skip(skip_point)
                .map(|&light| SphereLight {
                    light,
                    radius_mm: radius,
                })
                .collect(),
            environment,
            intensity: lighting.sky.intensity,
        });
        self.uploaded = None;
    }

    /// The scene of `draws` with the current lights.
    fn scene<'a>(
        &'a self,
        draws: &[AppearanceDraw],
        lights: &'a SceneLights,
    ) -> Result<PathScene<'a>, GpuError> {
        let mut textures: Vec<&Rgba8> = Vec::new();
        let mut index: HashMap<*const Rgba8, usize> = HashMap::new();
        let mut add = |t: &'a Arc<Rgba8>| -> usize {
            let p = Arc::as_ptr(t);
            *index.entry(p).or_insert_with(|| {
                textures.push(t.as_ref());
                textures.len() - 1
            })
        };
        let mut instances = Vec::with_capacity(draws.len());
        for d in draws {
            let mesh = self.assets.meshes.get(&d.mesh).ok_or_else(|| {
                GpuError::InvalidRequest(format!("mesh {} was not uploaded", d.mesh))
            })?;
            let mut material = PathMaterial::plain(d.material);
            material.emission = d.emission;
            material.world_uv_tile = d.world_uv_tile;
            match d.texture {
                Some(key) => {
                    if let Some(m) = self.assets.materials.get(&key) {
                        material.colour_map = Some(add(&m.colour));
                        material.normal_map = m.normal.as_ref().map(&mut add);
                        material.orm_map = m.orm.as_ref().map(|(o, maps)| (add(o), *maps));
                    } else if let Some(t) = self.assets.textures.get(&key) {
                        material.colour_map = Some(add(t));
                    } else {
                        return Err(GpuError::InvalidRequest(format!(
                            "texture {key} was not uploaded"
                        )));
                    }
                }
                None => {
                    if mesh.uvs.is_some() {
                        material.colour_map = self.assets.mesh_textures.get(&d.mesh).map(&mut add);
                    }
                }
            }
            instances.push(PathInstance {
                mesh: mesh.path_mesh(),
                model_to_world: d.model_to_world,
                material,
            });
        }
        let map = match &lights.environment {
            Environment::Map { map, yaw } => (&map.map, *yaw),
            Environment::Sky(m) => (m, 0.0),
        };
        Ok(PathScene {
            instances,
            textures,
            key_lights: lights.key_lights.clone(),
            point_lights: lights.point_lights.clone(),
            environment: Some(PathEnvironment {
                map: map.0,
                yaw: map.1,
                intensity: lights.intensity,
            }),
        })
    }

    /// Calls `f` with the scene of `draws` under the current scene's lights.
    pub fn with_scene<T>(
        &self,
        draws: &[AppearanceDraw],
        f: impl FnOnce(&PathScene) -> T,
    ) -> Result<T, GpuError> {
        let lights = self
            .lights
            .as_ref()
            .ok_or_else(|| GpuError::InvalidRequest("a view before its scene".into()))?;
        Ok(f(&self.scene(draws, lights)?))
    }

    /// One view's RGB8: `draws` traced through `camera` at `world_to_camera`, as image `image` of the
    /// job (its random streams), over the background texture `background` when given.
    pub fn render_view(
        &mut self,
        gpu: &mut GpuRenderer,
        view: (&crate::geometry::Camera, &crate::geometry::Pose),
        draws: &[AppearanceDraw],
        background: Option<u64>,
        image: u64,
    ) -> Result<Vec<u8>, GpuError> {
        let lights = self
            .lights
            .as_ref()
            .ok_or_else(|| GpuError::InvalidRequest("a view before its scene".into()))?;
        let keys: Vec<u64> = draws.iter().map(|d| d.mesh).collect();
        if self.uploaded.as_ref().is_none_or(|(k, _)| *k != keys) {
            let packed = self
                .scene(draws, lights)?
                .pack(MAX_LEAF)
                .map_err(|e| GpuError::InvalidRequest(e.to_string()))?;
            let uploaded = gpu.upload_path_scene(&packed)?;
            self.uploaded = Some((keys, uploaded));
        }
        let (_, uploaded) = self.uploaded.as_ref().expect("uploaded above");
        let settings = PathSettings {
            samples: self.spec.samples,
            max_bounces: self.spec.max_bounces,
            seed: self.seed,
            image,
            transparent_misses: background.is_some(),
        };
        let traced = gpu.render_path(uploaded, view.0, view.1, &settings)?;
        let bg = match background {
            Some(key) => Some(self.assets.textures.get(&key).ok_or_else(|| {
                GpuError::InvalidRequest(format!("background texture {key} was not uploaded"))
            })?),
            None => None,
        };
        finish(&traced, &self.spec, bg.map(|b| b.as_ref()))
            .map_err(|e| GpuError::InvalidRequest(format!("Open Image Denoise: {e}")))
    }
}

/// Denoises (as the spec asks), composites over the background and tone-maps a traced view; the error
/// is Open Image Denoise's.
pub fn finish(
    traced: &PathImage,
    spec: &RenderSpec,
    background: Option<&Rgba8>,
) -> Result<Vec<u8>, String> {
    let radiance = match spec.denoise {
        Denoise::Atrous => {
            let guides = Guides {
                albedo: &traced.albedo,
                normal: &traced.normal,
                depth: &traced.depth,
            };
            atrous_denoise(
                &traced.radiance,
                &guides,
                traced.width,
                traced.height,
                &AtrousParams::DEFAULT,
            )
            .expect("the traced buffers have the image's size")
        }
        Denoise::Oidn => crate::render::oidn::library()?.denoise(
            &traced.radiance,
            &traced.albedo,
            &traced.normal,
            traced.width,
            traced.height,
        )?,
        Denoise::None => traced.radiance.clone(),
    };
    let curve = match spec.tone_curve {
        SpecCurve::Aces => ToneCurve::Aces,
        SpecCurve::Standard => ToneCurve::Standard,
    };
    let (w, h) = (traced.width as usize, traced.height as usize);
    let mut out = Vec::with_capacity(w * h * 3);
    for (p, l) in radiance.iter().enumerate() {
        let cov = traced.coverage[p];
        for (k, &v) in l.iter().enumerate() {
            let mut lin = display_linear(curve, v);
            if let Some(bg) = background {
                // The background image stretched over the frame, nearest texel, behind the misses.
                let (x, y) = (p % w, p / w);
                let bx = (x * bg.width as usize / w).min(bg.width as usize - 1);
                let by = (y * bg.height as usize / h).min(bg.height as usize - 1);
                let under = srgb_to_linear(bg.data[(by * bg.width as usize + bx) * 4 + k]);
                lin = if cov > 0.0 {
                    cov * display_linear(curve, v / cov) + (1.0 - cov) * under
                } else {
                    under
                };
            }
            out.push(linear_to_srgb(lin));
        }
    }
    Ok(out)
}

/// The denoiser library a job's images are cleaned with, for its manifests: Open Image Denoise and
/// its version when the spec path traces with `denoise: "oidn"` (checked loadable by validation).
pub fn denoiser(spec: &crate::pipeline::spec::JobSpec) -> Option<String> {
    let r = spec.render.as_ref()?;
    let oidn = r.appearance == crate::pipeline::spec::render::Appearance::Path
        && r.denoise == Denoise::Oidn;
    oidn.then(|| match crate::render::oidn::library() {
        Ok(lib) => format!("Open Image Denoise {}", lib.version()),
        Err(e) => format!("Open Image Denoise (not loaded: {e})"),
    })
}

/// The job's path-traced appearance, when its spec asks for one.
pub fn for_spec(spec: &crate::pipeline::spec::JobSpec) -> Option<PathRender> {
    let render = spec.render.as_ref()?;
    if render.appearance != crate::pipeline::spec::render::Appearance::Path {
        return None;
    }
    Some(for_spec_with(spec, render.clone()))
}

/// A path-traced appearance of the job's scenes with `render`'s settings.
pub fn for_spec_with(spec: &crate::pipeline::spec::JobSpec, render: RenderSpec) -> PathRender {
    let radius = spec
        .scene
        .room
        .as_ref()
        .and_then(|r| r.point_light.radius_mm)
        .unwrap_or(crate::pipeline::spec::room::DEFAULT_RADIUS_MM);
    PathRender::new(render, radius, spec.seed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Camera, Pose};
    use crate::render::environment::{eval_sh, irradiance_sh, sky_radiance, Environment};
    use crate::render::gpu::path_trace::PathSettings;
    use crate::render::lighting::Material;
    use crate::render::tone_curve::aces;

    const SKY: Sky = Sky {
        zenith: [0.35, 0.5, 0.9],
        horizon: [0.8, 0.8, 0.75],
        ground: [0.3, 0.25, 0.2],
        intensity: 1.0,
    };

    /// The largest relative error of the sky's 9-coefficient irradiance over 200 normals, against
    /// the irradiance integrated by the midpoint rule.
    fn sh_error() -> f64 {
        let c = irradiance_sh(Environment::Sky(&SKY));
        let mut worst = 0.0f64;
        for n in crate::geometry::sphere::fibonacci_sphere(200) {
            let frame = glam::DMat3::from_cols(
                n.any_orthonormal_vector(),
                n.cross(n.any_orthonormal_vector()),
                n,
            );
            let mut e = 0.0;
            let (nt, np) = (200, 200);
            for i in 0..nt {
                let ct = (i as f64 + 0.5) / nt as f64;
                let st = (1.0 - ct * ct).sqrt();
                for j in 0..np {
                    let phi = (j as f64 + 0.5) / np as f64 * std::f64::consts::TAU;
                    let d = frame * glam::DVec3::new(st * phi.cos(), st * phi.sin(), ct);
                    e += crate::render::environment_map::luminance(
                        sky_radiance(&SKY, d).map(|v| v as f32),
                    ) * ct;
                }
            }
            e *= std::f64::consts::TAU / (nt * np) as f64;
            let sh = eval_sh(&c, n);
            let sh = 0.2126 * sh[0] + 0.7152 * sh[1] + 0.0722 * sh[2];
            worst = worst.max((sh - e).abs() / e);
        }
        worst
    }

    /// The radiance under the ACES curve whose sRGB byte is `b` (bisection; the curve is monotone).
    fn unaces(b: u8) -> f64 {
        let target = crate::render::mip_chain::srgb_to_linear(b);
        let (mut lo, mut hi) = (0.0f32, 16.0f32);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if aces(mid) < target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi) as f64
    }

    #[test]
    fn a_diffuse_sphere_under_the_sky_alone_is_as_bright_as_in_the_raster_mode() {
        let mut gpu = GpuRenderer::new().unwrap_or_else(|e| panic!("{e}"));
        let mut mesh = crate::objects::builtin::icosphere(4);
        for p in &mut mesh.positions {
            *p = *p * 100.0 + glam::DVec3::new(0.0, 0.0, 400.0);
        }
        let camera = Camera {
            fx: 160.0,
            fy: 160.0,
            cx: 48.0,
            cy: 48.0,
            width: 96,
            height: 96,
        };
        let material = Material {
            base_color: [0.8; 3],
            roughness: 1.0,
            metallic: 0.0,
        };
        gpu.upload_mesh(1, &mesh.positions, &mesh.triangles)
            .unwrap();
        gpu.upload_mesh_attributes(1, &mesh.normals, None, None, None)
            .unwrap();
        let draws = [AppearanceDraw {
            mesh: 1,
            model_to_world: Pose::IDENTITY,
            material,
            texture: None,
            world_uv_tile: None,
            casts_shadow: false,
            emission: None,
        }];
        let lighting = SceneLighting {
            lights: vec![],
            sky: SKY,
            environment: None,
            environment_yaw: 0.0,
            point_lights: vec![],
            centre: glam::DVec3::new(0.0, 0.0, 400.0),
            radius: 200.0,
        };
        gpu.begin_scene(&lighting, &draws).unwrap();
        let raster = gpu
            .render_appearance(&camera, &Pose::IDENTITY, &draws, None)
            .unwrap();
        let map = bake_sky(&SKY);
        let scene = PathScene {
            instances: vec![PathInstance {
                mesh: PathMesh::of(&mesh),
                model_to_world: Pose::IDENTITY,
                material: PathMaterial::plain(material),
            }],
            textures: vec![],
            key_lights: vec![],
            point_lights: vec![],
            environment: Some(PathEnvironment {
                map: &map,
                yaw: 0.0,
                intensity: 1.0,
            }),
        };
        let uploaded = gpu
            .upload_path_scene(&scene.pack(MAX_LEAF).unwrap())
            .unwrap();
        let settings = PathSettings {
            samples: 256,
            max_bounces: 3,
            seed: 1,
            image: 0,
            transparent_misses: false,
        };
        let traced = gpu
            .render_path(&uploaded, &camera, &Pose::IDENTITY, &settings)
            .unwrap();
        // Interior pixels (all 8 neighbours on the sphere too), the mean radiance of each mode.
        let w = camera.width as usize;
        let on = |p: usize| traced.coverage[p] == 1.0;
        let (mut path, mut ras, mut n) = (0.0, 0.0, 0);
        for y in 1..camera.height as usize - 1 {
            for x in 1..w - 1 {
                let p = y * w + x;
                if !(on(p)
                    && on(p - 1)
                    && on(p + 1)
                    && on(p - w)
                    && on(p + w)
                    && on(p - w - 1)
                    && on(p + w + 1))
                {
                    continue;
                }
                for k in 0..3 {
                    path += traced.radiance[p][k] as f64;
                    ras += unaces(raster[3 * p + k]);
                }
                n += 1;
            }
        }
        assert!(n > 500, "{n} interior pixels");
        let (path, ras) = (path / (3 * n) as f64, ras / (3 * n) as f64);
        let e_sh = sh_error();
        let rel = (path - ras).abs() / ras;
        eprintln!(
            "mean radiance: path {path:.4}, raster {ras:.4} ({rel:.4}); SH error up to {e_sh:.4}"
        );
        // The SH's error, and 3% for the raster's split-sum specular, its 8-bit bytes and the noise.
        assert!(
            rel < e_sh + 0.03,
            "path {path} vs raster {ras}: {rel} apart, SH error {e_sh}"
        );
    }
}
