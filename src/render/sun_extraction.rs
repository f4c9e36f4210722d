//! The dominant light of an environment map (the sun, a window, a softbox) as a directional light, and
//! the map with that region removed, so that its energy is counted once: by the shadow-casting light and
//! not again by the image-based lighting (DESIGN section 7, issue 18).
//!
//! The region is the 8-connected set of pixels (wrapping in azimuth) around the brightest pixel whose
//! luminance exceeds [`REGION_OVER_MEAN`] times the map's mean. Its radiance above the fill (the mean
//! colour of the pixels bordering it) becomes the light, with its colour kept within [`COLOUR_RANGE`];
//! the region's pixels take the fill colour. The region is a light only when it is compact (at most
//! [`MAX_SOLID_ANGLE`]) and carries at least [`MIN_SHARE`] of the map's energy; overcast maps have
//! none.

use super::environment_map::{luminance, EquirectMap};
use glam::DVec3;

/// A region pixel's luminance is at least this many times the map's mean luminance (a sun's halo
/// belongs to it: it lights from the same direction).
pub const REGION_OVER_MEAN: f64 = 30.0;
/// The light's colour: each channel of the region's colour (at unit luminance) clamped to this range,
/// then scaled back to unit luminance. Lossy-compressed maps have clipped suns with one channel far out
/// of proportion (the bundled park's sun is blue); real suns, lamps and softboxes are near white.
pub const COLOUR_RANGE: [f32; 2] = [0.6, 1.4];
/// The least share of the map's energy (solid-angle weighted luminance) the region must carry. Of the
/// bundled maps (downsized from Poly Haven's), the studio's softbox carries 0.67, esplanade's sun 0.32,
/// park's sun 0.13 and warehouse's lamp 0.12; the others' brightest regions 0.03 or less.
pub const MIN_SHARE: f64 = 0.1;
/// The largest solid angle (sr) of a region that is a light (a cone of about 23 degrees half-angle).
pub const MAX_SOLID_ANGLE: f64 = 0.5;

/// A directional light taken from a map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExtractedLight {
    /// Unit direction towards the light, in the map's frame (world z up, before any yaw).
    pub direction: DVec3,
    /// Irradiance it gives a surface facing it, per channel: the region's radiance above the fill
    /// integrated over its solid angle (what the shader's light colour x intensity is), its colour
    /// kept within [`COLOUR_RANGE`] at the same luminance.
    pub irradiance: [f32; 3],
    /// The region's solid angle (sr).
    pub solid_angle: f64,
    /// Its share of the map's energy.
    pub share: f64,
}

/// A map split into its dominant light (if it has one) and the rest.
#[derive(Debug, Clone)]
pub struct SplitMap {
    /// The map for image-based lighting: the region (if any) replaced by its fill.
    pub lighting: EquirectMap,
    pub light: Option<ExtractedLight>,
}

/// Splits `map` into its dominant light and the rest (see the module documentation).
pub fn extract_dominant_light(map: &EquirectMap) -> SplitMap {
    let none = || SplitMap {
        lighting: map.clone(),
        light: None,
    };
    let (w, h) = (map.width as usize, map.height as usize);
    if w == 0 || h == 0 {
        return none();
    }
    let lum: Vec<f64> = map.rgb.iter().map(|c| luminance(*c)).collect();
    let mean = map.mean_luminance();
    let Some((peak_at, &peak)) = lum.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)) else {
        return none();
    };
    let threshold = REGION_OVER_MEAN * mean;
    if peak <= threshold || mean <= 0.0 {
        return none();
    }
    // Flood fill from the peak.
    let mut in_region = vec![false; w * h];
    let mut stack = vec![peak_at];
    in_region[peak_at] = true;
    let mut region = Vec::new();
    while let Some(p) = stack.pop() {
        region.push(p);
        let (x, y) = ((p % w) as i64, (p / w) as i64);
        for dy in -1..=1 {
            for dx in -1..=1 {
                let ny = y + dy;
                if ny < 0 || ny >= h as i64 {
                    continue;
                }
                let q = ny as usize * w + (x + dx).rem_euclid(w as i64) as usize;
                if !in_region[q] && lum[q] > threshold {
                    in_region[q] = true;
                    stack.push(q);
                }
            }
        }
    }
    // The fill: the mean colour of the pixels bordering the region.
    let (mut fill, mut ring) = ([0f64; 3], 0usize);
    let mut seen = vec![false; w * h];
    for &p in &region {
        let (x, y) = ((p % w) as i64, (p / w) as i64);
        for (dx, dy) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
            let ny = y + dy;
            if ny < 0 || ny >= h as i64 {
                continue;
            }
            let q = ny as usize * w + (x + dx).rem_euclid(w as i64) as usize;
            if !in_region[q] && !seen[q] {
                seen[q] = true;
                ring += 1;
                for (f, c) in fill.iter_mut().zip(map.rgb[q]) {
                    *f += c as f64;
                }
            }
        }
    }
    let fill = fill.map(|v| (v / ring.max(1) as f64) as f32);
    let (mut irradiance, mut solid_angle, mut weighted_dir) = ([0f64; 3], 0.0, DVec3::ZERO);
    for &p in &region {
        let (x, y) = ((p % w) as u32, (p / w) as u32);
        let omega = map.pixel_solid_angle(y);
        let excess = [0, 1, 2].map(|k| (map.rgb[p][k] - fill[k]).max(0.0) as f64 * omega);
        for k in 0..3 {
            irradiance[k] += excess[k];
        }
        solid_angle += omega;
        weighted_dir += map.direction(x, y) * luminance(excess.map(|v| v as f32));
    }
    let energy = luminance(irradiance.map(|v| v as f32));
    let share = energy / (4.0 * std::f64::consts::PI * mean);
    if share < MIN_SHARE || solid_angle > MAX_SOLID_ANGLE || weighted_dir.length() == 0.0 {
        return none();
    }
    let mut lighting = map.clone();
    for &p in &region {
        lighting.rgb[p] = fill;
    }
    SplitMap {
        lighting,
        light: Some(ExtractedLight {
            direction: weighted_dir.normalize(),
            irradiance: plausible_colour(irradiance.map(|v| v as f32)),
            solid_angle,
            share,
        }),
    }
}

