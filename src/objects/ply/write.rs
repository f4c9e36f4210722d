//! The PLY writer: binary little-endian, the properties BOP models carry.

use crate::objects::mesh::Mesh;

/// Writes a mesh as binary little-endian PLY with BOP's property names (x y z nx ny nz red green blue alpha).
pub fn write_ply_binary(mesh: &Mesh, out: &mut Vec<u8>) {
    let has_colors = mesh.colors.is_some();
    let mut h =
        String::from("ply\nformat binary_little_endian 1.0\ncomment written by vapo-synth\n");
    h.push_str(&format!("element vertex {}\n", mesh.positions.len()));
    h.push_str("property float x\nproperty float y\nproperty float z\n");
    h.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    if has_colors {
        h.push_str(
            "property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n",
        );
    }
    h.push_str(&format!("element face {}\n", mesh.triangles.len()));
    h.push_str("property list uchar int vertex_indices\nend_header\n");
    out.extend_from_slice(h.as_bytes());
    for i in 0..mesh.positions.len() {
        for v in mesh.positions[i].to_array() {
            out.extend_from_slice(&(v as f32).to_le_bytes());
        }
        for v in mesh.normals[i].to_array() {
            out.extend_from_slice(&(v as f32).to_le_bytes());
        }
        if let Some(c) = &mesh.colors {
            for v in c[i] {
                out.push((v.clamp(0.0, 1.0) * 255.0).round() as u8);
            }
        }
    }
    for t in &mesh.triangles {
        out.push(3);
        for v in t {
            out.extend_from_slice(&(*v as i32).to_le_bytes());
        }
    }
}
