//! Keypoints of a reconstruction set from its visible parts (DESIGN section 11; paper: "Extension for
//! CAD-Free Object Pose Estimation": "we use the criteria in Section dual visibility to determine the
//! visible vertices in the corresponding input view, from which we uniformly sample N/m keypoints").
//!
//! Mesh i contributes `floor(N/m)` keypoints (the first `N mod m` meshes one more), chosen by the FPS of
//! DESIGN section 4 over its vertices visible from view i; the union is then reordered by the same FPS so
//! that every prefix stays evenly spread. Visibility is the back-face rule (Eq. visib_inner) from the
//! view's camera centre plus ray-traced self-occlusion, which the caller supplies (the ray tracer lives in
//! a layer above this one).

use super::card::surface_vertices;
use super::error::{ObjectError, Result};
use super::keypoints::{farthest_point_sampling, FpsResult};
use super::mesh::Mesh;
use glam::DVec3;
use std::path::Path;

/// Distance of a view's camera centre from the bbox centre, in object diameters (as `p_sym`'s centres).
pub const VIEW_DISTANCE_DIAMETERS: f64 = 2.0;

/// The camera centre of input view `direction` (unit, object frame): `c - 2 diameter direction`, the
/// camera looking along `direction` at the bbox centre c.
pub fn view_camera_centre(centre: DVec3, diameter: f64, direction: DVec3) -> DVec3 {
    centre - VIEW_DISTANCE_DIAMETERS * diameter * direction.normalize()
}

/// The surface vertices of `mesh` that face `camera` (Eq. visib_inner: `(C - p) . n_p > 0`), ascending.
pub fn camera_facing_vertices(mesh: &Mesh, camera: DVec3) -> Vec<usize> {
    surface_vertices(mesh)
        .into_iter()
        .filter(|&i| (camera - mesh.positions[i]).dot(mesh.normals[i]) > 0.0)
        .collect()
}

/// Keypoints per mesh: `floor(n/m)`, the first `n mod m` meshes one more.
pub fn keypoints_per_view(n: usize, m: usize) -> Vec<usize> {
    (0..m).map(|i| n / m + usize::from(i < n % m)).collect()
}

/// FPS order of all `points` (DESIGN section 4's rule; an emitted point is never emitted again, so
/// duplicated positions still give a permutation).
pub fn fps_order(points: &[DVec3]) -> Vec<usize> {
    farthest_point_sampling(points, points.len()).ids
}

/// The keypoints of a set: positions and normals (object frame), source mesh and vertex id in it.
#[derive(Debug, Clone, PartialEq)]
pub struct ReconKeypoints {
    pub points: Vec<DVec3>,
    pub normals: Vec<DVec3>,
    pub source_mesh: Vec<u32>,
    pub vertex_ids: Vec<i64>,
    pub per_view: Vec<usize>,
}

/// Chooses `n` keypoints from the visible vertices `visible[i]` of each mesh `meshes[i]`; `set` names
/// the set in errors.
pub fn recon_keypoints(
    meshes: &[&Mesh],
    visible: &[Vec<usize>],
    n: usize,
    set: &Path,
) -> Result<ReconKeypoints> {
    let per_view = keypoints_per_view(n, meshes.len());
    let mut cand: Vec<(u32, usize)> = Vec::with_capacity(n);
    for (i, ((mesh, vis), &want)) in meshes.iter().zip(visible).zip(&per_view).enumerate() {
        if vis.len() < want {
            return Err(ObjectError::unusable(
                set,
                format!(
                    "views[{i}]: {} vertices are visible from its own view, fewer than the {want} \
                     keypoints it must give (lower n, or use a finer mesh)",
                    vis.len()
                ),
            ));
        }
        let pts: Vec<DVec3> = vis.iter().map(|&v| mesh.positions[v]).collect();
        let FpsResult {
            ids,
            distances: dists,
        } = farthest_point_sampling(&pts, want);
        if dists.last().is_some_and(|&d| d <= 0.0) {
            let distinct = dists.iter().filter(|&&d| d > 0.0).count();
            return Err(ObjectError::unusable(
                set,
                format!(
                    "views[{i}]: its visible vertices have only {distinct} distinct positions, fewer than \
                     the {want} keypoints it must give (lower n, or use a finer mesh)"
                ),
            ));
        }
        cand.extend(ids.iter().map(|&k| (i as u32, vis[k])));
    }
    let union: Vec<DVec3> = cand
        .iter()
        .map(|&(i, v)| meshes[i as usize].positions[v])
        .collect();
    let order = fps_order(&union);
    let at = |o: usize| (meshes[cand[o].0 as usize], cand[o].1);
    Ok(ReconKeypoints {
        points: order.iter().map(|&o| at(o).0.positions[at(o).1]).collect(),
        normals: order.iter().map(|&o| at(o).0.normals[at(o).1]).collect(),
        source_mesh: order.iter().map(|&o| cand[o].0).collect(),
        vertex_ids: order.iter().map(|&o| cand[o].1 as i64).collect(),
        per_view,
    })
}

