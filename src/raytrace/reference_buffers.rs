//! Ray-cast reference buffers: instance id and depth (camera Z, mm) through every pixel centre
//! `(i + 0.5, j + 0.5)` (DESIGN section 3) — the independent CPU reference of the renderer.

use super::mesh_bvh::MeshBvh;
use crate::geometry::{Camera, Pose};
use rayon::prelude::*;

/// One posed object of a scene.
pub struct PosedBvh<'a> {
    pub bvh: &'a MeshBvh,
    pub pose: Pose,
}

/// `ids` holds instance index + 1 (0 = background), `depth` the camera Z in mm (0 = background).
pub struct ReferenceFrame {
    pub width: u32,
    pub height: u32,
    pub ids: Vec<u32>,
    pub depth: Vec<f32>,
}

/// Casts one ray per pixel centre into the scene (one BVH per object, rays moved into each object's
/// frame); the nearest hit over all instances wins, the lower instance on exact ties.
pub fn reference_frame(camera: &Camera, scene: &[PosedBvh]) -> ReferenceFrame {
    let (w, h) = (camera.width as usize, camera.height as usize);
    // Camera centre and ray directions in each object's frame: x_m = R^T (x_c - t).
    let frames: Vec<(glam::DMat3, glam::DVec3)> = scene
        .iter()
        .map(|s| {
            let to_model = s.pose.inverse();
            (to_model.r, to_model.t)
        })
        .collect();
    let rows: Vec<(Vec<u32>, Vec<f32>)> = (0..h)
        .into_par_iter()
        .map(|j| {
            let mut ids = vec![0u32; w];
            let mut depth = vec![0f32; w];
            for i in 0..w {
                // Camera-frame direction with z = 1: the hit's t is its Z.
                let d = camera.pixel_centre_ray(i as u32, j as u32);
                let mut best: Option<(f64, usize)> = None;
                for (k, (s, (rt, origin))) in scene.iter().zip(&frames).enumerate() {
                    if let Some((t, _)) = s.bvh.closest(*origin, *rt * d, 0.0) {
                        if best.is_none_or(|b| t < b.0) {
                            best = Some((t, k));
                        }
                    }
                }
                if let Some((t, k)) = best {
                    ids[i] = k as u32 + 1;
                    depth[i] = t as f32;
                }
            }
            (ids, depth)
        })
        .collect();
    let mut ids = Vec::with_capacity(w * h);
    let mut depth = Vec::with_capacity(w * h);
    for (a, b) in rows {
        ids.extend(a);
        depth.extend(b);
    }
    ReferenceFrame {
        width: camera.width,
        height: camera.height,
        ids,
        depth,
    }
}
