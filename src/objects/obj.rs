//! Wavefront OBJ (+MTL) reader via `tobj`, with a line-precise diagnosis when `tobj` rejects a file.

use super::error::{ObjectError, Result};
use super::mesh::Mesh;
use glam::DVec3;
use std::path::Path;

/// Reads an OBJ file; all groups are merged into one mesh, polygons triangulated. The first material
/// with a diffuse texture (`map_Kd`) gives the texture; a material's `Kd` becomes the vertex colour.
pub fn read_obj(path: &Path) -> Result<Mesh> {
    let text = std::fs::read(path).map_err(|e| ObjectError::io(path, e))?;
    let opts = tobj::LoadOptions {
        single_index: true,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
    };
    let (models, materials) = match tobj::load_obj(path, &opts) {
        Ok(r) => r,
        Err(e) => {
            let location = locate_obj_problem(&String::from_utf8_lossy(&text))
                .map(|(line, why)| (format!("line {line}"), format!("{e}: {why}")))
                .unwrap_or_else(|| ("file".to_string(), e.to_string()));
            return Err(ObjectError::malformed(path, location.0, location.1));
        }
    };
    // A missing or broken MTL file leaves the mesh untextured rather than failing the load.
    let materials = materials.unwrap_or_default();
    let mut mesh = Mesh::default();
    let mut colors = Vec::new();
    let mut uvs = Vec::new();
    let mut any_uv = false;
    let mut any_color = false;
    for m in &models {
        let tm = &m.mesh;
        let base = mesh.positions.len() as u32;
        let nv = tm.positions.len() / 3;
        let material = tm.material_id.and_then(|i| materials.get(i));
        let kd = material.and_then(|mat| mat.diffuse);
        if mesh.texture.is_none() {
            if let Some(tex) = material.and_then(|mat| mat.diffuse_texture.as_ref()) {
                mesh.texture = Some(path.parent().unwrap_or(Path::new(".")).join(tex));
            }
        }
        for i in 0..nv {
            mesh.positions.push(DVec3::new(
                tm.positions[3 * i] as f64,
                tm.positions[3 * i + 1] as f64,
                tm.positions[3 * i + 2] as f64,
            ));
            if tm.normals.len() == tm.positions.len() {
                mesh.normals.push(DVec3::new(
                    tm.normals[3 * i] as f64,
                    tm.normals[3 * i + 1] as f64,
                    tm.normals[3 * i + 2] as f64,
                ));
            }
            if tm.texcoords.len() == 2 * nv {
                any_uv = true;
                uvs.push([tm.texcoords[2 * i], tm.texcoords[2 * i + 1]]);
            } else {
                uvs.push([0.0, 0.0]);
            }
            if tm.vertex_color.len() == tm.positions.len() {
                any_color = true;
                colors.push([
                    tm.vertex_color[3 * i],
                    tm.vertex_color[3 * i + 1],
                    tm.vertex_color[3 * i + 2],
                    1.0,
                ]);
            } else if let Some(kd) = kd {
                any_color = true;
                colors.push([kd[0], kd[1], kd[2], 1.0]);
            } else {
                colors.push([1.0, 1.0, 1.0, 1.0]);
            }
        }
        for t in tm.indices.chunks_exact(3) {
            mesh.triangles.push([base + t[0], base + t[1], base + t[2]]);
        }
    }
    if mesh.normals.len() != mesh.positions.len() {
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

/// Finds the first line `tobj` would reject and says why (tobj's errors carry no line numbers).
fn locate_obj_problem(text: &str) -> Option<(usize, String)> {
    let (mut nv, mut nvt, mut nvn) = (0i64, 0i64, 0i64);
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        let mut w = line.split_whitespace();
        let Some(key) = w.next() else { continue };
        let rest: Vec<&str> = w.collect();
        let floats = |lo: usize, hi: usize| -> Option<String> {
            if rest.len() < lo || rest.len() > hi {
                return Some(format!(
                    "`{key}` needs {lo} to {hi} numbers, found {}",
                    rest.len()
                ));
            }
            rest.iter()
                .find(|t| t.parse::<f32>().is_err())
                .map(|t| format!("`{t}` is not a number"))
        };
        let problem = match key {
            "v" => {
                nv += 1;
                floats(3, 7)
            }
            "vt" => {
                nvt += 1;
                floats(1, 3)
            }
            "vn" => {
                nvn += 1;
                floats(3, 3)
            }
            "f" => {
                if rest.len() < 3 {
                    Some(format!(
                        "a face needs at least 3 vertices, found {}",
                        rest.len()
                    ))
                } else {
                    rest.iter().find_map(|corner| {
                        corner
                            .split('/')
                            .zip([nv, nvt, nvn])
                            .find_map(|(idx, count)| {
                                if idx.is_empty() {
                                    return None;
                                }
                                match idx.parse::<i64>() {
                                    Err(_) => Some(format!("`{corner}` is not a face index")),
                                    Ok(0) => Some("face indices start at 1".to_string()),
                                    Ok(k) if k > count || -k > count => Some(format!(
                                        "index {k} refers past the {count} elements defined so far"
                                    )),
                                    Ok(_) => None,
                                }
                            })
                    })
                }
            }
            _ => None,
        };
        if let Some(p) = problem {
            return Some((i + 1, p));
        }
    }
    None
}
