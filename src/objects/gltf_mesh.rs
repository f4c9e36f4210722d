//! glTF 2.0 (`.gltf` + buffers, or `.glb`) reader via `gltf`: all triangle primitives of the default scene,
//! node transforms applied, metallic-roughness base colour texture recorded.

use super::error::{ObjectError, Result};
use super::mesh::Mesh;
use crate::util::bounded_file::read_regular;
use crate::util::file_reference::resolve_reference;
use crate::util::read_limits::ReadPolicy;
use glam::{DMat4, DVec3, Mat4};
use std::path::Path;

/// Reads a glTF or GLB file into one mesh (in the file's units; apply a scale to reach mm) under
/// `policy`: buffer and image URIs resolve through [`resolve_reference`] (confined in `serve`), the node
/// graph must be a forest (a cycle or a node with two parents is refused, so traversal ends), and the
/// vertex and face counts are checked against the limits.
pub fn read_gltf(path: &Path, policy: &ReadPolicy) -> Result<Mesh> {
    let bytes = read_regular(path).map_err(|e| ObjectError::io(path, e))?;
    check_primitive_accessors(path, &bytes)?;
    let gltf = gltf::Gltf::from_slice(&bytes)
        .map_err(|e| ObjectError::malformed(path, "document", e.to_string()))?;
    let buffers = load_buffers(path, &gltf, policy)?;
    let mut reader = GltfReader {
        path,
        policy,
        buffers: &buffers,
        mesh: Mesh::default(),
        colors: Vec::new(),
        uvs: Vec::new(),
        all_normals: true,
        any_uv: false,
        any_color: false,
        vertices: 0,
        faces: 0,
    };
    reader.read_scene(&gltf.document)?;
    reader.into_mesh()
}

/// The data of every buffer, in order: the GLB binary chunk, a base64 data URI or a file beside the
/// glTF; each must hold at least the bytes it declares.
fn load_buffers(path: &Path, gltf: &gltf::Gltf, policy: &ReadPolicy) -> Result<Vec<Vec<u8>>> {
    let mut buffers: Vec<Vec<u8>> = Vec::new();
    for b in gltf.document.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => gltf.blob.clone().ok_or_else(|| {
                ObjectError::malformed(
                    path,
                    format!("buffers[{}]", b.index()),
                    "refers to the GLB binary chunk, which is missing",
                )
            })?,
            gltf::buffer::Source::Uri(uri) => load_buffer_uri(path, b.index(), uri, policy)?,
        };
        if data.len() < b.length() {
            return Err(ObjectError::malformed(
                path,
                format!("buffers[{}]", b.index()),
                format!(
                    "declares {} bytes but {} are present (truncated?)",
                    b.length(),
                    data.len()
                ),
            ));
        }
        buffers.push(data);
    }
    Ok(buffers)
}

/// The bytes of buffer `index` given by `uri`: a base64 data URI decoded, or the file it names read.
fn load_buffer_uri(path: &Path, index: usize, uri: &str, policy: &ReadPolicy) -> Result<Vec<u8>> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let b64 = rest.split_once(";base64,").map(|x| x.1).ok_or_else(|| {
            ObjectError::malformed(
                path,
                format!("buffers[{index}].uri"),
                "only base64 data URIs are supported",
            )
        })?;
        decode_base64(b64).ok_or_else(|| {
            ObjectError::malformed(path, format!("buffers[{index}].uri"), "invalid base64 data")
        })
    } else {
        let at = format!("buffers[{index}].uri");
        let file = resolve_uri(path, &at, uri, policy)?;
        read_regular(&file).map_err(|e| ObjectError::malformed(path, &at, format!("`{uri}` {e}")))
    }
}

/// Walks a glTF document's node forest and collects its triangle primitives into one mesh.
struct GltfReader<'a> {
    path: &'a Path,
    policy: &'a ReadPolicy,
    buffers: &'a [Vec<u8>],
    mesh: Mesh,
    colors: Vec<[f32; 4]>,
    uvs: Vec<[f32; 2]>,
    /// Whether every primitive so far has normals.
    all_normals: bool,
    any_uv: bool,
    any_color: bool,
    /// Vertices and faces read so far, for the limits.
    vertices: u64,
    faces: u64,
}

impl<'a> GltfReader<'a> {
    /// Reads the meshes of the default scene's nodes (the first scene, or all nodes when there is no
    /// scene) with their world transforms; a node reached twice is an error.
    fn read_scene(&mut self, document: &gltf::Document) -> Result<()> {
        let mut stack: Vec<(gltf::Node, DMat4)> = match document
            .default_scene()
            .or_else(|| document.scenes().next())
        {
            Some(scene) => scene.nodes().map(|n| (n, DMat4::IDENTITY)).collect(),
            None => document.nodes().map(|n| (n, DMat4::IDENTITY)).collect(),
        };
        let node_count = document.nodes().len();
        let mut reached = vec![false; node_count];
        while let Some((node, parent)) = stack.pop() {
            if std::mem::replace(&mut reached[node.index()], true) {
                return Err(ObjectError::malformed(
                    self.path,
                    format!("nodes[{}]", node.index()),
                    "is reached twice: the node graph has a cycle or a node with two parents (glTF \
                     requires a forest)",
                ));
            }
            let local = Mat4::from_cols_array_2d(&node.transform().matrix()).as_dmat4();
            let world = parent * local;
            for child in node.children() {
                stack.push((child, world));
            }
            let Some(gm) = node.mesh() else { continue };
            let normal_m = world.inverse().transpose();
            for prim in gm.primitives() {
                self.read_primitive(&gm, &prim, world, normal_m)?;
            }
        }
        Ok(())
    }

