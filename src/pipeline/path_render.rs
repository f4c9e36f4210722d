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

/// Leaf size of the per-scene BVH.
const MAX_LEAF: u32 = 4;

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
        Ok(finish(&traced, &self.spec, bg.map(|b| b.as_ref())))
    }
}

/// Denoises (as the spec asks), composites over the background and tone-maps a traced view.
pub fn finish(traced: &PathImage, spec: &RenderSpec, background: Option<&Rgba8>) -> Vec<u8> {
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
        // Validation refuses "oidn" where the library is not loaded.
        Denoise::None | Denoise::Oidn => traced.radiance.clone(),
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
    out
}

/// The job's path-traced appearance, when its spec asks for one.
pub fn for_spec(spec: &crate::pipeline::spec::JobSpec) -> Option<PathRender> {
    let render = spec.render.as_ref()?;
    if render.appearance != crate::pipeline::spec::render::Appearance::Path {
        return None;
    }
    let radius = spec
        .scene
        .room
        .as_ref()
        .and_then(|r| r.point_light.radius_mm)
        .unwrap_or(crate::pipeline::spec::room::DEFAULT_RADIUS_MM);
    Some(PathRender::new(render.clone(), radius, spec.seed))
}
