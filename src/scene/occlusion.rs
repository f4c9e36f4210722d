//! Views chosen for occlusion (`scene.occlusion`): candidate views are scored before rendering by each
//! target's visible fraction (BOP's `visib_fract`: pixels where it is the nearest surface over pixels
//! it covers), ray cast with the objects' BVHs at reduced resolution, and each view slot takes the
//! candidate that brings the scene's share of targets in the asked range to the asked fraction (plus
//! [`AIM_ABOVE`]) with the least excess; while none reaches it, up to [`EXTRA_DRAWS`] more sets of
//! candidates are drawn, then the highest share is taken. The floor and walls occlude nothing
//! here (objects stand on the floor, cameras inside the walls).

use crate::geometry::{Camera, Pose};
use crate::raytrace::MeshBvh;
use glam::DVec3;

/// The occlusion target of a job.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OcclusionTarget {
    /// The `visib_fract` range that counts, `[lo, hi]` inclusive.
    pub range: [f64; 2],
    /// The share of annotated instances asked to fall in it.
    pub fraction: f64,
    /// Candidate views per view slot.
    pub candidates: u32,
    /// Score the share of externally visible keypoints ([`external_keypoint_fractions`]) instead of
    /// the visible fraction.
    pub by_keypoints: bool,
}

/// How many more sets of `candidates` a view slot draws while none of its candidates reaches the aim
/// (a pile that hides little in most views still has some that hide more).
pub const EXTRA_DRAWS: u32 = 3;

/// The longer image side, in rays, of the scoring grid.
pub const SCORE_RAYS_PER_SIDE: u32 = 96;

/// How far above the asked fraction the views aim (on the scored share): the 96-ray scoring misjudges
/// a few instances near the range's ends, so a job whose views scored exactly the fraction measured
/// 49.8% in its written `scene_gt_info` against 50% asked (docs/job-spec.md).
pub const AIM_ABOVE: f64 = 0.02;

/// [`AIM_ABOVE`] when keypoints are scored: 64 keypoints by nearest hit overestimated the labels'
/// share (512 keypoints by the visible mask) by 3 points on the `bop_ycbv` example (52.0% scored,
/// 49.1% written).
pub const AIM_ABOVE_KEYPOINTS: f64 = 0.05;

/// A placed object as the scorer sees it: its BVH, model-to-world pose, the world centre and radius
/// of a sphere around it, and whether it is a target.
#[derive(Clone, Copy)]
pub struct ScoredObject<'a> {
    pub bvh: &'a MeshBvh,
    pub pose: Pose,
    pub centre: DVec3,
    pub radius: f64,
    pub target: bool,
    /// Keypoints of a target in its model frame (the first FPS keypoints,
    /// [`crate::scene::placement::PlacementGeometry::scoring_keypoints`]); empty for a distractor or
    /// when keypoints are not scored.
    pub keypoints: &'a [DVec3],
}

/// The distance along the ray `eye + s d` (world frame, `d` unit) to `o`'s surface, if the ray meets
/// it: the bounding sphere first, then the BVH in the model frame `frame` (`R_m2w^T`, `t_m2w`).
fn ray_hit(o: &ScoredObject, frame: (glam::DMat3, DVec3), eye: DVec3, d: DVec3) -> Option<f64> {
    let oc = o.centre - eye;
    let along = oc.dot(d);
    if oc.length_squared() - along * along > o.radius * o.radius {
        return None;
    }
    let (rt, t) = frame;
    o.bvh.closest(rt * (eye - t), rt * d, 0.0).map(|h| h.0)
}

/// Each target's visible fraction from `view` (world to camera), in `objects`' order of targets;
/// `None` for a target no ray meets (out of view). Rays through the centres of a grid with
/// [`SCORE_RAYS_PER_SIDE`] cells along the longer side.
pub fn visible_fractions(
    camera: &Camera,
    view: &Pose,
    objects: &[ScoredObject],
) -> Vec<Option<f64>> {
    let step = (camera.width.max(camera.height) as f64 / SCORE_RAYS_PER_SIDE as f64).max(1.0);
    let (nx, ny) = (
        (camera.width as f64 / step).ceil() as u32,
        (camera.height as f64 / step).ceil() as u32,
    );
    let eye = view.camera_centre_in_model();
    let to_world = view.r.transpose();
    // Each object's model frame, once.
    let frames: Vec<(glam::DMat3, DVec3)> = objects
        .iter()
        .map(|o| (o.pose.r.transpose(), o.pose.t))
        .collect();
    let mut full = vec![0u32; objects.len()];
    let mut visible = vec![0u32; objects.len()];
    let mut hits: Vec<(usize, f64)> = Vec::with_capacity(objects.len());
    for j in 0..ny {
        for i in 0..nx {
            let (u, v) = ((i as f64 + 0.5) * step, (j as f64 + 0.5) * step);
            let d = to_world
                * DVec3::new(
                    (u - camera.cx) / camera.fx,
                    (v - camera.cy) / camera.fy,
                    1.0,
                )
                .normalize();
            hits.clear();
            for (k, o) in objects.iter().enumerate() {
                if let Some(hit) = ray_hit(o, frames[k], eye, d) {
                    hits.push((k, hit));
                }
            }
            if let Some(&(nearest, _)) = hits.iter().min_by(|a, b| a.1.total_cmp(&b.1)) {
                visible[nearest] += 1;
            }
            for (k, _) in &hits {
                full[*k] += 1;
            }
        }
    }
    objects
        .iter()
        .enumerate()
        .filter(|(_, o)| o.target)
        .map(|(k, _)| (full[k] > 0).then(|| visible[k] as f64 / full[k] as f64))
        .collect()
}