/// The part of `mesh` made of the faces whose three vertices are all in `visible` (vertices compacted,
/// attributes kept).
pub fn visible_part(mesh: &Mesh, visible: &[usize]) -> Mesh {
    let mut keep = vec![false; mesh.positions.len()];
    for &v in visible {
        keep[v] = true;
    }
    let faces: Vec<[u32; 3]> = mesh
        .triangles
        .iter()
        .filter(|t| t.iter().all(|&v| keep[v as usize]))
        .copied()
        .collect();
    let mut remap = vec![u32::MAX; mesh.positions.len()];
    let mut used = Vec::new();
    for t in &faces {
        for &v in t {
            if remap[v as usize] == u32::MAX {
                remap[v as usize] = used.len() as u32;
                used.push(v as usize);
            }
        }
    }
    Mesh {
        positions: used.iter().map(|&v| mesh.positions[v]).collect(),
        normals: used.iter().map(|&v| mesh.normals[v]).collect(),
        normals_computed: mesh.normals_computed,
        colors: mesh
            .colors
            .as_ref()
            .map(|c| used.iter().map(|&v| c[v]).collect()),
        uvs: mesh
            .uvs
            .as_ref()
            .map(|c| used.iter().map(|&v| c[v]).collect()),
        texture: mesh.texture.clone(),
        triangles: faces.iter().map(|t| t.map(|v| remap[v as usize])).collect(),
    }
}

/// One mesh holding all of `parts`. Colours are kept when every part has them; texture coordinates
/// only when every part shares one texture file.
pub fn merge_meshes(parts: &[Mesh]) -> Mesh {
    let all_colors = parts.iter().all(|p| p.colors.is_some());
    let texture = parts.first().and_then(|p| p.texture.clone());
    let same_texture = texture.is_some()
        && parts
            .iter()
            .all(|p| p.texture == texture && p.uvs.is_some());
    let mut out = Mesh {
        normals_computed: parts.iter().any(|p| p.normals_computed),
        colors: all_colors.then(Vec::new),
        uvs: same_texture.then(Vec::new),
        texture: if same_texture { texture } else { None },
        ..Mesh::default()
    };
    for p in parts {
        let base = out.positions.len() as u32;
        out.positions.extend(&p.positions);
        out.normals.extend(&p.normals);
        if let (Some(c), Some(pc)) = (&mut out.colors, &p.colors) {
            c.extend(pc);
        }
        if let (Some(u), Some(pu)) = (&mut out.uvs, &p.uvs) {
            u.extend(pu);
        }
        out.triangles
            .extend(p.triangles.iter().map(|t| t.map(|v| v + base)));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::Builtin;

    #[test]
    fn counts_split_n_over_m() {
        assert_eq!(keypoints_per_view(512, 8), vec![64; 8]);
        assert_eq!(keypoints_per_view(10, 4), vec![3, 3, 2, 2]);
        assert_eq!(keypoints_per_view(10, 4).iter().sum::<usize>(), 10);
    }

    #[test]
    fn fps_order_is_a_permutation_with_duplicates() {
        let mut pts: Vec<DVec3> = (0..200)
            .map(|i| {
                let t = i as f64 * 0.61;
                DVec3::new(t.cos() * 30.0, (0.7 * t).sin() * 10.0, (i % 13) as f64)
            })
            .collect();
        // (The FPS rule itself is checked against brute force in keypoints.rs.)
        // Duplicates: still a permutation.
        pts.extend(pts.clone());
        let mut o = fps_order(&pts);
        o.sort();
        assert_eq!(o, (0..pts.len()).collect::<Vec<_>>());
    }

    #[test]
    fn keypoints_come_from_their_meshes_visible_vertices() {
        let a = Builtin::Rock.mesh();
        let mut b = a.clone();
        for p in &mut b.positions {
            *p += DVec3::new(0.5, 0.0, 0.0);
        }
        let va: Vec<usize> = (0..a.positions.len()).filter(|i| i % 2 == 0).collect();
        let vb: Vec<usize> = (0..b.positions.len()).filter(|i| i % 3 == 0).collect();
        let k = recon_keypoints(&[&a, &b], &[va.clone(), vb.clone()], 41, Path::new("s")).unwrap();
        assert_eq!(k.per_view, vec![21, 20]);
        assert_eq!(k.source_mesh.iter().filter(|&&s| s == 0).count(), 21);
        for j in 0..41 {
            let (m, v) = (k.source_mesh[j], k.vertex_ids[j] as usize);
            let mesh = if m == 0 { &a } else { &b };
            assert!(if m == 0 {
                va.contains(&v)
            } else {
                vb.contains(&v)
            });
            assert_eq!(k.points[j], mesh.positions[v]);
            assert_eq!(k.normals[j], mesh.normals[v]);
        }
        // Reordered by FPS: the union's FPS order is the identity.
        assert_eq!(fps_order(&k.points), (0..41).collect::<Vec<_>>());
        let e = recon_keypoints(&[&a, &b], &[va, vec![1, 2]], 41, Path::new("s.json"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("s.json: views[1]: 2 vertices are visible"),
            "{e}"
        );
    }

    #[test]
    fn visible_part_keeps_faces_with_all_vertices_visible() {
        let m = Builtin::Brick.mesh();
        let all: Vec<usize> = (0..m.positions.len()).collect();
        let p = visible_part(&m, &all);
        assert_eq!(p.triangles.len(), m.triangles.len());
        assert!((p.area() - m.area()).abs() < 1e-9 * m.area());
        let half: Vec<usize> = (0..m.positions.len())
            .filter(|&i| m.positions[i].z > 0.0)
            .collect();
        let h = visible_part(&m, &half);
        assert!(h.positions.iter().all(|p| p.z > 0.0));
        let merged = merge_meshes(&[p.clone(), h.clone()]);
        assert_eq!(
            merged.triangles.len(),
            p.triangles.len() + h.triangles.len()
        );
        assert!((merged.area() - p.area() - h.area()).abs() < 1e-6);
    }
}
