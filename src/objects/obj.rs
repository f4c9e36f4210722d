//! Wavefront OBJ (+MTL) reader via `tobj`, with a line-precise diagnosis when `tobj` rejects a file.

use super::error::{ObjectError, Result};
use super::mesh::Mesh;
use crate::util::bounded_file::read_regular;
use crate::util::file_reference::resolve_reference;
use crate::util::read_limits::{ReadLimits, ReadPolicy};
use glam::DVec3;
use std::cell::RefCell;
use std::path::{Path, PathBuf};

/// Most `mtllib` files one OBJ may load (a file repeating one `mtllib` line loads it once).
const MAX_MTL_FILES: usize = 64;

/// Reads an OBJ file under `policy`; all groups are merged into one mesh, polygons triangulated. The first
/// material with a diffuse texture (`map_Kd`) gives the texture; a material's `Kd` becomes the vertex
/// colour. `mtllib` and `map_Kd` resolve through [`resolve_reference`] (confined in `serve`), and MTL
/// files are opened only when they are regular files.
pub fn read_obj(path: &Path, policy: &ReadPolicy) -> Result<Mesh> {
    let text = read_regular(path).map_err(|e| ObjectError::io(path, e))?;
    check_counts(path, &text, &policy.limits)?;
    let opts = tobj::LoadOptions {
        single_index: true,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
    };
    // The first refused reference (absolute, `..`, outside, not a regular file) fails the load; tobj only
    // sees an empty material list for it.
    let refused: RefCell<Option<ObjectError>> = RefCell::new(None);
    let loaded: RefCell<Vec<PathBuf>> = RefCell::new(Vec::new());
    let material_loader = |name: &Path| -> tobj::MTLLoadResult {
        let empty = || Ok((Vec::new(), Default::default()));
        let reference = name.to_string_lossy();
        let file = match resolve_reference(path, &reference, policy.confine_references) {
            Ok(f) => f,
            Err(e) if e.missing => return Err(tobj::LoadError::OpenFileFailed),
            Err(e) => {
                refused.borrow_mut().get_or_insert(ObjectError::malformed(
                    path,
                    "mtllib",
                    e.to_string(),
                ));
                return empty();
            }
        };
        let mut seen = loaded.borrow_mut();
        if seen.contains(&file) {
            return empty();
        }
        if seen.len() >= MAX_MTL_FILES {
            refused.borrow_mut().get_or_insert(ObjectError::malformed(
                path,
                "mtllib",
                format!("more than {MAX_MTL_FILES} material libraries"),
            ));
            return empty();
        }
        seen.push(file.clone());
        match read_regular(&file) {
            // tobj 4 panics on a colour line with fewer than three numbers: refuse those first.
            Ok(bytes) if short_colour_line(&bytes) => Err(tobj::LoadError::MaterialParseError),
            Ok(bytes) => tobj::load_mtl_buf(&mut std::io::Cursor::new(bytes)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                Err(tobj::LoadError::OpenFileFailed)
            }
            Err(e) => {
                refused.borrow_mut().get_or_insert(ObjectError::malformed(
                    path,
                    "mtllib",
                    format!("`{reference}` {e}"),
                ));
                empty()
            }
        }
    };
    let loaded_obj =
        tobj::load_obj_buf(&mut std::io::Cursor::new(&text[..]), &opts, material_loader);
    if let Some(e) = refused.into_inner() {
        return Err(e);
    }
    let (models, materials) = match loaded_obj {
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
                let file = resolve_reference(path, tex, policy.confine_references)
                    .map_err(|e| ObjectError::malformed(path, "map_Kd", e.to_string()))?;
                mesh.texture = Some(file);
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

/// Whether an MTL has a `Ka`/`Kd`/`Ks`/`Ke` line without three numbers (tobj would panic on it).
fn short_colour_line(mtl: &[u8]) -> bool {
    String::from_utf8_lossy(mtl).lines().any(|line| {
        let mut w = line.split_whitespace();
        matches!(w.next(), Some("Ka" | "Kd" | "Ks" | "Ke"))
            && w.take(3).filter(|t| t.parse::<f32>().is_ok()).count() < 3
    })
}

/// Counts `v` and `f` lines against the mesh limits before `tobj` builds anything.
fn check_counts(path: &Path, text: &[u8], limits: &ReadLimits) -> Result<()> {
    let (mut v, mut f) = (0u64, 0u64);
    for line in text.split(|&b| b == b'\n') {
        let line = line.trim_ascii_start();
        if line.starts_with(b"v ") || line.starts_with(b"v\t") {
            v += 1;
        } else if line.starts_with(b"f ") || line.starts_with(b"f\t") {
            f += 1;
        }
    }
    limits
        .check_mesh(v, f)
        .map_err(|e| ObjectError::malformed(path, "file", e.to_string()))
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
