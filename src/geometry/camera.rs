//! Pinhole cameras and projection in bop_toolkit's pixel convention (DESIGN section 3).
//!
//! A camera-frame point projects to `(u, v) = (fx X/Z + cx, fy Y/Z + cy)`; pixel (i, j) covers
//! `[i, i+1) x [j, j+1)`, its centre is `(i + 0.5, j + 0.5)`, and a point's pixel is `(floor u, floor v)`.

use glam::{DMat3, DMat4, DVec2, DVec3, DVec4};

/// Intrinsics and image size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub width: u32,
    pub height: u32,
}

impl Camera {
    /// The BOP Linemod camera (640x480).
    pub const LINEMOD: Camera = Camera {
        fx: 572.4114,
        fy: 573.57043,
        cx: 325.2611,
        cy: 242.04899,
        width: 640,
        height: 480,
    };

    /// From BOP's row-major `cam_K` (skew must be 0) and an image size.
    pub fn from_k(k: &[f64; 9], width: u32, height: u32) -> Camera {
        Camera {
            fx: k[0],
            fy: k[4],
            cx: k[2],
            cy: k[5],
            width,
            height,
        }
    }

    /// BOP's row-major `cam_K`.
    pub fn k_row_major(&self) -> [f64; 9] {
        [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]
    }

    pub fn k_matrix(&self) -> DMat3 {
        crate::geometry::pose::mat3_from_row_major(&self.k_row_major())
    }

    /// Perspective projection of a camera-frame point (undefined for `Z <= 0`; callers check).
    #[inline]
    pub fn project(&self, x: DVec3) -> DVec2 {
        DVec2::new(self.fx * x.x / x.z + self.cx, self.fy * x.y / x.z + self.cy)
    }

    /// The pixel containing image point `uv`, `(floor u, floor v)`, if it lies inside the image.
    #[inline]
    pub fn pixel_of(&self, uv: DVec2) -> Option<(u32, u32)> {
        // For values in [0, size), truncation is floor (and needs no libm call on baseline x86-64).
        if uv.x >= 0.0 && uv.y >= 0.0 && uv.x < self.width as f64 && uv.y < self.height as f64 {
            Some((uv.x as u32, uv.y as u32))
        } else {
            None
        }
    }

    /// The clip-space transform of a rasteriser drawing the image window `[ox, ox + cw) x [oy, oy + ch)`
    /// (image pixels; `ox, oy` may be negative) onto a `cw x ch` canvas: column-vector matrix, rows
    /// `[2fx/cw, 0, 2(cx-ox)/cw - 1, 0]`, `[0, -2fy/ch, 1 - 2(cy-oy)/ch, 0]`, `[0, 0, 0, near]`, `[0, 0, 1, 0]`.
    ///
    /// Framebuffer x then equals `u - ox` and y equals `v - oy`, so a rasteriser sampling pixel centres
    /// follows bop_toolkit's convention (DESIGN section 3). Depth is reversed and infinite:
    /// `z_ndc = near / Z`, 1 at the near plane, towards 0 far away (compare with "greater").
    pub fn clip_from_camera(&self, ox: i64, oy: i64, cw: u32, ch: u32, near: f64) -> DMat4 {
        let (cw, ch) = (cw as f64, ch as f64);
        DMat4::from_cols(
            DVec4::new(2.0 * self.fx / cw, 0.0, 0.0, 0.0),
            DVec4::new(0.0, -2.0 * self.fy / ch, 0.0, 0.0),
            DVec4::new(
                2.0 * (self.cx - ox as f64) / cw - 1.0,
                1.0 - 2.0 * (self.cy - oy as f64) / ch,
                0.0,
                1.0,
            ),
            DVec4::new(0.0, 0.0, near, 0.0),
        )
    }

    /// Writes into `out` (row-major) `depth` with every pixel whose `ids` entry is 0 replaced by the
    /// camera Z (mm) of the ground plane z = 0 of the world (a square of half-size `half` mm around the
    /// origin) through its centre, 0 where the ray misses it. `world_to_camera` is the camera's pose.
    /// (Exact ray-plane intersections; the renderer's plane rasterised gives the same values to f32
    /// precision.)
    pub fn ground_plane_depth_where(
        &self,
        world_to_camera: &crate::geometry::Pose,
        half: f64,
        ids: &[u32],
        depth: &[f32],
        out: &mut [f32],
    ) {
        self.ray_depth_where(world_to_camera, ids, depth, out, |rays, ids, depth, out| {
            ground_plane_row(rays, half, ids, depth, out)
        })
    }

