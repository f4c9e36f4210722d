//! One sampled scene as glTF 2.0 (`export-scene`, issue 30), so that Blender, or any renderer, can
//! render exactly the scene a path-traced image shows: every instance's mesh (model frame) under a
//! node with its pose, its material (metallic-roughness, base-colour, normal and ORM textures as PNG
//! files, vertex colours as `COLOR_0`, emission with `KHR_materials_emissive_strength`), and the
//! camera. What glTF cannot state exactly is in the root's `extras.vapo` (docs/commands.md,
//! "export-scene"): the full intrinsics (principal point included) and world-to-camera pose, the key
//! lights, the sphere lights, the environment map (`environment.hdr`, its own frame) with its yaw and
//! intensity, and each material's Principled `specular` and emitted radiance.
//!
//! The world is vapo-synth's (z up, mm): a root node turns it into glTF's (y up, metres), so an
//! importer that turns glTF's frame back into z up (Blender's) gets the world's coordinates in
//! metres. The JSON is written with serde_json and read back by the `gltf` crate in the tests.

use crate::geometry::{Camera, Pose};
use crate::render::environment_map::encode_hdr;
use crate::render::path_scene::{PathMesh, PathScene};
use crate::render::procedural_texture::Rgba8;
use glam::DVec3;
use serde_json::{json, Value};

/// The file names an export writes besides the textures (`textures/NNN.png`).
pub const GLTF: &str = "scene.gltf";
pub const BIN: &str = "scene.bin";
pub const ENVIRONMENT: &str = "environment.hdr";

/// glTF's component types and buffer targets.
const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

/// Files of an export: (path relative to its folder, bytes).
pub type ExportFiles = Vec<(String, Vec<u8>)>;

/// What an export records of how the view is rendered (the root's `extras.vapo.render`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct ExportRender {
    pub image: u64,
    pub samples: u32,
    pub max_bounces: u32,
    pub tone_curve: String,
}

/// The binary buffer and its views and accessors, as they are appended.
#[derive(Default)]
struct Buffers {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Buffers {
    /// Appends `data` as one view and one accessor of `count` elements of glTF type `ty`.
    fn push(&mut self, data: &[u8], count: usize, ty: &str, component: u32, target: u32) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        self.views.push(json!({
            "buffer": 0, "byteOffset": self.bin.len(), "byteLength": data.len(), "target": target
        }));
        self.bin.extend_from_slice(data);
        self.accessors.push(json!({
            "bufferView": self.views.len() - 1, "componentType": component, "count": count, "type": ty
        }));
        self.accessors.len() - 1
    }

    fn floats(&mut self, v: &[f32], width: usize, ty: &str) -> usize {
        self.push(
            bytemuck::cast_slice(v),
            v.len() / width,
            ty,
            FLOAT,
            ARRAY_BUFFER,
        )
    }
}

/// A 4x4 column-major matrix of a pose (`x_parent = R x + t`).
fn pose_matrix(p: &Pose) -> [f64; 16] {
    p.to_mat4().to_cols_array()
}

/// The vertex positions, normals, uvs and colours of one instance as glTF attributes.
fn mesh_attributes(
    b: &mut Buffers,
    m: &PathMesh,
    pose: &Pose,
    world_uv_tile: Option<f64>,
) -> serde_json::Map<String, Value> {
    let pos: Vec<f32> = m
        .positions
        .iter()
        .flat_map(|p| p.to_array())
        .map(|v| v as f32)
        .collect();
    let (lo, hi) = m.positions.iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let mut attrs = serde_json::Map::new();
    let p = b.floats(&pos, 3, "VEC3");
    b.accessors[p]["min"] = json!(lo.to_array().map(|v| v as f32));
    b.accessors[p]["max"] = json!(hi.to_array().map(|v| v as f32));
    attrs.insert("POSITION".into(), json!(p));
    let nor: Vec<f32> = m
        .normals
        .iter()
        .flat_map(|n| n.normalize_or(DVec3::Z).to_array())
        .map(|v| v as f32)
        .collect();
    attrs.insert("NORMAL".into(), json!(b.floats(&nor, 3, "VEC3")));
    // A plane textured by world xy: its uvs written out, the world position over the tile.
    let uvs: Option<Vec<f32>> = match (world_uv_tile, m.uvs) {
        (Some(tile), _) => Some(
            m.positions
                .iter()
                .map(|q| pose.apply(*q))
                .flat_map(|w| [(w.x / tile) as f32, (w.y / tile) as f32])
                .collect(),
        ),
        (None, Some(uv)) => Some(uv.iter().flatten().copied().collect()),
        (None, None) => None,
    };
    if let Some(uv) = uvs {
        attrs.insert("TEXCOORD_0".into(), json!(b.floats(&uv, 2, "VEC2")));
    }
    if let Some(c) = m.colors {
        let c: Vec<f32> = c.iter().flatten().copied().collect();
        attrs.insert("COLOR_0".into(), json!(b.floats(&c, 4, "VEC4")));
    }
    attrs
}