    /// Appends one primitive of mesh `gm`, transformed by `world` (normals by `normal_m`, its inverse
    /// transpose): its vertex attributes, its base colour texture (the first one found) and its triangles.
    fn read_primitive(
        &mut self,
        gm: &gltf::Mesh,
        prim: &gltf::Primitive,
        world: DMat4,
        normal_m: DMat4,
    ) -> Result<()> {
        let path = self.path;
        let loc = format!("meshes[{}].primitives[{}]", gm.index(), prim.index());
        let buffers = self.buffers;
        let reader = prim.reader(|b| buffers.get(b.index()).map(|v| v.as_slice()));
        let positions: Vec<[f32; 3]> = reader
            .read_positions()
            .ok_or_else(|| ObjectError::malformed(path, &loc, "has no POSITION attribute"))?
            .collect();
        self.vertices += positions.len() as u64;
        self.check_limits(&loc)?;
        let base = self.mesh.positions.len() as u32;
        let n = positions.len() as u32;
        for p in &positions {
            self.mesh.positions.push(world.transform_point3(DVec3::new(
                p[0] as f64,
                p[1] as f64,
                p[2] as f64,
            )));
        }
        self.push_normals(reader.read_normals(), normal_m);
        match reader.read_tex_coords(0) {
            Some(t) => {
                self.any_uv = true;
                self.uvs.extend(t.into_f32());
            }
            None => self.uvs.extend(std::iter::repeat_n([0.0, 0.0], n as usize)),
        }
        let base_color = prim.material().pbr_metallic_roughness().base_color_factor();
        self.push_colors(
            reader.read_colors(0).map(|c| c.into_rgba_f32()),
            base_color,
            n,
        );
        self.record_texture(prim)?;
        let idx: Vec<u32> = match reader.read_indices() {
            Some(i) => i.into_u32().collect(),
            None => (0..n).collect(),
        };
        self.faces += (idx.len() / 3) as u64;
        self.check_limits(&loc)?;
        if let Some(bad) = idx.iter().find(|&&i| i >= n) {
            return Err(ObjectError::malformed(
                path,
                &loc,
                format!("index {bad} is out of range (the primitive has {n} vertices)"),
            ));
        }
        push_triangles(&mut self.mesh, prim.mode(), &idx, base).map_err(|m| {
            ObjectError::malformed(path, &loc, format!("mode {m:?} has no triangles to read"))
        })
    }

    /// Checks the vertices and faces read so far against the limits (`loc`: the primitive).
    fn check_limits(&self, loc: &str) -> Result<()> {
        self.policy
            .limits
            .check_mesh(self.vertices, self.faces)
            .map_err(|e| ObjectError::malformed(self.path, loc, e.to_string()))
    }

    /// Appends a primitive's normals transformed by `normal_m` (the inverse transpose of its world
    /// transform) and renormalised; a primitive without normals drops the mesh's normals at the end.
    fn push_normals(&mut self, normals: Option<impl Iterator<Item = [f32; 3]>>, normal_m: DMat4) {
        match normals {
            Some(ns) => {
                for nn in ns {
                    let v = normal_m.transform_vector3(DVec3::new(
                        nn[0] as f64,
                        nn[1] as f64,
                        nn[2] as f64,
                    ));
                    self.mesh.normals.push(v.normalize_or_zero());
                }
            }
            None => self.all_normals = false,
        }
    }

    /// Appends a primitive's `n` vertex colours times its material's base colour factor, or the factor
    /// alone where it has none (the mesh has colours once any is not white).
    fn push_colors(
        &mut self,
        colors: Option<impl Iterator<Item = [f32; 4]>>,
        base_color: [f32; 4],
        n: u32,
    ) {
        match colors {
            Some(c) => {
                self.any_color = true;
                self.colors.extend(c.map(|c| {
                    [
                        c[0] * base_color[0],
                        c[1] * base_color[1],
                        c[2] * base_color[2],
                        c[3] * base_color[3],
                    ]
                }));
            }
            None => {
                if base_color != [1.0, 1.0, 1.0, 1.0] {
                    self.any_color = true;
                }
                self.colors
                    .extend(std::iter::repeat_n(base_color, n as usize));
            }
        }
    }

