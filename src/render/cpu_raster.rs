//! A CPU triangle rasteriser for instance-id, depth and silhouette buffers, sampling pixel centres
//! `(i + 0.5, j + 0.5)` (DESIGN section 3). Used to make fixture datasets; no anti-aliasing, no shading.

use crate::geometry::{Camera, Pose};
use crate::render::NEAR_MM;
use glam::{DVec2, DVec3};

/// One posed mesh to draw.
pub struct RasterInstance<'a> {
    pub positions: &'a [DVec3],
    pub triangles: &'a [[u32; 3]],
    pub pose: Pose,
}

/// The buffers of a frame: `ids` holds instance index + 1 (0 = background), `depth` the camera Z (mm,
/// 0 = background), `silhouettes[k]` the full silhouette of instance k inside the image (0/255).
pub struct RasterFrame {
    pub width: u32,
    pub height: u32,
    pub ids: Vec<u32>,
    pub depth: Vec<f32>,
    pub silhouettes: Vec<Vec<u8>>,
}

/// Rasterises the instances with a Z-buffer.
pub fn rasterise(camera: &Camera, instances: &[RasterInstance]) -> RasterFrame {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut ids = vec![0u32; w * h];
    let mut zbuf = vec![f64::INFINITY; w * h];
    let mut silhouettes = Vec::with_capacity(instances.len());
    for (k, inst) in instances.iter().enumerate() {
        let mut sil = vec![0u8; w * h];
        let cam_pts: Vec<DVec3> = inst.positions.iter().map(|p| inst.pose.apply(*p)).collect();
        let proj: Vec<DVec2> = cam_pts.iter().map(|x| camera.project(*x)).collect();
        for &[a, b, c] in inst.triangles {
            let (a, b, c) = (a as usize, b as usize, c as usize);
            let (za, zb, zc) = (cam_pts[a].z, cam_pts[b].z, cam_pts[c].z);
            if za < NEAR_MM || zb < NEAR_MM || zc < NEAR_MM {
                continue;
            }
            let (pa, pb, pc) = (proj[a], proj[b], proj[c]);
            let area = (pb - pa).perp_dot(pc - pa);
            if area == 0.0 {
                continue;
            }
            let lo = pa.min(pb).min(pc);
            let hi = pa.max(pb).max(pc);
            // Pixel centres i + 0.5 in [lo, hi]: i from ceil(lo - 0.5) to floor(hi - 0.5).
            let i0 = ((lo.x - 0.5).ceil().max(0.0)) as i64;
            let j0 = ((lo.y - 0.5).ceil().max(0.0)) as i64;
            let i1 = ((hi.x - 0.5).floor() as i64).min(w as i64 - 1);
            let j1 = ((hi.y - 0.5).floor() as i64).min(h as i64 - 1);
            if i0 > i1 || j0 > j1 {
                continue;
            }
            let inv_area = 1.0 / area;
            for j in j0..=j1 {
                let py = j as f64 + 0.5;
                for i in i0..=i1 {
                    let p = DVec2::new(i as f64 + 0.5, py);
                    let wa = (pc - pb).perp_dot(p - pb) * inv_area;
                    let wb = (pa - pc).perp_dot(p - pc) * inv_area;
                    let wc = 1.0 - wa - wb;
                    if wa < 0.0 || wb < 0.0 || wc < 0.0 {
                        continue;
                    }
                    let idx = j as usize * w + i as usize;
                    sil[idx] = 255;
                    // 1/Z is affine in screen space.
                    let z = 1.0 / (wa / za + wb / zb + wc / zc);
                    if z < zbuf[idx] {
                        zbuf[idx] = z;
                        ids[idx] = k as u32 + 1;
                    }
                }
            }
        }
        silhouettes.push(sil);
    }
    let depth = zbuf
        .iter()
        .map(|&z| if z.is_finite() { z as f32 } else { 0.0 })
        .collect();
    RasterFrame {
        width: camera.width,
        height: camera.height,
        ids,
        depth,
        silhouettes,
    }
}

impl RasterFrame {
    /// The visible (exclusive) mask of instance `k` (0/255).
    pub fn visible_mask(&self, k: usize) -> Vec<u8> {
        let id = k as u32 + 1;
        self.ids
            .iter()
            .map(|&v| if v == id { 255 } else { 0 })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat3;

    #[test]
    fn fronto_parallel_square_covers_the_analytic_pixel_set() {
        let cam = Camera {
            fx: 100.0,
            fy: 100.0,
            cx: 32.0,
            cy: 24.0,
            width: 64,
            height: 48,
        };
        // A square [-10, 10]^2 at Z = 100 projects to [22, 42] x [14, 34].
        let pos = [
            DVec3::new(-10.0, -10.0, 0.0),
            DVec3::new(10.0, -10.0, 0.0),
            DVec3::new(10.0, 10.0, 0.0),
            DVec3::new(-10.0, 10.0, 0.0),
        ];
        let tris = [[0, 1, 2], [0, 2, 3]];
        let inst = RasterInstance {
            positions: &pos,
            triangles: &tris,
            pose: Pose::new(DMat3::IDENTITY, DVec3::new(0.0, 0.0, 100.0)),
        };
        let f = rasterise(&cam, &[inst]);
        for j in 0..48u32 {
            for i in 0..64u32 {
                let inside = (22.0..=42.0).contains(&(i as f64 + 0.5))
                    && (14.0..=34.0).contains(&(j as f64 + 0.5));
                let idx = (j * 64 + i) as usize;
                assert_eq!(f.ids[idx] == 1, inside, "pixel ({i}, {j})");
                if inside {
                    assert!((f.depth[idx] - 100.0).abs() < 1e-4);
                }
            }
        }
    }
}