    /// Fills the image `out` row by row by `row(rays, ids_row, depth_row, out_row)`: the row's viewing
    /// rays (world frame, camera z = 1, so a hit's ray parameter t is its camera Z), that row of `ids` and
    /// `depth`, and the output row. A row kernel writes the camera Z of the surface each ray meets where
    /// the id is 0 (0 where it meets none) and copies `depth` elsewhere. (Writing into a second image
    /// keeps the kernel's stores plain: a store of either a new or the old value vectorises to a masked
    /// store, which is slow on AMD's cores.)
    ///
    /// Panics if `ids`, `depth` or `out` is not `width x height` long (a caller's bug).
    pub fn ray_depth_where(
        &self,
        world_to_camera: &crate::geometry::Pose,
        ids: &[u32],
        depth: &[f32],
        out: &mut [f32],
        row: impl Fn(RayRow<'_>, &[u32], &[f32], &mut [f32]),
    ) {
        let rt = world_to_camera.r.transpose();
        let centre = -(rt * world_to_camera.t);
        let (w, h) = (self.width as usize, self.height as usize);
        assert!(ids.len() == w * h && depth.len() == w * h && out.len() == w * h);
        // `rt * (x, y, 1)` is glam's `(x_axis x + y_axis y) + z_axis 1`: the first term per column and
        // the second per row are computed once (x and y with `pixel_centre_ray`'s arithmetic), and
        // `z_axis 1 = z_axis` exactly, so every ray is the same f64 vector as the full product gives.
        // The column terms are kept one array per coordinate so the row kernels load them as vectors.
        let terms: Vec<DVec3> = (0..w)
            .map(|i| rt.x_axis * ((i as f64 + 0.5 - self.cx) / self.fx))
            .collect();
        let col: [Vec<f64>; 3] = [0, 1, 2].map(|k| terms.iter().map(|c| c[k]).collect());
        let w1 = w.max(1);
        let rows = out.chunks_exact_mut(w1).zip(ids.chunks_exact(w1));
        for (j, ((out, ids), depth)) in rows.zip(depth.chunks_exact(w1)).enumerate() {
            let y = (j as f64 + 0.5 - self.cy) / self.fy;
            let rays = RayRow {
                col: [&col[0], &col[1], &col[2]],
                row: (rt.y_axis * y).to_array(),
                z: rt.z_axis.to_array(),
                centre: centre.to_array(),
            };
            row(rays, ids, depth, out);
        }
    }

    /// The viewing ray direction (camera frame, not normalised, z = 1) through the centre of pixel (i, j).
    pub fn pixel_centre_ray(&self, i: u32, j: u32) -> DVec3 {
        DVec3::new(
            (i as f64 + 0.5 - self.cx) / self.fx,
            (j as f64 + 0.5 - self.cy) / self.fy,
            1.0,
        )
    }
}

/// The viewing rays of one image row in the world frame: ray i is
/// `((col[0][i] + row[0]) + z[0], (col[1][i] + row[1]) + z[1], (col[2][i] + row[2]) + z[2])` from
/// `centre`, each coordinate rounded as glam's `rt * (x, y, 1)` rounds it.
#[derive(Debug, Clone, Copy)]
pub struct RayRow<'a> {
    /// Per column i, `rt.x_axis * x_i`, one slice per coordinate.
    pub col: [&'a [f64]; 3],
    /// `rt.y_axis * y_j` of this row.
    pub row: [f64; 3],
    /// `rt.z_axis`.
    pub z: [f64; 3],
    /// The camera centre.
    pub centre: [f64; 3],
}

impl<'a> RayRow<'a> {
    /// The first `n` rays (so a kernel's loop over `0..n` needs no bounds checks).
    #[inline(always)]
    pub fn first(self, n: usize) -> RayRow<'a> {
        RayRow {
            col: self.col.map(|c| &c[..n]),
            ..self
        }
    }

    /// The direction of ray `i` (camera z = 1).
    #[inline(always)]
    pub fn ray(&self, i: usize) -> [f64; 3] {
        [
            (self.col[0][i] + self.row[0]) + self.z[0],
            (self.col[1][i] + self.row[1]) + self.z[1],
            (self.col[2][i] + self.row[2]) + self.z[2],
        ]
    }
}