/// The texture index of texture `t` (one glTF texture per PNG).
fn texture_ref(t: usize) -> Value {
    json!({ "index": t })
}

fn material(scene: &PathScene, k: usize) -> Value {
    let m = &scene.instances[k].material;
    let mut pbr = json!({
        "baseColorFactor": [m.base_color[0], m.base_color[1], m.base_color[2], 1.0],
        "metallicFactor": m.metallic,
        "roughnessFactor": m.roughness,
    });
    if let Some(t) = m.colour_map {
        pbr["baseColorTexture"] = texture_ref(t);
    }
    let mut out = json!({ "name": format!("instance_{k}"), "doubleSided": true });
    if let Some((t, maps)) = m.orm_map {
        // glTF multiplies the factors by G (roughness) and B (metallic); where the map carries a
        // channel the path tracer takes it whole, so that factor is 1.
        pbr["metallicRoughnessTexture"] = texture_ref(t);
        if maps.roughness {
            pbr["roughnessFactor"] = json!(1.0);
        }
        if maps.metallic {
            pbr["metallicFactor"] = json!(1.0);
        }
    }
    if let Some(t) = m.normal_map {
        out["normalTexture"] = texture_ref(t);
    }
    out["pbrMetallicRoughness"] = pbr;
    let mut extras = json!({ "specular": m.specular });
    if let Some(e) = m.emission {
        let strength = e.iter().cloned().fold(0.0f32, f32::max);
        if strength > 0.0 {
            out["emissiveFactor"] = json!(e.map(|c| c / strength));
            out["extensions"] =
                json!({ "KHR_materials_emissive_strength": { "emissiveStrength": strength } });
        }
        extras["emission"] = json!(e);
    }
    out["extras"] = extras;
    out
}

/// The camera node's matrix: OpenCV's camera (x right, y down, z forward) turned into glTF's (y up,
/// looking down -z), placed at `world_to_camera`'s inverse.
fn camera_matrix(world_to_camera: &Pose) -> [f64; 16] {
    let flip = glam::DMat4::from_diagonal(glam::DVec4::new(1.0, -1.0, -1.0, 1.0));
    (world_to_camera.to_mat4().inverse() * flip).to_cols_array()
}

fn textures_json(scene: &PathScene) -> (Vec<Value>, Vec<Value>, ExportFiles) {
    let mut images = Vec::new();
    let mut textures = Vec::new();
    let mut files = Vec::new();
    for (k, t) in scene.textures.iter().enumerate() {
        let name = format!("textures/{k:03}.png");
        files.push((name.clone(), png_of(t)));
        images.push(json!({ "uri": name }));
        textures.push(json!({ "source": k, "sampler": 0 }));
    }
    (images, textures, files)
}

fn png_of(t: &Rgba8) -> Vec<u8> {
    crate::util::png_frame::encode_png(
        t.width,
        t.height,
        png::ColorType::Rgba,
        png::BitDepth::Eight,
        &t.data,
    )
}

