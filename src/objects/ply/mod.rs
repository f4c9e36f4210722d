//! PLY reader: ASCII and binary (both endiannesses), BOP property names, vertex colours,
//! `texture_u/texture_v` with `comment TextureFile`. Written for precise errors: every failure names the
//! file and the header line, data line (ASCII) or element index and byte offset (binary).

mod body;
mod header;
mod mesh_reader;
mod write;

pub use write::write_ply_binary;

use crate::objects::error::{ObjectError, Result};
use crate::objects::mesh::Mesh;
use crate::util::bounded_file::read_regular;
use crate::util::read_limits::{ReadLimits, ReadPolicy};
use body::open_body;
use header::{parse_header, Header};
use mesh_reader::{MeshReader, VertexLayout};
use std::path::Path;

/// Reads a PLY mesh under `policy` (limits, confinement of `comment TextureFile`). Polygons are
/// triangulated as fans; other elements are skipped.
pub fn read_ply(path: &Path, policy: &ReadPolicy) -> Result<Mesh> {
    let bytes = read_regular(path).map_err(|e| ObjectError::io(path, e))?;
    parse_ply(path, &bytes, policy)
}

/// Checks the header's vertex and face counts against the mesh limits.
fn check_caps(path: &Path, header: &Header, limits: &ReadLimits) -> Result<()> {
    let count = |name: &str| {
        header
            .elements
            .iter()
            .filter(|e| e.name == name)
            .map(|e| e.count as u64)
            .sum::<u64>()
    };
    limits
        .check_mesh(count("vertex"), count("face"))
        .map_err(|e| ObjectError::malformed(path, "header", e.to_string()))
}

/// Parses PLY bytes; `path` names the file in errors and anchors `comment TextureFile`.
pub fn parse_ply(path: &Path, bytes: &[u8], policy: &ReadPolicy) -> Result<Mesh> {
    let header = parse_header(path, bytes)?;
    let body_bytes = &bytes[header.body_start..];
    check_caps(path, &header, &policy.limits)?;
    let body = open_body(path, &header, body_bytes)?;
    let layout = VertexLayout::of(path, &header)?;
    let mut reader = MeshReader {
        path,
        body,
        format: header.format,
        body_len: body_bytes.len(),
        layout,
        mesh: Mesh::default(),
        normals: Vec::new(),
        colors: Vec::new(),
        uvs: Vec::new(),
        saw_face: false,
    };
    for el in &header.elements {
        reader.read_element(el)?;
    }
    reader.body.finish()?;
    reader.into_mesh(header.texture_file, policy)
}