/// [`Camera::ground_plane_depth_where`]'s row kernel: `t = -centre.z / d.z` where the ray descends
/// from above the plane and meets it inside the square, with glam's roundings (`centre + t d`).
/// Branch-free, so the loop vectorises.
#[inline(always)]
fn ground_plane_row_body(rays: RayRow<'_>, half: f64, ids: &[u32], depth: &[f32], out: &mut [f32]) {
    let n = out.len();
    let (ids, depth, rays) = (&ids[..n], &depth[..n], rays.first(n));
    let [ox, oy, oz] = rays.centre;
    for i in 0..n {
        let [dx, dy, dz] = rays.ray(i);
        let t = -oz / dz;
        let (hx, hy) = (ox + t * dx, oy + t * dy);
        let hit = (dz < 0.0) & (oz > 0.0) & (hx.abs() <= half) & (hy.abs() <= half);
        let v = if hit { t as f32 } else { 0.0 };
        out[i] = if ids[i] == 0 { v } else { depth[i] };
    }
}

crate::avx2_kernel!(
    /// [`ground_plane_row_body`], vectorised as wide as the CPU allows (the same roundings on every CPU).
    fn ground_plane_row(rays: RayRow<'_>, half: f64, ids: &[u32], depth: &[f32], out: &mut [f32]) => ground_plane_row_body
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_depth_rays_equal_the_full_matrix_product() {
        let cam = Camera {
            width: 37,
            height: 23,
            ..Camera::LINEMOD
        };
        let r = glam::DMat3::from_euler(glam::EulerRot::XYZ, 0.7, -1.9, 2.3);
        let pose = crate::geometry::Pose::new(r, DVec3::new(40.0, -25.0, 900.0));
        let rt = pose.r.transpose();
        let seen = std::cell::RefCell::new(Vec::new());
        let n = (cam.width * cam.height) as usize;
        let mut out = vec![0.0; n];
        cam.ray_depth_where(
            &pose,
            &vec![0; n],
            &vec![1.0; n],
            &mut out,
            |rays, ids, _, _| {
                for i in 0..ids.len() {
                    seen.borrow_mut().push(DVec3::from_array(rays.ray(i)));
                }
            },
        );
        let want: Vec<DVec3> = (0..cam.height)
            .flat_map(|j| (0..cam.width).map(move |i| (i, j)))
            .map(|(i, j)| rt * cam.pixel_centre_ray(i, j))
            .collect();
        let seen = seen.into_inner();
        assert_eq!(seen.len(), want.len());
        for (a, b) in seen.iter().zip(&want) {
            assert_eq!(
                a.to_array().map(f64::to_bits),
                b.to_array().map(f64::to_bits)
            );
        }
    }

    #[test]
    fn pixel_centres_follow_bop() {
        let cam = Camera::LINEMOD;
        // A point on the ray through the centre of pixel (10, 20) projects to (10.5, 20.5).
        let ray = cam.pixel_centre_ray(10, 20) * 700.0;
        let uv = cam.project(ray);
        assert!((uv.x - 10.5).abs() < 1e-9 && (uv.y - 20.5).abs() < 1e-9);
        assert_eq!(cam.pixel_of(uv), Some((10, 20)));
        assert_eq!(cam.pixel_of(DVec2::new(-0.01, 3.0)), None);
        assert_eq!(cam.pixel_of(DVec2::new(639.999, 479.999)), Some((639, 479)));
        assert_eq!(cam.pixel_of(DVec2::new(640.0, 3.0)), None);
    }

    #[test]
    fn clip_transform_maps_points_to_framebuffer_pixels() {
        let cam = Camera::LINEMOD;
        let (ox, oy, cw, ch) = (-640i64, -480i64, 1920u32, 1440u32);
        let m = cam.clip_from_camera(ox, oy, cw, ch, 1.0);
        for x in [
            DVec3::new(12.0, -30.0, 700.0),
            DVec3::new(-400.0, 250.0, 350.0),
        ] {
            let c = m * x.extend(1.0);
            let ndc = c.truncate() / c.w;
            // Framebuffer coordinates (y down) equal (u - ox, v - oy); depth is near / Z.
            let fb = DVec2::new(
                (ndc.x + 1.0) * 0.5 * cw as f64,
                (1.0 - ndc.y) * 0.5 * ch as f64,
            );
            let uv = cam.project(x);
            assert!((fb.x - (uv.x - ox as f64)).abs() < 1e-9, "{fb} {uv}");
            assert!((fb.y - (uv.y - oy as f64)).abs() < 1e-9, "{fb} {uv}");
            assert!((ndc.z - 1.0 / x.z).abs() < 1e-15);
            assert_eq!(c.w, x.z);
        }
    }
}
