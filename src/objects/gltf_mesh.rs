//! glTF 2.0 (`.gltf` + buffers, or `.glb`) reader via `gltf`: all triangle primitives of the default scene,
//! node transforms applied, metallic-roughness base colour texture recorded.

use super::error::{ObjectError, Result};
use super::mesh::Mesh;
use glam::{DMat4, DVec3, Mat4};
use std::path::Path;

/// Reads a glTF or GLB file into one mesh (in the file's units; apply a scale to reach mm).
pub fn read_gltf(path: &Path) -> Result<Mesh> {
    let bytes = std::fs::read(path).map_err(|e| ObjectError::io(path, e))?;
    let gltf = gltf::Gltf::from_slice(&bytes)
        .map_err(|e| ObjectError::malformed(path, "document", e.to_string()))?;
    let dir = path.parent().unwrap_or(Path::new("."));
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
            gltf::buffer::Source::Uri(uri) => {
                if let Some(rest) = uri.strip_prefix("data:") {
                    let b64 = rest.split_once(";base64,").map(|x| x.1).ok_or_else(|| {
                        ObjectError::malformed(
                            path,
                            format!("buffers[{}].uri", b.index()),
                            "only base64 data URIs are supported",
                        )
                    })?;
                    decode_base64(b64).ok_or_else(|| {
                        ObjectError::malformed(
                            path,
                            format!("buffers[{}].uri", b.index()),
                            "invalid base64 data",
                        )
                    })?
                } else {
                    let file = dir.join(uri);
                    std::fs::read(&file).map_err(|e| ObjectError::io(file, e))?
                }
            }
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

    let mut mesh = Mesh::default();
    let mut colors: Vec<[f32; 4]> = Vec::new();
    let mut uvs: Vec<[f32; 2]> = Vec::new();
    let mut all_normals = true;
    let mut any_uv = false;
    let mut any_color = false;
    let mut stack: Vec<(gltf::Node, DMat4)> = match gltf
        .document
        .default_scene()
        .or_else(|| gltf.document.scenes().next())
    {
        Some(scene) => scene.nodes().map(|n| (n, DMat4::IDENTITY)).collect(),
        None => gltf
            .document
            .nodes()
            .map(|n| (n, DMat4::IDENTITY))
            .collect(),
    };
    while let Some((node, parent)) = stack.pop() {
        let local = Mat4::from_cols_array_2d(&node.transform().matrix()).as_dmat4();
        let world = parent * local;
        for child in node.children() {
            stack.push((child, world));
        }
        let Some(gm) = node.mesh() else { continue };
        let normal_m = world.inverse().transpose();
        for prim in gm.primitives() {
            let loc = format!("meshes[{}].primitives[{}]", gm.index(), prim.index());
            let reader = prim.reader(|b| buffers.get(b.index()).map(|v| v.as_slice()));
            let positions: Vec<[f32; 3]> = reader
                .read_positions()
                .ok_or_else(|| ObjectError::malformed(path, &loc, "has no POSITION attribute"))?
                .collect();
            let base = mesh.positions.len() as u32;
            let n = positions.len() as u32;
            for p in &positions {
                mesh.positions.push(world.transform_point3(DVec3::new(
                    p[0] as f64,
                    p[1] as f64,
                    p[2] as f64,
                )));
            }
            match reader.read_normals() {
                Some(ns) => {
                    for nn in ns {
                        let v = normal_m.transform_vector3(DVec3::new(
                            nn[0] as f64,
                            nn[1] as f64,
                            nn[2] as f64,
                        ));
                        mesh.normals.push(v.normalize_or_zero());
                    }
                }
                None => all_normals = false,
            }
            match reader.read_tex_coords(0) {
                Some(t) => {
                    any_uv = true;
                    uvs.extend(t.into_f32());
                }
                None => uvs.extend(std::iter::repeat_n([0.0, 0.0], n as usize)),
            }
            let base_color = prim.material().pbr_metallic_roughness().base_color_factor();
            match reader.read_colors(0) {
                Some(c) => {
                    any_color = true;
                    colors.extend(c.into_rgba_f32().map(|c| {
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
                        any_color = true;
                    }
                    colors.extend(std::iter::repeat_n(base_color, n as usize));
                }
            }
            if mesh.texture.is_none() {
                if let Some(info) = prim
                    .material()
                    .pbr_metallic_roughness()
                    .base_color_texture()
                {
                    if let gltf::image::Source::Uri { uri, .. } = info.texture().source().source() {
                        if !uri.starts_with("data:") {
                            mesh.texture = Some(dir.join(uri));
                        }
                    }
                }
            }
            let idx: Vec<u32> = match reader.read_indices() {
                Some(i) => i.into_u32().collect(),
                None => (0..n).collect(),
            };
            if let Some(bad) = idx.iter().find(|&&i| i >= n) {
                return Err(ObjectError::malformed(
                    path,
                    &loc,
                    format!("index {bad} is out of range (the primitive has {n} vertices)"),
                ));
            }
            use gltf::mesh::Mode;
            match prim.mode() {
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
                other => {
                    return Err(ObjectError::malformed(
                        path,
                        &loc,
                        format!("mode {other:?} has no triangles to read"),
                    ))
                }
            }
        }
    }
    if !all_normals {
        mesh.normals.clear();
    }
    if any_uv {
        mesh.uvs = Some(uvs);
    }
    if any_color {
        mesh.colors = Some(colors);
    }
    mesh.finish(path)?;
    Ok(mesh)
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
    }
}