/// Each target's share of externally visible keypoints from `view`, in `objects`' order of targets,
/// as the labels' `v_ex` decides it from the visible mask: a keypoint counts when it projects into the
/// image in front of the camera and the nearest surface along its ray is the target's own (its back
/// side included); `None` for a target none of whose keypoints is in the image.
pub fn external_keypoint_fractions(
    camera: &Camera,
    view: &Pose,
    objects: &[ScoredObject],
) -> Vec<Option<f64>> {
    let eye = view.camera_centre_in_model();
    let frames: Vec<(glam::DMat3, DVec3)> = objects
        .iter()
        .map(|o| (o.pose.r.transpose(), o.pose.t))
        .collect();
    let nearest = |d: DVec3| {
        objects
            .iter()
            .enumerate()
            .filter_map(|(k, o)| ray_hit(o, frames[k], eye, d).map(|h| (k, h)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|h| h.0)
    };
    objects
        .iter()
        .enumerate()
        .filter(|(_, o)| o.target)
        .map(|(k, o)| {
            let (mut seen, mut visible) = (0u32, 0u32);
            for &x in o.keypoints {
                let w = o.pose.apply(x);
                let c = view.apply(w);
                if c.z <= 0.0 {
                    continue;
                }
                let uv = camera.project(c);
                if uv.x < 0.0
                    || uv.y < 0.0
                    || uv.x >= camera.width as f64
                    || uv.y >= camera.height as f64
                {
                    continue;
                }
                seen += 1;
                visible += (nearest((w - eye).normalize()) == Some(k)) as u32;
            }
            // Keypoints outside the image are not visible: the share is over all of them.
            (seen > 0).then(|| visible as f64 / o.keypoints.len() as f64)
        })
        .collect()
}

/// How many of `fractions` (targets in view) lie in `range`, and how many are in view.
pub fn in_range(fractions: &[Option<f64>], range: [f64; 2]) -> (u32, u32) {
    let seen: Vec<f64> = fractions.iter().flatten().copied().collect();
    let inside = seen
        .iter()
        .filter(|f| **f >= range[0] && **f <= range[1])
        .count();
    (inside as u32, seen.len() as u32)
}

/// The candidate for the next view slot, and whether it reaches `fraction`: given the scene's running
/// `(in range, in view)` counts and each candidate's, the one whose running share reaches `fraction`
/// with the least excess; the one with the highest share when none reaches it (the first on ties).
pub fn choose(running: (u32, u32), candidates: &[(u32, u32)], fraction: f64) -> (usize, bool) {
    let share = |c: &(u32, u32)| {
        let (i, n) = (running.0 + c.0, running.1 + c.1);
        if n == 0 {
            0.0
        } else {
            i as f64 / n as f64
        }
    };
    let reaching = candidates
        .iter()
        .enumerate()
        .filter(|(_, c)| share(c) >= fraction)
        .min_by(|a, b| share(a.1).total_cmp(&share(b.1)));
    match reaching {
        Some((k, _)) => (k, true),
        None => (
            candidates
                .iter()
                .enumerate()
                .fold((0, f64::MIN), |best, (k, c)| {
                    if share(c) > best.1 {
                        (k, share(c))
                    } else {
                        best
                    }
                })
                .0,
            false,
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::Builtin;

    /// A target sphere of radius `r` at `at`, unrotated, scored with `keypoints`.
    fn target_at<'a>(
        bvh: &'a MeshBvh,
        at: DVec3,
        r: f64,
        keypoints: &'a [DVec3],
    ) -> ScoredObject<'a> {
        ScoredObject {
            bvh,
            pose: Pose::new(glam::DMat3::IDENTITY, at),
            centre: at,
            radius: r,
            target: true,
            keypoints,
        }
    }

    fn camera() -> Camera {
        Camera::LINEMOD
    }

    /// The far sphere's keypoints behind a near sphere: a keypoint is externally visible exactly when
    /// the segment from the camera to it misses the near sphere (checked analytically, keypoints within
    /// 2 mm of the near sphere's tangent cone left out); the near one sees all its own.
    #[test]
    fn keypoints_behind_a_sphere_are_hidden_where_their_rays_meet_it() {
        let mesh = Builtin::Sphere.mesh();
        let bvh = MeshBvh::new(&mesh.positions, &mesh.triangles);
        let g = crate::scene::placement::PlacementGeometry::new(std::sync::Arc::new(mesh.clone()));
        let kp = g.scoring_keypoints();
        assert_eq!(kp.len(), crate::scene::placement::SCORING_KEYPOINTS);
        let r = mesh
            .positions
            .iter()
            .map(|p| p.length())
            .fold(0.0, f64::max);
        let eye = DVec3::new(0.0, 0.0, 1000.0);
        let view = Pose::look_at(eye, DVec3::ZERO, DVec3::Y);
        let near = DVec3::new(0.5 * r, 0.0, 400.0);
        let objects = [
            target_at(&bvh, DVec3::ZERO, r, kp),
            target_at(&bvh, near, r, kp),
        ];
        let f = external_keypoint_fractions(&camera(), &view, &objects);
        assert_eq!(f[1], Some(1.0));
        // Analytically: the distance from the near centre to the segment eye → keypoint.
        let (mut hidden, mut unsure) = (0usize, 0usize);
        for &x in kp {
            let d = (x - eye).normalize();
            let along = (near - eye).dot(d).clamp(0.0, (x - eye).length());
            let miss = ((near - eye) - d * along).length() - r;
            if miss.abs() < 2.0 {
                unsure += 1;
            } else if miss < 0.0 {
                hidden += 1;
            }
        }
        let got = f[0].unwrap() * kp.len() as f64;
        let want = (kp.len() - hidden) as f64;
        assert!(
            hidden > 5 && hidden < kp.len() - 5,
            "{hidden} hidden: not a partial case"
        );
        assert!(
            (got - want).abs() <= unsure as f64,
            "{got} visible vs {want} (±{unsure})"
        );
    }

    /// Two spheres on the optical axis, the near one hiding part of the far one: the far one's
    /// fraction is the share of its disc outside the near one's (an independent, analytic value).
    #[test]
    fn a_sphere_behind_a_sphere_is_hidden_by_the_share_of_their_discs_that_overlaps() {
        let mesh = Builtin::Sphere.mesh();
        let bvh = MeshBvh::new(&mesh.positions, &mesh.triangles);
        let r = mesh
            .positions
            .iter()
            .map(|p| p.length())
            .fold(0.0, f64::max);
        let view = Pose::look_at(DVec3::new(0.0, 0.0, 1000.0), DVec3::ZERO, DVec3::Y);
        // Far sphere at the origin; the near one 400 mm closer and shifted sideways by `s`.
        let s = 0.8 * r;
        let near = DVec3::new(s, 0.0, 400.0);
        let objects = [
            target_at(&bvh, DVec3::ZERO, r, &[]),
            target_at(&bvh, near, r, &[]),
        ];
        let f = visible_fractions(&camera(), &view, &objects);
        assert_eq!(f[1], Some(1.0));
        // Discs on the image: radii (in pixels) and the centres' distance; the far disc's visible
        // share is 1 - overlap / its area (circle-circle intersection).
        let fx = camera().fx;
        let (r1, r2) = (r * fx / 1000.0, r * fx / 600.0);
        let d = s * fx / 600.0;
        let lens = |a: f64, b: f64, d: f64| {
            a * a * ((d * d + a * a - b * b) / (2.0 * d * a)).acos()
                + b * b * ((d * d + b * b - a * a) / (2.0 * d * b)).acos()
                - 0.5 * ((-d + a + b) * (d + a - b) * (d - a + b) * (d + a + b)).sqrt()
        };
        let want = 1.0 - lens(r1, r2, d) / (std::f64::consts::PI * r1 * r1);
        let got = f[0].unwrap();
        assert!((got - want).abs() < 0.05, "{got} vs {want}");
        assert_eq!(in_range(&f, [0.1, 0.7]), ((want <= 0.7) as u32, 2));
        // Out of view: None.
        let away = Pose::look_at(
            DVec3::new(0.0, 0.0, 1000.0),
            DVec3::new(0.0, 5000.0, 1000.0),
            DVec3::Z,
        );
        assert_eq!(
            visible_fractions(&camera(), &away, &objects),
            vec![None, None]
        );
    }

    #[test]
    fn the_choice_reaches_the_fraction_with_the_least_excess() {
        // Running 1 of 4; candidates add (in, seen).
        let c = [(0, 4), (4, 4), (2, 4), (3, 4)];
        // Target 0.5: (1+2)/8 = 0.375 no; (1+3)/8 = 0.5 yes, (1+4)/8 = 0.625 yes: the least excess.
        assert_eq!(choose((1, 4), &c, 0.5), (3, true));
        // Unreachable target: the highest share, reported as not reaching it.
        assert_eq!(choose((1, 4), &c, 0.9), (1, false));
        // Target 0: the lowest share that reaches it.
        assert_eq!(choose((1, 4), &c, 0.0), (0, true));
    }
}
