//! Meshes on the GPU: each object's vertex (f32 x 3, model frame, mm) and index (u32) buffers, uploaded
//! once and drawn in every frame after.

use glam::DVec3;
use std::collections::HashMap;
use wgpu::util::DeviceExt;

/// One uploaded mesh and its model-frame bounding box (for silhouette-canvas planning).
pub struct GpuMesh {
    pub vertices: wgpu::Buffer,
    pub indices: wgpu::Buffer,
    pub index_count: u32,
    pub bbox: (DVec3, DVec3),
}

/// The uploaded meshes by caller-chosen key (an object id, say).
#[derive(Default)]
pub struct MeshCache {
    meshes: HashMap<u64, GpuMesh>,
}

impl MeshCache {
    pub fn contains(&self, key: u64) -> bool {
        self.meshes.contains_key(&key)
    }

    pub fn get(&self, key: u64) -> Option<&GpuMesh> {
        self.meshes.get(&key)
    }

    /// Uploads a mesh under `key` (replacing an earlier one).
    pub fn upload(
        &mut self,
        device: &wgpu::Device,
        key: u64,
        positions: &[DVec3],
        triangles: &[[u32; 3]],
    ) {
        let verts: Vec<f32> = positions
            .iter()
            .flat_map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect();
        let idx: Vec<u32> = triangles.iter().flatten().copied().collect();
        let as_bytes = |v: &[u32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let vbytes: Vec<u8> = verts.iter().flat_map(|x| x.to_le_bytes()).collect();
        let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("mesh vertices"),
            contents: &vbytes,
            usage: wgpu::BufferUsages::VERTEX,
        });
        let indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("mesh indices"),
            contents: &as_bytes(&idx),
            usage: wgpu::BufferUsages::INDEX,
        });
        let bbox = crate::objects::mesh::bbox_of(positions);
        self.meshes.insert(
            key,
            GpuMesh {
                vertices,
                indices,
                index_count: idx.len() as u32,
                bbox,
            },
        );
    }
}
