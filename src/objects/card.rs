//! Object cards: keypoints, normals, k-NN graph, `t_ppr` and `p_sym` of one object
//! (`models_kp/obj_{id:06}.npz` + `.json`, DESIGN section 4).

use super::error::{ObjectError, Result};
use super::keypoints::farthest_point_sampling;
use super::knn::knn_graph;
use super::mesh::Mesh;
use super::model_info::{ModelInfo, RawModelInfo};
use super::ppr_matrix::ppr_matrix;
use crate::geometry::sphere::fibonacci_sphere;
use crate::util::npz::{read_npz, write_npz, Array, NpyError};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Version of the card files; bumped when their meaning changes.
pub const CARD_FORMAT_VERSION: u32 = 1;
/// Camera centres searched for `p_sym`.
pub const P_SYM_VIEWS: usize = 2562;

/// Keypoint parameters (N, k, c).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CardParams {
    pub n: usize,
    pub k: usize,
    pub c: f64,
}

impl Default for CardParams {
    fn default() -> Self {
        CardParams {
            n: 512,
            k: 20,
            c: 0.85,
        }
    }
}

impl CardParams {
    /// Checks the ranges: `N >= 2`, `1 <= k < N`, `0 < c < 1`, `N <= 16384`.
    pub fn validate(&self) -> Result<()> {
        if self.n < 2 || self.n > 16384 {
            return Err(ObjectError::parameter(
                "n",
                format!("must be in 2..=16384, got {}", self.n),
            ));
        }
        if self.k == 0 || self.k >= self.n {
            return Err(ObjectError::parameter(
                "k",
                format!("must be in 1..{} (below n), got {}", self.n, self.k),
            ));
        }
        if !(self.c > 0.0 && self.c < 1.0) {
            return Err(ObjectError::parameter(
                "c",
                format!("must be in (0, 1), got {}", self.c),
            ));
        }
        Ok(())
    }
}

/// Where the mesh of a card came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CardSource {
    /// The mesh file, or `builtin:<name>`.
    pub file: String,
    /// sha256 of the mesh bytes (of the generated PLY for built-ins).
    pub sha256: String,
}

/// An object card. Keypoints and normals hold the f32 values stored in the npz (widened to f64).
#[derive(Debug, Clone)]
pub struct ObjectCard {
    pub obj_id: u32,
    pub params: CardParams,
    pub info: ModelInfo,
    pub source: CardSource,
    pub keypoints: Vec<DVec3>,
    pub normals: Vec<DVec3>,
    pub vertex_ids: Vec<i64>,
    /// Row-major (N, k).
    pub knn: Vec<u32>,
    /// Row-major (N, N), f32 as stored.
    pub t_ppr: Vec<f32>,
    /// For objects with discrete symmetries: keypoints internally visible from the best camera centre.
    pub p_sym: Option<Vec<u32>>,
    /// The camera centre (index into the 2562 Fibonacci directions) that `p_sym` was taken from.
    pub p_sym_view: Option<usize>,
    /// For a reconstruction set (DESIGN section 11): the set and each keypoint's source mesh.
    pub recon: Option<ReconCard>,
}

/// What a card of a reconstruction set records: the set (file and identity) and, per keypoint, the mesh
/// it came from (`source_mesh` in the npz; `vertex_ids` are then indices into that mesh).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReconCard {
    pub set: String,
    pub set_sha256: String,
    pub views: usize,
    /// Keypoints taken from each mesh (`floor(N/m)`, the first `N mod m` one more).
    pub keypoints_per_view: Vec<usize>,
    /// Vertices of each mesh visible from its own view.
    pub visible_vertices: Vec<usize>,
    #[serde(skip)]
    pub source_mesh: Vec<u32>,
}

/// The JSON side of a card.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CardJson {
    pub card_format_version: u32,
    pub obj_id: u32,
    pub source: CardSource,
    pub n: usize,
    pub k: usize,
    pub c: f64,
    pub diameter: f64,
    /// The exact maximum vertex distance of the mesh as loaded (compare with `diameter` from models_info).
    pub computed_diameter: f64,
    pub model_info: RawModelInfo,
    pub normals_computed: bool,
    pub p_sym_view: Option<usize>,
    pub p_sym_count: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recon: Option<ReconCard>,
}

