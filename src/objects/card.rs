//! Object cards: keypoints, normals, k-NN graph, `t_ppr` and `p_sym` of one object
//! (`models_kp/obj_{id:06}.npz` + `.json`, DESIGN section 4).

use super::error::{ObjectError, Result};
use super::keypoints::farthest_point_sampling;
use super::knn::knn_graph;
use super::mesh::Mesh;
use super::model_info::{ModelInfo, RawModelInfo};
use super::ppr_matrix::ppr_matrix;
use super::surface_samples::area_uniform_samples_on_faces;
use crate::geometry::sphere::fibonacci_sphere;
use crate::util::npz::{read_npz, write_npz, Array, NpyError};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Version of the card files; bumped when their meaning changes. Version 2 added surface-sample keypoints
/// (`vertex_ids` -1) and the JSON's `keypoints_from_samples`.
pub const CARD_FORMAT_VERSION: u32 = 2;
/// Camera centres searched for `p_sym`.
pub const P_SYM_VIEWS: usize = 2562;

/// The fewest keypoints (N) a card may have: one bound for job specs, `prepare`, `label` and the
/// visibility reports ([`CardParams::validate`]).
pub const MIN_N: usize = 8;
/// The most keypoints (N) a card may have.
pub const MAX_N: usize = 4096;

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
    /// Checks the ranges: N in [[`MIN_N`], [`MAX_N`]] = [8, 4096], k in [1, N - 1], c in (0, 1).
    pub fn validate(&self) -> Result<()> {
        if !(MIN_N..=MAX_N).contains(&self.n) {
            return Err(ObjectError::parameter(
                "n",
                format!("must be in [{MIN_N}, {MAX_N}], got {}", self.n),
            ));
        }
        if self.k == 0 || self.k >= self.n {
            return Err(ObjectError::parameter(
                "k",
                format!("must be in 1..{} (below n), got {}", self.n, self.k),
            ));
        }
        if !(self.c.is_finite() && self.c > 0.0 && self.c < 1.0) {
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
    /// Keypoints that are area-uniform surface samples rather than mesh vertices (`vertex_ids` -1); 0 for
    /// a mesh with at least N surface vertices.
    pub keypoints_from_samples: usize,
    pub p_sym_view: Option<usize>,
    pub p_sym_count: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recon: Option<ReconCard>,
}

/// Only the version of a card's JSON, read first so that a card of another version gets the version
/// error even when its fields differ from this binary's [`CardJson`].
#[derive(Deserialize)]
struct CardVersion {
    card_format_version: u32,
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

/// Seed of the area-uniform surface samples added to the keypoint candidates of a mesh with fewer
/// surface vertices than N (ChaCha8, [`area_uniform_samples_on_faces`]); fixed, so a card depends only on
/// the mesh and N.
pub const KEYPOINT_SAMPLE_SEED: u64 = 0x6b70_5f73_616d_706c; // "kp_sampl"
/// Keypoint candidates (surface vertices plus samples) of a mesh with fewer surface vertices than N are
/// `max(KEYPOINT_CANDIDATES_PER_KEYPOINT * N, KEYPOINT_CANDIDATES_MIN)`.
pub const KEYPOINT_CANDIDATES_PER_KEYPOINT: usize = 4;
/// See [`KEYPOINT_CANDIDATES_PER_KEYPOINT`].
pub const KEYPOINT_CANDIDATES_MIN: usize = 10_000;

/// How many area-uniform surface samples join the `surface` vertices as keypoint candidates for `n`
/// keypoints: none when `surface >= n` (FPS over the vertices alone, as CheckerPose), otherwise
/// `max(4 n, 10000) - surface`, so that the candidates number `max(4 n, 10000)`. The spacing of the
/// candidates is then at most half that of the keypoints (`sqrt(A / 4N)` against `sqrt(A / N)` on a
/// surface of area `A`), so FPS over them spreads like FPS over the surface itself, and FPS costs at most
/// `4 N^2` distance evaluations (about 1e9 at the largest N, 16384; the `t_ppr` inverse costs more).
pub fn keypoint_sample_count(n: usize, surface: usize) -> usize {
    if surface >= n {
        0
    } else {
        (KEYPOINT_CANDIDATES_PER_KEYPOINT * n).max(KEYPOINT_CANDIDATES_MIN) - surface
    }
}

/// The unit geometric normal of triangle `f` of `mesh`, `(b - a) x (c - a)` normalised, flipped when it
/// points against the sum of the triangle's three vertex normals: a surface sample's normal then agrees
/// with the vertex normals around it (the keypoints' other normals) even in a file whose winding
/// disagrees with its normals. A zero-area triangle gives the normalised sum of its vertex normals (zero
/// when that sum is zero too).
pub fn face_normal(mesh: &Mesh, f: usize) -> DVec3 {
    let t = mesh.triangles[f];
    let [a, b, c] = t.map(|v| mesh.positions[v as usize]);
    let around: DVec3 = t.iter().map(|&v| mesh.normals[v as usize]).sum();
    let g = (b - a).cross(c - a);
    let l = g.length();
    if !l.is_finite() || l <= 0.0 {
        return around.normalize_or_zero();
    }
    let g = g / l;
    if g.dot(around) < 0.0 {
        -g
    } else {
        g
    }
}

/// A mesh's keypoints (DESIGN section 4) in FPS order, with their normals and vertex ids.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshKeypoints {
    pub points: Vec<DVec3>,
    /// The vertex normal of a vertex keypoint, [`face_normal`] of a sample's triangle.
    pub normals: Vec<DVec3>,
    /// Index of each keypoint's vertex in the mesh; -1 for a surface sample.
    pub vertex_ids: Vec<i64>,
    /// Keypoints that are surface samples (`vertex_ids` -1).
    pub from_samples: usize,
}

/// The `n` keypoints of `mesh` (DESIGN section 4): [`farthest_point_sampling`] over the surface vertices
/// (those on a face, ascending), exactly as CheckerPose over the vertices of a clean mesh. A mesh with
/// fewer than `n` surface vertices (Blender's Suzanne has 507, N = 512) gets [`keypoint_sample_count`]
/// area-uniform surface samples (seed [`KEYPOINT_SAMPLE_SEED`]) appended after the vertices, and FPS runs
/// over that union with the same rule (bbox centre of the union, lowest index on ties, so a vertex wins a
/// tie with a sample). A sample keypoint has vertex id -1 and the [`face_normal`] of its triangle.
/// `mesh_path` names the file in the error for a mesh that needs samples but has no area.
pub fn mesh_keypoints(mesh: &Mesh, n: usize, mesh_path: &Path) -> Result<MeshKeypoints> {
    // Stray vertices (BOP's phone has 2842, all with zero normals) are not on the surface.
    let surface = surface_vertices(mesh);
    let count = keypoint_sample_count(n, surface.len());
    let samples = match count {
        0 => Vec::new(),
        _ => {
            let s = area_uniform_samples_on_faces(mesh, count, KEYPOINT_SAMPLE_SEED);
            if s.is_empty() {
                return Err(ObjectError::unusable(
                    mesh_path,
                    format!(
                        "has no surface area to sample, and only {} vertices on faces, fewer than the \
                         {n} keypoints requested",
                        surface.len()
                    ),
                ));
            }
            s
        }
    };
    let mut candidates: Vec<DVec3> = surface.iter().map(|&i| mesh.positions[i]).collect();
    candidates.extend(samples.iter().map(|(p, _)| *p));
    let fps = farthest_point_sampling(&candidates, n);
    debug_assert_eq!(fps.ids.len(), n, "max(4n, 10000) >= n candidates");
    let mut out = MeshKeypoints {
        points: Vec::with_capacity(n),
        normals: Vec::with_capacity(n),
        vertex_ids: Vec::with_capacity(n),
        from_samples: 0,
    };
    for &k in &fps.ids {
        match surface.get(k) {
            Some(&v) => {
                out.points.push(mesh.positions[v]);
                out.normals.push(mesh.normals[v]);
                out.vertex_ids.push(v as i64);
            }
            None => {
                let (p, f) = samples[k - surface.len()];
                out.points.push(p);
                out.normals.push(face_normal(mesh, f));
                out.vertex_ids.push(-1);
                out.from_samples += 1;
            }
        }
    }
    Ok(out)
}

impl ObjectCard {
    /// Builds a card: keypoints of [`mesh_keypoints`] (FPS over the surface vertices, plus surface samples
    /// when the mesh has fewer than N), their normals, k-NN graph, `t_ppr`, and `p_sym` when the object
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
        let kp = mesh_keypoints(mesh, params.n, mesh_path)?;
        Ok(Self::from_keypoints(
            obj_id,
            kp.points,
            kp.normals,
            kp.vertex_ids,
            info,
            params,
            source,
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

    /// Keypoints that are surface samples, not mesh vertices (`vertex_ids` -1).
    pub fn keypoints_from_samples(&self) -> usize {
        self.vertex_ids.iter().filter(|&&v| v == -1).count()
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
            keypoints_from_samples: self.keypoints_from_samples(),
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
        if let Ok(v) = serde_json::from_str::<CardVersion>(&text) {
            if v.card_format_version != CARD_FORMAT_VERSION {
                return Err(ObjectError::unusable(
                    &json_path,
                    format!(
                        "card format version {} (this binary reads {CARD_FORMAT_VERSION}): run `prepare` again",
                        v.card_format_version
                    ),
                ));
            }
        }
        let js: CardJson = serde_json::from_str(&text).map_err(|e| {
            ObjectError::malformed(
                &json_path,
                format!("line {} column {}", e.line(), e.column()),
                e.to_string(),
            )
        })?;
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
        // -1 marks a surface sample, which only a mesh card has (a set's keypoints are vertices).
        let lowest = if js.recon.is_some() { 0 } else { -1 };
        if vertex_ids.iter().any(|&v| v < lowest) {
            return Err(ObjectError::malformed(
                &npz_path,
                "vertex_ids",
                format!("an entry is below {lowest}"),
            ));
        }
        let from_samples = vertex_ids.iter().filter(|&&v| v == -1).count();
        if from_samples != js.keypoints_from_samples {
            return Err(ObjectError::malformed(
                &json_path,
                "keypoints_from_samples",
                format!(
                    "is {}, but {} has {from_samples} vertex_ids of -1",
                    js.keypoints_from_samples,
                    npz_path.display()
                ),
            ));
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::builtin::Builtin;

    fn source() -> CardSource {
        CardSource {
            file: "test".into(),
            sha256: String::new(),
        }
    }

    /// A mesh with at least N surface vertices: keypoints, normals and vertex ids are exactly those of FPS
    /// over the surface vertices alone (the version-1 rule), and no keypoint is a sample.
    #[test]
    fn a_mesh_with_enough_vertices_keeps_fps_over_its_vertices() {
        let mut mesh = Builtin::Rock.mesh();
        // A stray vertex off every face, far out: never a candidate.
        mesh.positions.push(DVec3::splat(1e4));
        mesh.normals.push(DVec3::ZERO);
        let info = ModelInfo::compute(&mesh.positions);
        let surface = surface_vertices(&mesh);
        assert_eq!(surface.len(), mesh.positions.len() - 1);
        for n in [64, 256, surface.len()] {
            let params = CardParams {
                n,
                ..CardParams::default()
            };
            let card = ObjectCard::build(1, &mesh, &info, params, source(), Path::new("rock"))
                .expect("builds");
            let pts: Vec<DVec3> = surface.iter().map(|&i| mesh.positions[i]).collect();
            let ids: Vec<i64> = farthest_point_sampling(&pts, n)
                .ids
                .iter()
                .map(|&k| surface[k] as i64)
                .collect();
            assert_eq!(card.vertex_ids, ids, "n = {n}");
            for (j, &v) in ids.iter().enumerate() {
                assert_eq!(card.keypoints[j], f32_round(mesh.positions[v as usize]));
                assert_eq!(card.normals[j], f32_round(mesh.normals[v as usize]));
            }
            assert_eq!(card.keypoints_from_samples(), 0);
            assert_eq!(card.to_json(false, 0.0).keypoints_from_samples, 0);
        }
    }

    #[test]
    fn sample_counts_give_max_4n_10000_candidates() {
        assert_eq!(keypoint_sample_count(512, 512), 0);
        assert_eq!(keypoint_sample_count(512, 600), 0);
        assert_eq!(keypoint_sample_count(512, 507), 10_000 - 507);
        assert_eq!(keypoint_sample_count(4096, 100), 4 * 4096 - 100);
    }

    /// A tetrahedron (4 vertices) with N = 16: vertices and samples, each sample on its face with the
    /// face's outward normal, even when the file winds its faces inward (normals from the file).
    #[test]
    fn a_tetrahedron_gets_sample_keypoints_with_face_normals() {
        let p = [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(30.0, 0.0, 0.0),
            DVec3::new(0.0, 30.0, 0.0),
            DVec3::new(0.0, 0.0, 30.0),
        ];
        // Inward winding: the geometric normals point in; the vertex normals (read) point out.
        let mut mesh = Mesh {
            positions: p.to_vec(),
            triangles: vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]],
            ..Mesh::default()
        };
        let centre = p.iter().sum::<DVec3>() / 4.0;
        mesh.normals = p.iter().map(|v| (*v - centre).normalize()).collect();
        mesh.finish(Path::new("tetra")).unwrap();
        let info = ModelInfo::compute(&mesh.positions);
        let params = CardParams {
            n: 16,
            k: 4,
            c: 0.85,
        };
        let kp = mesh_keypoints(&mesh, 16, Path::new("tetra")).unwrap();
        assert_eq!(kp.points.len(), 16);
        assert_eq!(
            kp.from_samples,
            kp.vertex_ids.iter().filter(|&&v| v == -1).count()
        );
        assert!(kp.from_samples >= 12);
        for j in 0..16 {
            let (q, nrm) = (kp.points[j], kp.normals[j]);
            assert!((nrm.length() - 1.0).abs() < 1e-12);
            if kp.vertex_ids[j] >= 0 {
                assert_eq!(q, mesh.positions[kp.vertex_ids[j] as usize]);
                continue;
            }
            // On some face, with that face's outward unit normal.
            let on = mesh.triangles.iter().position(|t| {
                let [a, b, c] = t.map(|v| mesh.positions[v as usize]);
                let g = (b - a).cross(c - a).normalize();
                (q - a).dot(g).abs() < 1e-9 && (nrm - (-g)).length() < 1e-12
            });
            assert!(on.is_some(), "keypoint {j} {q} {nrm}");
            assert!((q - centre).dot(nrm) > 0.0);
        }
        let card =
            ObjectCard::build(1, &mesh, &info, params, source(), Path::new("tetra")).unwrap();
        assert_eq!(card.vertex_ids, kp.vertex_ids);
        assert_eq!(
            card.to_json(false, 0.0).keypoints_from_samples,
            kp.from_samples
        );
        // Reproducible: the seed is fixed.
        assert_eq!(mesh_keypoints(&mesh, 16, Path::new("tetra")).unwrap(), kp);
    }

    #[test]
    fn a_mesh_without_area_is_refused_naming_the_file() {
        // Three collinear vertices on one (degenerate, unfinished) face.
        let mesh = Mesh {
            positions: vec![DVec3::ZERO, DVec3::X, 2.0 * DVec3::X],
            normals: vec![DVec3::Z; 3],
            triangles: vec![[0, 1, 2]],
            ..Mesh::default()
        };
        let info = ModelInfo::compute(&mesh.positions);
        let params = CardParams {
            n: 8,
            k: 2,
            c: 0.85,
        };
        let e = ObjectCard::build(1, &mesh, &info, params, source(), Path::new("flat.ply"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("flat.ply: has no surface area"), "{e}");
        assert!(
            e.contains("3 vertices on faces, fewer than the 8 keypoints"),
            "{e}"
        );
    }
}
