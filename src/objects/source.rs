//! Object sources: where an object's mesh comes from. Every layer above `objects` takes a card plus the
//! mesh to draw, never a raw file.

use super::builtin::Builtin;
use super::error::{ObjectError, Result};
use super::gltf_mesh::read_gltf;
use super::mesh::Mesh;
use super::obj::read_obj;
use super::ply::{read_ply, write_ply_binary};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// An object's mesh source.
#[derive(Debug, Clone, PartialEq)]
pub enum ObjectSource {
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

impl ObjectSource {
    pub fn load(&self) -> Result<LoadedMesh> {
        match self {
            ObjectSource::Cad { path, scale } => {
                let bytes = std::fs::read(path).map_err(|e| ObjectError::io(path, e))?;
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
                Ok(LoadedMesh {
                    mesh,
                    label: path.display().to_string(),
                    sha256: sha256_hex(&bytes),
                })
            }
            ObjectSource::Builtin(b) => {
                let mesh = b.mesh();
                let mut ply = Vec::new();
                write_ply_binary(&mesh, &mut ply);
                Ok(LoadedMesh {
                    mesh,
                    label: format!("builtin:{}", b.name()),
                    sha256: sha256_hex(&ply),
                })
            }
        }
    }
}

/// Loads a mesh by its extension: `.ply`, `.obj`, `.gltf`, `.glb`.
pub fn load_mesh_file(path: &Path) -> Result<Mesh> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "ply" => read_ply(path),
        "obj" => read_obj(path),
        "gltf" | "glb" => read_gltf(path),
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