fn f32_round(v: DVec3) -> DVec3 {
    DVec3::new(v.x as f32 as f64, v.y as f32 as f64, v.z as f32 as f64)
}

/// `p_sym` (DESIGN section 4): over `P_SYM_VIEWS` camera centres `C_i = 2 diameter f_i` (Fibonacci sphere,
/// model coordinates), the keypoints internally visible from the centre that sees the most of them,
/// `(C - p) . n_p > 0` (the back-face rule of Eq. visib_inner from a camera centre); lowest `i` on ties.
pub fn p_sym_keypoints(keypoints: &[DVec3], normals: &[DVec3], diameter: f64) -> (usize, Vec<u32>) {
    let centres = fibonacci_sphere(P_SYM_VIEWS);
    let count = |c: DVec3| {
        keypoints
            .iter()
            .zip(normals)
            .filter(|(p, n)| (c - **p).dot(**n) > 0.0)
            .count()
    };
    let mut best = (0usize, 0usize);
    for (i, f) in centres.iter().enumerate() {
        let k = count(2.0 * diameter * *f);
        if k > best.1 {
            best = (i, k);
        }
    }
    let c = 2.0 * diameter * centres[best.0];
    let ids = keypoints
        .iter()
        .zip(normals)
        .enumerate()
        .filter(|(_, (p, n))| (c - **p).dot(**n) > 0.0)
        .map(|(i, _)| i as u32)
        .collect();
    (best.0, ids)
}

/// Indices of the vertices that lie on at least one triangle, ascending.
pub fn surface_vertices(mesh: &Mesh) -> Vec<usize> {
    let mut on_face = vec![false; mesh.positions.len()];
    for t in &mesh.triangles {
        for &v in t {
            on_face[v as usize] = true;
        }
    }
    (0..on_face.len()).filter(|&i| on_face[i]).collect()
}

impl ObjectCard {
    /// Builds a card: FPS keypoints, their vertex normals, k-NN graph, `t_ppr`, and `p_sym` when the object
    /// has discrete symmetries.
    pub fn build(
        obj_id: u32,
        mesh: &Mesh,
        info: &ModelInfo,
        params: CardParams,
        source: CardSource,
        mesh_path: &Path,
    ) -> Result<ObjectCard> {
        params.validate()?;
        if mesh.positions.len() < params.n {
            return Err(ObjectError::unusable(
                mesh_path,
                format!(
                    "has {} vertices, fewer than the {} keypoints requested (lower --n)",
                    mesh.positions.len(),
                    params.n
                ),
            ));
        }
        // FPS runs over the surface vertices (those on a face), as CheckerPose does over all vertices of
        // a clean mesh; stray vertices (BOP's phone has 2842, all with zero normals) are not on the surface.
        let surface = surface_vertices(mesh);
        if surface.len() < params.n {
            return Err(ObjectError::unusable(
                mesh_path,
                format!(
                    "has {} vertices on faces, fewer than the {} keypoints requested (lower --n)",
                    surface.len(),
                    params.n
                ),
            ));
        }
        let candidates: Vec<DVec3> = surface.iter().map(|&i| mesh.positions[i]).collect();
        let fps = farthest_point_sampling(&candidates, params.n);
        let ids: Vec<usize> = fps.ids.iter().map(|&k| surface[k]).collect();
        let keypoints: Vec<DVec3> = ids.iter().map(|&i| mesh.positions[i]).collect();
        let normals: Vec<DVec3> = ids.iter().map(|&i| mesh.normals[i]).collect();
        let vertex_ids = ids.iter().map(|&i| i as i64).collect();
        Ok(Self::from_keypoints(
            obj_id, keypoints, normals, vertex_ids, info, params, source,
        ))
    }

