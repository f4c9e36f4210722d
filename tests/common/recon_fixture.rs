//! Reconstruction sets for tests: a mesh's views, each corrupted where that view cannot see, written as
//! a manifest plus one mesh per view (camera frame with explicit transforms, or Wonder3D's convention).

use glam::{DMat3, DVec3};
use std::path::{Path, PathBuf};
use vapo_synth::geometry::pose::mat3_to_row_major;
use vapo_synth::geometry::sphere::fibonacci_sphere;
use vapo_synth::jobs::recon::visible_vertices;
use vapo_synth::objects::mesh::{bbox_of, Mesh};
use vapo_synth::objects::model_info::exact_diameter;
use vapo_synth::objects::normals::area_weighted_vertex_normals;
use vapo_synth::objects::ply::write_ply_binary;
use vapo_synth::objects::recon_keypoints::view_camera_centre;
use vapo_synth::objects::recon_set::WONDER3D_SWAP;
use vapo_synth::raytrace::mesh_bvh::MeshBvh;

/// The object-to-camera rotation of a camera looking along `d` (object frame): its third row is `d`.
pub fn rotation_looking_along(d: DVec3) -> DMat3 {
    let z = d.normalize();
    let helper = if z.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    let x = helper.cross(z).normalize();
    let y = z.cross(x);
    DMat3::from_cols(x, y, z).transpose()
}

/// A deterministic value in [-1, 1] per (vertex, view).
fn noise(v: usize, i: usize) -> f64 {
    let mut s = (v as u64) << 8 ^ i as u64 ^ 0x9e37_79b9_7f4a_7c15;
    s = s
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    s ^= s >> 29;
    s = s.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
}

/// How the test writes each view's mesh.
#[derive(Clone, Copy, PartialEq)]
pub enum Frame {
    /// In the input camera's frame, with `mesh_to_object` = `R_i^T`.
    Camera,
    /// As Wonder3D would: camera frame, axes swapped, unit diameter; the manifest uses the preset.
    Wonder3d,
}

/// Writes a reconstruction set of `cad` with `m` views into `dir`: per view, the vertices that view
/// cannot see (back-face rule + self-occlusion on the CAD mesh) are displaced along their normal by up
/// to `amp` x diameter, as an image-based reconstructor guesses unseen parts. Returns the manifest.
pub fn write_set(cad: &Mesh, dir: &Path, m: usize, amp: f64, frame: Frame) -> PathBuf {
    let d = exact_diameter(&cad.positions);
    let (lo, hi) = cad.bbox();
    let c = 0.5 * (lo + hi);
    let bvh = MeshBvh::new(&cad.positions, &cad.triangles);
    let mut views = Vec::new();
    for (i, dir_i) in fibonacci_sphere(m).into_iter().enumerate() {
        let r = rotation_looking_along(dir_i);
        let seen = visible_vertices(cad, &bvh, view_camera_centre(c, d, dir_i), d);
        let mut keep = vec![false; cad.positions.len()];
        for v in seen {
            keep[v] = true;
        }
        let mut mesh = cad.clone();
        for (v, p) in mesh.positions.iter_mut().enumerate() {
            if !keep[v] {
                *p += cad.normals[v] * amp * d * noise(v, i);
            }
        }
        mesh.normals = area_weighted_vertex_normals(&mesh.positions, &mesh.triangles);
        mesh.normals_computed = true;
        let entry = match frame {
            Frame::Camera => {
                for p in &mut mesh.positions {
                    *p = r * *p;
                }
                for n in &mut mesh.normals {
                    *n = r * *n;
                }
                serde_json::json!({
                    "mesh": format!("view_{i}.ply"), "cam_R_m2c": mat3_to_row_major(&r),
                    "mesh_to_object": {"rotation": mat3_to_row_major(&r.transpose()),
                                       "translation": [0, 0, 0], "scale": 1.0},
                })
            }
            Frame::Wonder3d => {
                let (mlo, mhi) = bbox_of(&mesh.positions);
                let mc = 0.5 * (mlo + mhi);
                let md = exact_diameter(&mesh.positions);
                let to_w3d = WONDER3D_SWAP.inverse() * r;
                for p in &mut mesh.positions {
                    *p = to_w3d * ((*p - mc) / md);
                }
                for n in &mut mesh.normals {
                    *n = to_w3d * *n;
                }
                for t in &mut mesh.triangles {
                    t.swap(1, 2);
                }
                serde_json::json!({"mesh": format!("view_{i}.ply"), "cam_R_m2c": mat3_to_row_major(&r)})
            }
        };
        let mut ply = Vec::new();
        write_ply_binary(&mesh, &mut ply);
        std::fs::write(dir.join(format!("view_{i}.ply")), ply).unwrap();
        views.push(entry);
    }
    let mut manifest = serde_json::json!({ "views": views });
    if frame == Frame::Wonder3d {
        manifest["preset"] = "wonder3d".into();
        manifest["diameter"] = d.into();
    }
    let path = dir.join("set.json");
    std::fs::write(&path, serde_json::to_string_pretty(&manifest).unwrap()).unwrap();
    path
}
