//! The metrics of `bench filtering`: the plane pixels split by depth (near and far halves), mean
//! absolute error and high-frequency excess against the reference, footprints.

use super::*;
use crate::geometry::{Camera, Pose};
use glam::{DVec2, DVec3};

/// Which half of the plane a pixel is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Region {
    Off,
    Near,
    Far,
}

/// The plane's pixels, split into near and far, and the texture footprint at each.
pub(super) struct Regions {
    pub(super) w: usize,
    pub(super) h: usize,
    pub(super) region: Vec<Region>,
    /// The 3x3 neighbourhood is all plane (where the high-pass is measured).
    pub(super) interior: Vec<bool>,
    /// Per plane pixel: the footprint's longer and shorter axis in level-0 texels (one pixel step).
    pub(super) footprint: Vec<(f64, f64)>,
    pub(super) median_z: f64,
}

pub(super) fn regions(cam: &Camera, view: &Pose) -> Regions {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let texels = |p: DVec3| DVec2::new(p.x, p.y) * (TEXTURE_SIZE as f64 / TILE_MM);
    let mut on = vec![false; w * h];
    let mut z = vec![0.0; w * h];
    let mut footprint = vec![(0.0, 0.0); w * h];
    for j in 0..h {
        for i in 0..w {
            let (u, v) = (i as f64, j as f64);
            let corners = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)];
            if !corners
                .iter()
                .all(|(du, dv)| plane_hit(cam, view, u + du, v + dv).is_some())
            {
                continue;
            }
            let Some(c) = plane_hit(cam, view, u + 0.5, v + 0.5) else {
                continue;
            };
            on[j * w + i] = true;
            z[j * w + i] = view.apply(c).z;
            let at =
                |du: f64, dv: f64| plane_hit(cam, view, u + 0.5 + du, v + 0.5 + dv).map(texels);
            // Central differences over one pixel (the rays at +-0.5 px hit: they are the corners' rows).
            let (Some(xa), Some(xb), Some(ya), Some(yb)) =
                (at(-0.5, 0.0), at(0.5, 0.0), at(0.0, -0.5), at(0.0, 0.5))
            else {
                continue;
            };
            let (dx, dy) = ((xb - xa).length(), (yb - ya).length());
            footprint[j * w + i] = (dx.max(dy), dx.min(dy));
        }
    }
    let mut zs: Vec<f64> = (0..w * h).filter(|&p| on[p]).map(|p| z[p]).collect();
    zs.sort_by(|a, b| a.total_cmp(b));
    let median_z = zs.get(zs.len() / 2).copied().unwrap_or(0.0);
    let region: Vec<Region> = (0..w * h)
        .map(|p| match (on[p], z[p] > median_z) {
            (false, _) => Region::Off,
            (true, true) => Region::Far,
            (true, false) => Region::Near,
        })
        .collect();
    let interior = (0..w * h)
        .map(|p| {
            let (i, j) = (p % w, p / w);
            i > 0
                && j > 0
                && i + 1 < w
                && j + 1 < h
                && (j - 1..=j + 1).all(|y| (i - 1..=i + 1).all(|x| on[y * w + x]))
        })
        .collect();
    Regions {
        w,
        h,
        region,
        interior,
        footprint,
        median_z,
    }
}

/// Mean squared high-pass (image minus its 3x3 box blur), averaged over RGB, at interior pixel `p`.
pub(super) fn high_pass(img: &[f32], w: usize, p: usize) -> f64 {
    let (i, j) = (p % w, p / w);
    let mut e = 0.0;
    for k in 0..3 {
        let mut sum = 0.0;
        for y in j - 1..=j + 1 {
            for x in i - 1..=i + 1 {
                sum += img[(y * w + x) * 3 + k] as f64;
            }
        }
        let d = img[p * 3 + k] as f64 - sum / 9.0;
        e += d * d;
    }
    e / 3.0
}

/// One region's error against the reference.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct RegionMetrics {
    pub(super) mae: f64,
    pub(super) hf: f64,
    pub(super) hf_reference: f64,
}

impl RegionMetrics {
    pub(super) fn hf_excess(&self) -> f64 {
        self.hf - self.hf_reference
    }
}

/// `(far, near)` metrics of `render` (RGB8) against `reference`.
pub(super) fn measure(
    render: &[u8],
    reference: &[f32],
    r: &Regions,
) -> (RegionMetrics, RegionMetrics) {
    let img: Vec<f32> = render.iter().map(|&b| b as f32).collect();
    let of = |want: Region| {
        let (mut abs, mut n, mut hf, mut hf_ref, mut m) = (0.0, 0usize, 0.0, 0.0, 0usize);
        for p in 0..r.w * r.h {
            if r.region[p] != want {
                continue;
            }
            for k in 0..3 {
                abs += (img[p * 3 + k] - reference[p * 3 + k]).abs() as f64;
            }
            n += 3;
            if r.interior[p] {
                hf += high_pass(&img, r.w, p);
                hf_ref += high_pass(reference, r.w, p);
                m += 1;
            }
        }
        RegionMetrics {
            mae: abs / n.max(1) as f64,
            hf: hf / m.max(1) as f64,
            hf_reference: hf_ref / m.max(1) as f64,
        }
    };
    (of(Region::Far), of(Region::Near))
}

/// The median of `xs` (not empty).
pub(super) fn median(xs: &mut [f64]) -> f64 {
    xs.sort_by(|a, b| a.total_cmp(b));
    xs[xs.len() / 2]
}

/// Per region: the median isotropic mip level `log2(longer axis)`, the median anisotropy
/// `longer / shorter`, and the fraction of pixels whose isotropic level is the last (1x1) one.
pub(super) fn footprint_summary(r: &Regions, want: Region) -> (f64, f64, f64) {
    let last = (TEXTURE_SIZE as f64).log2();
    let (mut lod, mut ratio) = (Vec::new(), Vec::new());
    for p in 0..r.w * r.h {
        if r.region[p] == want {
            let (major, minor) = r.footprint[p];
            lod.push(major.max(1e-9).log2().clamp(0.0, last));
            ratio.push(major / minor.max(1e-9));
        }
    }
    if lod.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    let at_last = lod.iter().filter(|&&l| l >= last).count() as f64 / lod.len() as f64;
    (median(&mut lod), median(&mut ratio), at_last)
}
