//! Nearest-view selection for CAD-free objects (paper: "Extension for CAD-Free Object Pose Estimation":
//! "for each randomly sampled pose, we render the mesh reconstructed from the closest view"; DESIGN
//! section 11). Mesh i was reconstructed from an image with object-to-camera rotation `R_i`, so it was seen
//! along `R_i^T e_z` in the object frame. A pose (R, t) looks at the object along `R^T normalize(R c + t)`
//! (c the bbox centre); the nearest view is the one with the smallest angle between the two.

use crate::geometry::Pose;
use glam::{DMat3, DVec3};

/// The viewing direction of an input image in the object frame: `R_i^T e_z`.
pub fn view_direction(r_i: &DMat3) -> DVec3 {
    r_i.transpose() * DVec3::Z
}

/// The viewing direction of pose `pose` towards the point `centre` (object frame), in the object frame.
pub fn pose_view_direction(pose: &Pose, centre: DVec3) -> DVec3 {
    pose.r.transpose() * pose.apply(centre).normalize()
}

/// The index of the view (unit directions) with the smallest angle to `pose`'s viewing direction;
/// ties go to the lower index. `None` for no views.
pub fn nearest_view(views: &[DVec3], pose: &Pose, centre: DVec3) -> Option<usize> {
    let d = pose_view_direction(pose, centre);
    let mut best: Option<(usize, f64)> = None;
    for (i, v) in views.iter().enumerate() {
        // The smallest angle is the largest cosine; compare cosines (exact ties keep the lower index).
        let cos = v.normalize().dot(d);
        if best.is_none_or(|(_, c)| cos > c) {
            best = Some((i, cos));
        }
    }
    best.map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rot_y(deg: f64) -> DMat3 {
        DMat3::from_rotation_y(deg.to_radians())
    }

    #[test]
    fn hand_chosen_poses_pick_their_view_and_ties_go_to_the_lower_index() {
        // Views from the front (+z towards the object: R = I), from the right (R_y(90)) and the back.
        let views: Vec<DVec3> = [rot_y(0.0), rot_y(90.0), rot_y(180.0)]
            .iter()
            .map(view_direction)
            .collect();
        assert!((views[0] - DVec3::Z).length() < 1e-12);
        let centre = DVec3::new(1.0, 2.0, 3.0);
        // A camera 500 mm in front, with the object at the image centre: view 0.
        let at = |r: DMat3| Pose::new(r, DVec3::new(0.0, 0.0, 500.0) - r * centre);
        assert_eq!(nearest_view(&views, &at(rot_y(0.0)), centre), Some(0));
        assert_eq!(nearest_view(&views, &at(rot_y(80.0)), centre), Some(1));
        assert_eq!(nearest_view(&views, &at(rot_y(-170.0)), centre), Some(2));
        // Half-way between views 0 and 1 (45 degrees; equal up to rounding): view 0.
        assert_eq!(nearest_view(&views, &at(rot_y(45.0)), centre), Some(0));
        // Equal views: the lower index.
        let same = [views[1], views[1]];
        assert_eq!(nearest_view(&same, &at(rot_y(90.0)), centre), Some(0));
        // The object off the optical axis: the direction is to the object's centre, not the axis.
        let off = Pose::new(DMat3::IDENTITY, DVec3::new(500.0, 0.0, 500.0) - centre);
        let d = pose_view_direction(&off, centre);
        assert!((d - DVec3::new(1.0, 0.0, 1.0).normalize()).length() < 1e-12);
        assert_eq!(nearest_view(&views, &off, centre), Some(0));
        assert_eq!(nearest_view(&[], &off, centre), None);
    }
}
