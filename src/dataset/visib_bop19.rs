//! bop_toolkit's `bop19` visibility rule (`visibility.estimate_visib_mask_gt`), for datasets with real
//! depth: depth images become distance images (`misc.depth_im_to_dist_im_fast`, which uses integer pixel
//! coordinates), and a pixel of the object's rendered silhouette is visible when the object's distance
//! is at most `delta` behind the measured one, or when the measurement is missing (0).

use crate::geometry::Camera;

/// bop_toolkit's default tolerance (mm).
pub const DEFAULT_DELTA_MM: f64 = 15.0;

/// The distance image (mm from the camera centre) of a depth image (Z in mm), as bop_toolkit computes it:
/// `sqrt(((x - cx) Z / fx)^2 + ((y - cy) Z / fy)^2 + Z^2)` at integer pixel coordinates `(x, y)`.
pub fn distance_image(camera: &Camera, depth_mm: &[f32]) -> Vec<f64> {
    let w = camera.width as usize;
    depth_mm
        .iter()
        .enumerate()
        .map(|(p, &z)| {
            let z = z as f64;
            let x = ((p % w) as f64 - camera.cx) * z / camera.fx;
            let y = ((p / w) as f64 - camera.cy) * z / camera.fy;
            (x * x + y * y + z * z).sqrt()
        })
        .collect()
}

/// The `bop19` visible mask: `dist_model > 0 && (dist_model - dist_test <= delta || dist_test == 0)`.
pub fn visible_bop19(dist_test: &[f64], dist_model: &[f64], delta: f64) -> Vec<bool> {
    dist_test
        .iter()
        .zip(dist_model)
        .map(|(&t, &m)| m > 0.0 && (m - t <= delta || t == 0.0))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_uses_integer_pixel_coordinates_and_the_rule_matches_bop_toolkit() {
        let cam = Camera {
            fx: 2.0,
            fy: 4.0,
            cx: 1.0,
            cy: 0.0,
            width: 3,
            height: 1,
        };
        let d = distance_image(&cam, &[10.0, 10.0, 10.0]);
        // x = 0: X = (0 - 1) * 10 / 2 = -5 -> sqrt(25 + 100).
        assert!((d[0] - 125f64.sqrt()).abs() < 1e-12);
        assert_eq!(d[1], 10.0);
        let test = [100.0, 100.0, 0.0, 100.0];
        let model = [114.9, 115.1, 500.0, 0.0];
        assert_eq!(
            visible_bop19(&test, &model, 15.0),
            vec![true, false, true, false]
        );
        // In front of the measurement is visible whatever the distance.
        assert_eq!(visible_bop19(&[100.0], &[20.0], 15.0), vec![true]);
    }
}
