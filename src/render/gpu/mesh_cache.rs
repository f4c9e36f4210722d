//! Meshes on the GPU: each object's vertex (f32 x 3, model frame, mm) and index (u32) buffers, uploaded
//! once and drawn in every frame after.

use crate::objects::closed_surface::{closed_orientation, SurfaceOrientation};
use glam::DVec3;
use std::collections::HashMap;
use wgpu::util::DeviceExt;

/// One uploaded mesh and its model-frame bounding box (for silhouette-canvas planning).
pub struct GpuMesh {
    pub vertices: wgpu::Buffer,
    pub indices: wgpu::Buffer,
    pub index_count: u32,
    pub bbox: (DVec3, DVec3),
    /// Normal (f32 x 3), colour (f32 x 4) and uv (f32 x 2) per vertex, for the appearance pass.
    pub attributes: Option<wgpu::Buffer>,
    /// Whether the mesh has its own texture (and uvs) uploaded under the same key.
    pub textured: bool,
    /// The orientation when the mesh is a closed surface (the appearance pass then culls its back faces,
    /// as a renderer with single-sided materials does), `None` otherwise (drawn two-sided).
    pub facing: Option<SurfaceOrientation>,
}

/// Bytes per vertex of the attribute buffer.
pub const ATTRIBUTE_STRIDE: u64 = 36;

/// The cull modes a pass makes one pipeline each for, in the order of [`GpuMesh::cull_index`]: both
/// sides, back faces culled, front faces culled.
pub const CULL_MODES: [Option<wgpu::Face>; 3] =
    [None, Some(wgpu::Face::Back), Some(wgpu::Face::Front)];

impl GpuMesh {
    /// The index into [`CULL_MODES`] to draw this mesh with: the back faces of a closed surface are
    /// never the first surface a ray from outside it meets, so culling them leaves coverage, the
    /// nearest depth and the shading unchanged and halves the triangles a rasteriser sets up (a
    /// software rasteriser's main per-frame cost); open meshes are drawn two-sided. `mirrored`: the
    /// mesh is drawn through a reflection, which swaps its front and back on screen. `outside`: the
    /// caller knows the camera and the near plane are outside the solid (see
    /// [`closed_orientation`]); otherwise both sides are drawn.
    pub fn cull_index(&self, mirrored: bool, outside: bool) -> usize {
        if !outside {
            return 0;
        }
        match (self.facing, mirrored) {
            (None, _) => 0,
            (Some(SurfaceOrientation::Outward), false)
            | (Some(SurfaceOrientation::Inward), true) => 1,
            (Some(SurfaceOrientation::Inward), false)
            | (Some(SurfaceOrientation::Outward), true) => 2,
        }
    }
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
        let facing = closed_orientation(positions, triangles);
        self.meshes.insert(
            key,
            GpuMesh {
                vertices,
                indices,
                index_count: idx.len() as u32,
                bbox,
                attributes: None,
                textured: false,
                facing,
            },
        );
    }

    /// Adds shading attributes to the mesh under `key` (uploaded before): normals, colours (white when
    /// absent) and uvs (zero when absent). Returns false when there is no such mesh.
    pub fn upload_attributes(
        &mut self,
        device: &wgpu::Device,
        key: u64,
        normals: &[DVec3],
        colors: Option<&[[f32; 4]]>,
        uvs: Option<&[[f32; 2]]>,
        textured: bool,
    ) -> bool {
        let Some(m) = self.meshes.get_mut(&key) else {
            return false;
        };
        let mut bytes = Vec::with_capacity(normals.len() * ATTRIBUTE_STRIDE as usize);
        for (i, n) in normals.iter().enumerate() {
            let c = colors.and_then(|c| c.get(i)).copied().unwrap_or([1.0; 4]);
            let uv = uvs.and_then(|u| u.get(i)).copied().unwrap_or([0.0; 2]);
            for v in [n.x as f32, n.y as f32, n.z as f32]
                .into_iter()
                .chain(c)
                .chain(uv)
            {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
        m.attributes = Some(
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("mesh attributes"),
                contents: &bytes,
                usage: wgpu::BufferUsages::VERTEX,
            }),
        );
        m.textured = textured;
        true
    }
}