    /// A card from chosen keypoints (in FPS order) and their normals: k-NN graph, `t_ppr`, and `p_sym`
    /// when the object has discrete symmetries. Values are rounded to the f32 the npz stores.
    pub fn from_keypoints(
        obj_id: u32,
        keypoints: Vec<DVec3>,
        normals: Vec<DVec3>,
        vertex_ids: Vec<i64>,
        info: &ModelInfo,
        params: CardParams,
        source: CardSource,
    ) -> ObjectCard {
        let keypoints: Vec<DVec3> = keypoints.into_iter().map(f32_round).collect();
        let normals: Vec<DVec3> = normals.into_iter().map(f32_round).collect();
        let knn = knn_graph(&keypoints, params.k);
        let t = ppr_matrix(&knn, params.n, params.k, params.c);
        let t_ppr = t.iter().map(|&v| v as f32).collect();
        let (p_sym_view, p_sym) = match info.symmetries.discrete.is_empty() {
            true => (None, None),
            false => {
                let (view, ids) = p_sym_keypoints(&keypoints, &normals, info.diameter);
                (Some(view), Some(ids))
            }
        };
        ObjectCard {
            obj_id,
            params,
            info: info.clone(),
            source,
            keypoints,
            normals,
            vertex_ids,
            knn,
            t_ppr,
            p_sym,
            p_sym_view,
            recon: None,
        }
    }

    pub fn n(&self) -> usize {
        self.params.n
    }

    /// The card's npz bytes (canonical).
    pub fn to_npz(&self) -> Vec<u8> {
        let n = self.n();
        let k = self.params.k;
        let flat = |v: &[DVec3]| -> Vec<f32> {
            v.iter()
                .flat_map(|p| [p.x as f32, p.y as f32, p.z as f32])
                .collect()
        };
        let kp = Array::from_f32(&[n, 3], &flat(&self.keypoints));
        let nr = Array::from_f32(&[n, 3], &flat(&self.normals));
        let vid = Array::from_i64(&[n], &self.vertex_ids);
        let knn: Vec<i32> = self.knn.iter().map(|&v| v as i32).collect();
        let knn = Array::from_i32(&[n, k], &knn);
        let tp = Array::from_f32(&[n, n], &self.t_ppr);
        let mut entries = vec![
            ("keypoints", &kp),
            ("normals", &nr),
            ("vertex_ids", &vid),
            ("knn", &knn),
            ("t_ppr", &tp),
        ];
        let ps;
        if let Some(p) = &self.p_sym {
            let v: Vec<i32> = p.iter().map(|&x| x as i32).collect();
            ps = Array::from_i32(&[v.len()], &v);
            entries.push(("p_sym", &ps));
        }
        let sm;
        if let Some(r) = &self.recon {
            let v: Vec<i32> = r.source_mesh.iter().map(|&x| x as i32).collect();
            sm = Array::from_i32(&[n], &v);
            entries.push(("source_mesh", &sm));
        }
        write_npz(&entries)
    }

    pub fn to_json(&self, normals_computed: bool, computed_diameter: f64) -> CardJson {
        CardJson {
            card_format_version: CARD_FORMAT_VERSION,
            obj_id: self.obj_id,
            source: self.source.clone(),
            n: self.params.n,
            k: self.params.k,
            c: self.params.c,
            diameter: self.info.diameter,
            computed_diameter,
            model_info: RawModelInfo::from_info(&self.info),
            normals_computed,
            p_sym_view: self.p_sym_view,
            p_sym_count: self.p_sym.as_ref().map(|p| p.len()),
            recon: self.recon.clone(),
        }
    }

    /// Paths of a card's two files in `dir`.
    pub fn paths(dir: &Path, obj_id: u32) -> (PathBuf, PathBuf) {
        (
            dir.join(format!("obj_{obj_id:06}.npz")),
            dir.join(format!("obj_{obj_id:06}.json")),
        )
    }

