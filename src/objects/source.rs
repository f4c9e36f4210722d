//! Object sources (DESIGN section 2): where an object comes from — one mesh (a CAD file or a built-in),
//! or a reconstruction set of meshes. Every layer above `objects` takes a card plus the mesh to draw,
//! never a raw file.

use super::builtin::Builtin;
use super::error::{ObjectError, Result};
use super::gltf_mesh::read_gltf;
use super::mesh::Mesh;
use super::obj::read_obj;
use super::ply::{read_ply, write_ply_binary};
use crate::util::bounded_file::read_regular;
use crate::util::read_limits::ReadPolicy;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// Where an object comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum ObjectSource {
    /// One mesh, drawn for every pose.
    Mesh(MeshSource),
    /// A reconstruction set (DESIGN section 11; [`super::recon_set`]), by its manifest: one mesh per input
    /// view, and each pose draws the nearest view's. Its keypoints need the ray tracer, a layer above
    /// `objects`, so `pipeline::recon::ReconObject` makes it ready.
    ReconSet { manifest: PathBuf },
}

/// An object that is one mesh.
#[derive(Debug, Clone, PartialEq)]
pub enum MeshSource {
    /// A CAD mesh file (PLY, OBJ, glTF/GLB) with a scale to millimetres.
    Cad { path: PathBuf, scale: f64 },
    /// A procedural built-in object.
    Builtin(Builtin),
}

/// A loaded mesh with the identity of its bytes.
#[derive(Debug, Clone)]
pub struct LoadedMesh {
    pub mesh: Mesh,
    /// `path` for files, `builtin:<name>` otherwise.
    pub label: String,
    pub sha256: String,
}

impl MeshSource {
    /// The mesh, scaled to millimetres.
    pub fn mesh(&self) -> Result<Mesh> {
        match self {
            MeshSource::Cad { path, scale } => {
                let mut mesh = load_mesh_file(path)?;
                if !(scale.is_finite() && *scale > 0.0) {
                    return Err(ObjectError::parameter(
                        "scale",
                        format!("must be > 0, got {scale}"),
                    ));
                }
                if *scale != 1.0 {
                    mesh.scale(*scale);
                }
                Ok(mesh)
            }
            MeshSource::Builtin(b) => Ok(b.mesh()),
        }
    }

    /// [`MeshSource::mesh`] with its label and the sha256 of its bytes (the file, or a built-in's binary
    /// PLY), which a card records.
    pub fn load(&self) -> Result<LoadedMesh> {
        let (mesh, bytes) = match self {
            MeshSource::Cad { path, .. } => {
                let bytes = read_regular(path).map_err(|e| ObjectError::io(path, e))?;
                (self.mesh()?, bytes)
            }
            MeshSource::Builtin(b) => {
                let mesh = b.mesh();
                let mut ply = Vec::new();
                write_ply_binary(&mesh, &mut ply);
                (mesh, ply)
            }
        };
        Ok(LoadedMesh {
            mesh,
            label: self.path().display().to_string(),
            sha256: sha256_hex(&bytes),
        })
    }

    /// The path a card's errors and `mesh_path` name, and the loaded mesh's label: the file, or
    /// `builtin:<name>`.
    pub fn path(&self) -> PathBuf {
        match self {
            MeshSource::Cad { path, .. } => path.clone(),
            MeshSource::Builtin(b) => PathBuf::from(format!("builtin:{}", b.name())),
        }
    }

    /// Model info when none is given: a built-in's exact one, else computed from `mesh`.
    pub fn model_info(&self, mesh: &Mesh) -> super::model_info::ModelInfo {
        match self {
            MeshSource::Builtin(b) => b.model_info(mesh),
            MeshSource::Cad { .. } => super::model_info::ModelInfo::compute(&mesh.positions),
        }
    }
}

/// Loads a mesh by its extension: `.ply`, `.obj`, `.gltf`, `.glb`, under the process's read policy.
pub fn load_mesh_file(path: &Path) -> Result<Mesh> {
    load_mesh_file_with(path, &ReadPolicy::current())
}

/// [`load_mesh_file`] under an explicit policy (limits, confinement of the files a mesh refers to).
pub fn load_mesh_file_with(path: &Path, policy: &ReadPolicy) -> Result<Mesh> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "ply" => read_ply(path, policy),
        "obj" => read_obj(path, policy),
        "gltf" | "glb" => read_gltf(path, policy),
        other => Err(ObjectError::unusable(
            path,
            format!("unsupported mesh format `.{other}` (expected .ply, .obj, .gltf or .glb)"),
        )),
    }
}

pub fn sha256_hex(bytes: &[u8]) -> String {
    let d = Sha256::digest(bytes);
    d.iter().map(|b| format!("{b:02x}")).collect()
}