/// The lights, environment and camera that glTF cannot state exactly.
fn vapo_extras(
    scene: &PathScene,
    camera: &Camera,
    world_to_camera: &Pose,
    render: &ExportRender,
) -> Value {
    let key: Vec<Value> = scene
        .key_lights
        .iter()
        .map(|l| {
            let d = l.direction.normalize();
            json!({
                "direction": d.to_array(),
                "irradiance": l.colour.map(|c| c * l.intensity),
            })
        })
        .collect();
    let points: Vec<Value> = scene
        .point_lights
        .iter()
        .map(|s| {
            json!({
                "position_mm": s.light.position.to_array(),
                "radius_mm": s.radius_mm,
                "intensity": s.light.colour.map(|c| c * s.light.intensity),
                "downward": s.light.downward,
            })
        })
        .collect();
    let environment = scene
        .environment
        .map(|e| json!({ "file": ENVIRONMENT, "yaw_rad": e.yaw, "intensity": e.intensity }));
    json!({
        "units": "world z up in mm (the root node scales to metres and turns to y up); radiance, \
                  irradiance (key lights, on a surface facing them) and radiant intensity per square \
                  metre (point lights) in the renderer's linear units",
        "camera": {
            "fx": camera.fx, "fy": camera.fy, "cx": camera.cx, "cy": camera.cy,
            "width": camera.width, "height": camera.height,
            "world_to_camera": pose_matrix(world_to_camera),
            "convention": "OpenCV: x right, y down, z forward; pixel (i, j) spans [i, i + 1) x [j, j + 1)",
        },
        "key_lights": key,
        "point_lights": points,
        "environment": environment,
        "render": render,
    })
}

/// The glTF of `scene` seen through `camera` at `world_to_camera`, and every file beside it: (relative
/// path, bytes), the glTF first.
pub fn export_gltf(
    scene: &PathScene,
    camera: &Camera,
    world_to_camera: &Pose,
    render: &ExportRender,
) -> ExportFiles {
    let mut b = Buffers::default();
    let mut meshes = Vec::new();
    let mut nodes = vec![json!({
        "name": "vapo-world (z up, mm)",
        // (x, y, z) mm -> (x, z, -y) m.
        "matrix": [0.001, 0.0, 0.0, 0.0, 0.0, 0.0, -0.001, 0.0, 0.0, 0.001, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        "children": [],
    })];
    for (k, inst) in scene.instances.iter().enumerate() {
        let m = &inst.mesh;
        let attrs = mesh_attributes(&mut b, m, &inst.model_to_world, inst.material.world_uv_tile);
        let idx: Vec<u32> = m.triangles.iter().flatten().copied().collect();
        let indices = b.push(
            bytemuck::cast_slice(&idx),
            idx.len(),
            "SCALAR",
            UNSIGNED_INT,
            ELEMENT_ARRAY_BUFFER,
        );
        meshes.push(json!({
            "name": format!("instance_{k}"),
            "primitives": [{ "attributes": attrs, "indices": indices, "material": k }],
        }));
        nodes.push(json!({
            "name": format!("instance_{k}"),
            "mesh": k,
            "matrix": pose_matrix(&inst.model_to_world),
        }));
    }
    let aspect = (camera.width as f64 / camera.fx) / (camera.height as f64 / camera.fy);
    nodes.push(json!({
        "name": "camera",
        "camera": 0,
        "matrix": camera_matrix(world_to_camera),
    }));
    let children: Vec<usize> = (1..nodes.len()).collect();
    nodes[0]["children"] = json!(children);
    let materials: Vec<Value> = (0..scene.instances.len())
        .map(|k| material(scene, k))
        .collect();
    let (images, textures, mut files) = textures_json(scene);
    let mut root = json!({
        "asset": { "version": "2.0", "generator": concat!("vapo-synth ", env!("CARGO_PKG_VERSION")) },
        "extensionsUsed": ["KHR_materials_emissive_strength"],
        "scene": 0,
        "scenes": [{ "nodes": [0] }],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
        "cameras": [{
            "type": "perspective",
            "perspective": {
                "yfov": 2.0 * (camera.height as f64 / (2.0 * camera.fy)).atan(),
                "aspectRatio": aspect,
                "znear": crate::render::NEAR_MM / 1000.0,
            },
        }],
        "buffers": [{ "uri": BIN, "byteLength": b.bin.len() }],
        "bufferViews": b.views,
        "accessors": b.accessors,
        "extras": { "vapo": vapo_extras(scene, camera, world_to_camera, render) },
    });
    if !images.is_empty() {
        root["images"] = json!(images);
        root["textures"] = json!(textures);
        root["samplers"] = json!([{ "wrapS": 10497, "wrapT": 10497 }]);
    }
    let mut out = vec![(
        GLTF.to_string(),
        serde_json::to_vec_pretty(&root).expect("a JSON value serialises"),
    )];
    out.push((BIN.to_string(), b.bin));
    if let Some(e) = scene.environment {
        out.push((ENVIRONMENT.to_string(), encode_hdr(e.map)));
    }
    out.append(&mut files);
    out
}
