//! Camera views on a shell around the scene centre, looking at it with in-plane roll.

use super::rng::SceneRng;
use crate::geometry::Pose;
use glam::{DMat3, DVec3};

/// The world-to-camera pose (OpenCV axes) of a camera at `distance` from `target`, at `elevation` and
/// `azimuth` (radians; world z up), rolled by `roll` about its optical axis.
pub fn shell_view(target: DVec3, distance: f64, elevation: f64, azimuth: f64, roll: f64) -> Pose {
    let dir = DVec3::new(
        elevation.cos() * azimuth.cos(),
        elevation.cos() * azimuth.sin(),
        elevation.sin(),
    );
    let eye = target + distance * dir;
    let look = Pose::look_at(eye, target, DVec3::Z);
    let r = DMat3::from_rotation_z(roll) * look.r;
    Pose::new(r, DMat3::from_rotation_z(roll) * look.t)
}

/// Draws a view: distance, elevation (degrees) and roll (degrees) from their ranges, azimuth uniform.
pub fn sample_view(
    rng: &mut SceneRng,
    target: DVec3,
    distance: [f64; 2],
    elevation_deg: [f64; 2],
    roll_deg: [f64; 2],
) -> Pose {
    let d = rng.range(distance);
    let el = rng.range(elevation_deg).to_radians();
    let az = rng.range([0.0, 360.0]).to_radians();
    let roll = rng.range(roll_deg).to_radians();
    shell_view(target, d, el, az, roll)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_target_projects_to_the_optical_axis_and_up_stays_up_without_roll() {
        let target = DVec3::new(10.0, -20.0, 5.0);
        let v = shell_view(target, 700.0, 0.6, 1.3, 0.0);
        let t = v.apply(target);
        assert!(t.x.abs() < 1e-9 && t.y.abs() < 1e-9 && (t.z - 700.0).abs() < 1e-9);
        // A point above the target appears above it in the image (smaller y, OpenCV y down).
        assert!(v.apply(target + DVec3::Z * 10.0).y < 0.0);
        let rolled = shell_view(target, 700.0, 0.6, 1.3, 0.5);
        let t = rolled.apply(target);
        assert!(t.x.abs() < 1e-9 && t.y.abs() < 1e-9);
        assert!((rolled.r.determinant() - 1.0).abs() < 1e-12);
    }
}