    /// Loads a card written by [`ObjectCard::to_npz`] / [`ObjectCard::to_json`].
    pub fn load(dir: &Path, obj_id: u32) -> Result<ObjectCard> {
        let (npz_path, json_path) = Self::paths(dir, obj_id);
        let text = crate::util::bounded_file::read_regular_text(&json_path)
            .map_err(|e| ObjectError::io(&json_path, e))?;
        let js: CardJson = serde_json::from_str(&text).map_err(|e| {
            ObjectError::malformed(
                &json_path,
                format!("line {} column {}", e.line(), e.column()),
                e.to_string(),
            )
        })?;
        if js.card_format_version != CARD_FORMAT_VERSION {
            return Err(ObjectError::unusable(
                &json_path,
                format!(
                    "card format version {} (this binary reads {CARD_FORMAT_VERSION}): run `prepare` again",
                    js.card_format_version
                ),
            ));
        }
        let bytes = crate::util::bounded_file::read_regular(&npz_path)
            .map_err(|e| ObjectError::io(&npz_path, e))?;
        let arrays = read_npz(&bytes)
            .map_err(|e| ObjectError::malformed(&npz_path, "archive", e.to_string()))?;
        let n = js.n;
        let k = js.k;
        let get = |name: &str, shape: &[usize]| -> Result<&Array> {
            let a = arrays
                .get(name)
                .ok_or_else(|| ObjectError::malformed(&npz_path, name, "array is missing"))?;
            if a.shape != shape {
                return Err(ObjectError::malformed(
                    &npz_path,
                    name,
                    format!("shape {:?}, expected {:?}", a.shape, shape),
                ));
            }
            Ok(a)
        };
        let conv = |name: &str, r: std::result::Result<Vec<f32>, NpyError>| {
            r.map_err(|e| ObjectError::malformed(&npz_path, name, e.to_string()))
        };
        let vec3 = |v: Vec<f32>| -> Vec<DVec3> {
            v.chunks_exact(3)
                .map(|c| DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64))
                .collect()
        };
        let keypoints = vec3(conv("keypoints", get("keypoints", &[n, 3])?.to_f32())?);
        let normals = vec3(conv("normals", get("normals", &[n, 3])?.to_f32())?);
        let t_ppr = conv("t_ppr", get("t_ppr", &[n, n])?.to_f32())?;
        let vertex_ids = get("vertex_ids", &[n])?
            .to_i64()
            .map_err(|e| ObjectError::malformed(&npz_path, "vertex_ids", e.to_string()))?;
        let knn_i = get("knn", &[n, k])?
            .to_i32()
            .map_err(|e| ObjectError::malformed(&npz_path, "knn", e.to_string()))?;
        if knn_i.iter().any(|&v| v < 0 || v as usize >= n) {
            return Err(ObjectError::malformed(
                &npz_path,
                "knn",
                "index out of range",
            ));
        }
        let p_sym = match arrays.get("p_sym") {
            Some(a) => {
                let v = a
                    .to_i32()
                    .map_err(|e| ObjectError::malformed(&npz_path, "p_sym", e.to_string()))?;
                if v.iter().any(|&x| x < 0 || x as usize >= n) {
                    return Err(ObjectError::malformed(
                        &npz_path,
                        "p_sym",
                        "index out of range",
                    ));
                }
                Some(v.into_iter().map(|x| x as u32).collect())
            }
            None => None,
        };
        let info = js.model_info.to_info(&json_path, "model_info")?;
        let recon = match js.recon {
            Some(mut r) => {
                let v = get("source_mesh", &[n])?
                    .to_i32()
                    .map_err(|e| ObjectError::malformed(&npz_path, "source_mesh", e.to_string()))?;
                if v.iter().any(|&x| x < 0 || x as usize >= r.views) {
                    return Err(ObjectError::malformed(
                        &npz_path,
                        "source_mesh",
                        "index out of range",
                    ));
                }
                r.source_mesh = v.into_iter().map(|x| x as u32).collect();
                Some(r)
            }
            None => None,
        };
        Ok(ObjectCard {
            obj_id,
            params: CardParams { n, k, c: js.c },
            info,
            source: js.source,
            keypoints,
            normals,
            vertex_ids,
            knn: knn_i.into_iter().map(|v| v as u32).collect(),
            t_ppr,
            p_sym,
            p_sym_view: js.p_sym_view,
            recon,
        })
    }
}