    /// Records the file of a primitive's base colour texture as the mesh texture, unless one is
    /// recorded already or the image is embedded (a data URI or a buffer view).
    fn record_texture(&mut self, prim: &gltf::Primitive) -> Result<()> {
        if self.mesh.texture.is_some() {
            return Ok(());
        }
        if let Some(info) = prim
            .material()
            .pbr_metallic_roughness()
            .base_color_texture()
        {
            if let gltf::image::Source::Uri { uri, .. } = info.texture().source().source() {
                if !uri.starts_with("data:") {
                    let at = format!("images[{}].uri", info.texture().source().index());
                    self.mesh.texture = Some(resolve_uri(self.path, &at, uri, self.policy)?);
                }
            }
        }
        Ok(())
    }

    /// The finished mesh: normals only if every primitive had them, uvs and colours if any had them.
    fn into_mesh(self) -> Result<Mesh> {
        let mut mesh = self.mesh;
        if !self.all_normals {
            mesh.normals.clear();
        }
        if self.any_uv {
            mesh.uvs = Some(self.uvs);
        }
        if self.any_color {
            mesh.colors = Some(self.colors);
        }
        mesh.finish(self.path)?;
        Ok(mesh)
    }
}

/// Appends the triangles of a primitive's (in-range) indices `idx` in `mode`, offset by `base`; the error
/// is a mode without triangles.
fn push_triangles(
    mesh: &mut Mesh,
    mode: gltf::mesh::Mode,
    idx: &[u32],
    base: u32,
) -> std::result::Result<(), gltf::mesh::Mode> {
    use gltf::mesh::Mode;
    match mode {
        Mode::Triangles => {
            for t in idx.chunks_exact(3) {
                mesh.triangles.push([base + t[0], base + t[1], base + t[2]]);
            }
        }
        Mode::TriangleStrip => {
            for k in 2..idx.len() {
                let (a, b) = if k % 2 == 0 {
                    (idx[k - 2], idx[k - 1])
                } else {
                    (idx[k - 1], idx[k - 2])
                };
                mesh.triangles.push([base + a, base + b, base + idx[k]]);
            }
        }
        Mode::TriangleFan => {
            for k in 2..idx.len() {
                mesh.triangles
                    .push([base + idx[0], base + idx[k - 1], base + idx[k]]);
            }
        }
        other => return Err(other),
    }
    Ok(())
}

/// Checks that every primitive's attribute, index and morph-target accessor exists, before `gltf`
/// validates the document: gltf-json 1.4's validation indexes the POSITION accessor unchecked and
/// panics on an out-of-range one.
fn check_primitive_accessors(path: &Path, bytes: &[u8]) -> Result<()> {
    let json: &[u8] = if bytes.starts_with(b"glTF") {
        match gltf::Glb::from_slice(bytes) {
            Ok(glb) => return check_root_accessors(path, &glb.json),
            Err(e) => return Err(ObjectError::malformed(path, "document", e.to_string())),
        }
    } else {
        bytes
    };
    check_root_accessors(path, json)
}

fn check_root_accessors(path: &Path, json: &[u8]) -> Result<()> {
    let root = gltf::json::Root::from_slice(json)
        .map_err(|e| ObjectError::malformed(path, "document", e.to_string()))?;
    let n = root.accessors.len();
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            let targets = prim.targets.iter().flatten().flat_map(|t| {
                [&t.positions, &t.normals, &t.tangents]
                    .into_iter()
                    .flatten()
                    .map(|i| i.value())
            });
            let used = prim
                .attributes
                .values()
                .map(|i| i.value())
                .chain(prim.indices.iter().map(|i| i.value()))
                .chain(targets);
            for a in used {
                if a >= n {
                    return Err(ObjectError::malformed(
                        path,
                        format!("meshes[{m}].primitives[{p}]"),
                        format!("refers to accessor {a}, but the file has {n}"),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// The file a glTF URI reference (`at`: its JSON location) names: %-escapes decoded, then resolved
/// against the glTF's folder under `policy`.
fn resolve_uri(
    path: &Path,
    at: &str,
    uri: &str,
    policy: &ReadPolicy,
) -> Result<std::path::PathBuf> {
    let uri =
        percent_decode(uri).ok_or_else(|| ObjectError::malformed(path, at, "bad %-escape"))?;
    resolve_reference(path, &uri, policy.confine_references)
        .map_err(|e| ObjectError::malformed(path, at, e.to_string()))
}

/// Decodes the `%XX` escapes of a URI reference (glTF URIs are RFC 3986 references).
fn percent_decode(uri: &str) -> Option<String> {
    let b = uri.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = std::str::from_utf8(b.get(i + 1..i + 3)?).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

/// Standard base64 (RFC 4648, padding optional).
fn decode_base64(s: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(s.len() * 3 / 4);
    let mut acc = 0u32;
    let mut bits = 0u32;
    for c in s.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            b'=' => break,
            b'\r' | b'\n' | b' ' => continue,
            _ => return None,
        } as u32;
        acc = (acc << 6) | v;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    #[test]
    fn base64_decodes() {
        assert_eq!(super::decode_base64("aGVsbG8=").unwrap(), b"hello");
        assert_eq!(super::decode_base64("AAEC").unwrap(), vec![0, 1, 2]);
        assert!(super::decode_base64("a*b").is_none());
        assert_eq!(super::percent_decode("a%20b.bin").unwrap(), "a b.bin");
        assert!(super::percent_decode("a%2").is_none());
    }
}