/// `c` desaturated towards grey (at the same luminance) just enough that every channel lies within
/// [`COLOUR_RANGE`] of the luminance.
fn plausible_colour(c: [f32; 3]) -> [f32; 3] {
    let lum = luminance(c) as f32;
    if lum <= 0.0 {
        return c;
    }
    let [lo, hi] = COLOUR_RANGE;
    // Channel k of grey + t (c - grey), over the luminance, is 1 + t (u_k - 1).
    let t = c
        .iter()
        .map(|v| {
            let u = v / lum;
            if u > hi {
                (hi - 1.0) / (u - 1.0)
            } else if u < lo {
                (1.0 - lo) / (1.0 - u)
            } else {
                1.0
            }
        })
        .fold(1.0f32, f32::min);
    c.map(|v| lum + t * (v - lum))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dim sky (0.2) with a bright disc of `radius` radians around `sun`.
    fn sky_with_sun(sun: DVec3, radius: f64, value: f32) -> EquirectMap {
        let mut m = EquirectMap {
            width: 256,
            height: 128,
            rgb: vec![[0.2, 0.22, 0.25]; 256 * 128],
        };
        for y in 0..m.height {
            for x in 0..m.width {
                if m.direction(x, y).angle_between(sun) < radius {
                    m.rgb[(y * m.width + x) as usize] = [value, value * 0.9, value * 0.8];
                }
            }
        }
        m
    }

    #[test]
    fn the_light_of_a_map_with_one_bright_spot_points_at_it_and_leaves_the_map() {
        let sun = DVec3::new(0.3, -0.6, 0.74).normalize();
        let map = sky_with_sun(sun, 0.05, 2000.0);
        let split = extract_dominant_light(&map);
        let l = split.light.expect("a dominant light");
        assert!(l.direction.angle_between(sun) < 0.01, "{:?}", l.direction);
        // Energy counts once: the light's irradiance plus the lighting map's energy equal the map's.
        let before = 4.0 * std::f64::consts::PI * map.mean_luminance();
        let after =
            4.0 * std::f64::consts::PI * split.lighting.mean_luminance() + luminance(l.irradiance);
        assert!((before - after).abs() < 1e-3 * before, "{before} {after}");
        // The spot's irradiance: (2000 - 0.2) x the disc's solid angle, 2 pi (1 - cos r).
        let want = (2000.0 - 0.2) * std::f64::consts::TAU * (1.0 - 0.05f64.cos());
        assert!((l.irradiance[0] as f64 - want).abs() < 0.05 * want);
        assert!(split.lighting.rgb.iter().all(|c| c[0] < 1.0));
        assert!(l.share > 0.8, "{}", l.share);
    }

    #[test]
    fn a_light_keeps_its_luminance_and_a_plausible_colour() {
        let c = plausible_colour([0.2, 0.2, 12.0]);
        let lum = luminance([0.2, 0.2, 12.0]);
        assert!((luminance(c) - lum).abs() < 1e-4 * lum);
        let unit = c.map(|v| v as f64 / lum);
        assert!(
            unit.iter().all(|&v| (0.599..=1.401).contains(&v)),
            "{unit:?}"
        );
        assert_eq!(plausible_colour([1.0, 1.0, 1.0]), [1.0, 1.0, 1.0]);
    }

    #[test]
    fn an_overcast_map_and_a_wide_glow_have_no_light() {
        let flat = EquirectMap {
            width: 64,
            height: 32,
            rgb: (0..2048).map(|i| [0.5 + (i % 7) as f32 * 0.1; 3]).collect(),
        };
        assert!(extract_dominant_light(&flat).light.is_none());
        // A bright quarter of the sky is not a compact light.
        let wide = sky_with_sun(DVec3::Z, 1.0, 50.0);
        assert!(extract_dominant_light(&wide).light.is_none());
        // A faint spot that carries little of the energy is not one either.
        let faint = sky_with_sun(DVec3::X, 0.02, 30.0);
        assert!(extract_dominant_light(&faint).light.is_none());
    }

    #[test]
    fn a_light_across_the_seam_is_one_region() {
        // Azimuth 0 is the seam of the equirectangular layout.
        let sun = DVec3::new(0.8, 0.0, 0.6).normalize();
        let l = extract_dominant_light(&sky_with_sun(sun, 0.06, 3000.0))
            .light
            .expect("a light");
        assert!(l.direction.angle_between(sun) < 0.01);
    }
}
