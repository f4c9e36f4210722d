//! Camera views on a shell around the scene centre, looking at it with in-plane roll.

use super::occlusion::{self, OcclusionTarget, ScoredObject};
use super::rng::SceneRng;
use crate::geometry::Camera;
use crate::geometry::Pose;
use crate::raytrace::MeshBvh;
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

/// The world-to-camera pose of a camera at `eye` looking at `target`, rolled by `roll` (radians)
/// about its optical axis (BlenderProc's `rotation_from_forward_vec(..., inplane_rot=roll)`).
pub fn look_view(eye: DVec3, target: DVec3, roll: f64) -> Pose {
    let look = Pose::look_at(eye, target, DVec3::Z);
    Pose::new(
        DMat3::from_rotation_z(roll) * look.r,
        DMat3::from_rotation_z(roll) * look.t,
    )
}

/// BlenderProc's `compute_poi`: among `centres`, the one nearest their mean.
pub fn point_of_interest(centres: &[DVec3]) -> DVec3 {
    let mean = centres.iter().copied().sum::<DVec3>() / centres.len().max(1) as f64;
    centres
        .iter()
        .copied()
        .min_by(|a, b| (*a - mean).length().total_cmp(&(*b - mean).length()))
        .unwrap_or(DVec3::ZERO)
}

/// Tries per view of the obstacle-in-view check before the scene is drawn again (BlenderProc tries
/// without end).
pub const VIEW_TRIES: u32 = 100;

/// The obstacle-in-view check's rays: BlenderProc's default `sqrt_number_of_rays`.
pub const CHECK_GRID: u32 = 10;

/// BlenderProc's camera rules (`scene.poi_objects`, `scene.min_view_distance`) and the occlusion
/// target (`scene.occlusion`).
#[derive(Debug, Clone, PartialEq)]
pub struct ViewRules {
    pub camera: Camera,
    /// Look at the point of interest of a random subset of this many targets, from a shell about
    /// the floor's centre.
    pub poi_objects: Option<u32>,
    /// Reject views with a target or distractor closer than this (mm) along the check rays.
    pub min_view_distance_mm: Option<f64>,
    pub occlusion: Option<OcclusionTarget>,
}

/// What the camera rules see of a scene: every placed object (targets and distractors) and the
/// targets' bounding-box centres (for the point of interest).
pub struct ViewScene<'a> {
    pub objects: Vec<ScoredObject<'a>>,
    pub target_centres: Vec<DVec3>,
}

/// The outcome of [`ViewRules::sample_views`]: the views, how many passed no check (the scene is
/// then drawn again), and the scene's `(in range, in view)` target counts when occlusion is scored.
pub struct SampledViews {
    pub views: Vec<Pose>,
    pub unchecked: u32,
    pub occlusion: (u32, u32),
}

impl ViewRules {
    /// One candidate view: the shell, the point of interest and the in-plane roll drawn anew (as
    /// BlenderProc draws all three on every try).
    pub fn candidate(
        &self,
        rng: &mut SceneRng,
        p: &super::sample::SceneParams,
        scene: &ViewScene,
        centre: DVec3,
    ) -> Pose {
        let Some(n) = self.poi_objects else {
            return sample_view(rng, centre, p.camera_distance, p.elevation_deg, p.roll_deg);
        };
        let mut targets = scene.target_centres.clone();
        // A subset without replacement: a partial Fisher-Yates shuffle.
        let k = (n as usize).min(targets.len());
        for i in 0..k {
            let j = i + (rng.next_u64() % (targets.len() - i) as u64) as usize;
            targets.swap(i, j);
        }
        let poi = point_of_interest(&targets[..k]);
        let d = rng.range(p.camera_distance);
        let el = rng.range(p.elevation_deg).to_radians();
        let az = rng.range([-180.0, 180.0]).to_radians();
        let roll = rng.range(p.roll_deg).to_radians();
        let eye = d * DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        look_view(eye, poi, roll)
    }

    /// Whether `view` passes the obstacle-in-view check (always, without a distance).
    pub fn passes(&self, view: &Pose, scene: &ViewScene) -> bool {
        let Some(d) = self.min_view_distance_mm else {
            return true;
        };
        let posed: Vec<(&MeshBvh, Pose)> = scene.objects.iter().map(|o| (o.bvh, o.pose)).collect();
        view_is_clear(view, &self.camera, &posed, d, CHECK_GRID)
    }

    /// The first of [`VIEW_TRIES`] candidates that passes the check, or the last one and `false`.
    fn checked_candidate(
        &self,
        rng: &mut SceneRng,
        p: &super::sample::SceneParams,
        scene: &ViewScene,
        centre: DVec3,
    ) -> (Pose, bool) {
        let mut last = None;
        for _ in 0..VIEW_TRIES {
            let v = self.candidate(rng, p, scene, centre);
            if self.passes(&v, scene) {
                return (v, true);
            }
            last = Some(v);
        }
        (last.expect("VIEW_TRIES > 0"), false)
    }

    /// The scene's views: each the first candidate that passes the check, or with an occlusion
    /// target the chosen ([`occlusion::choose`]) of `candidates` such, and of up to
    /// [`occlusion::EXTRA_DRAWS`] more sets while none reaches the aim (scored in parallel; the draws
    /// stay in order, so the scene is the same on any thread count).
    pub fn sample_views(
        &self,
        rng: &mut SceneRng,
        p: &super::sample::SceneParams,
        scene: &ViewScene,
        centre: DVec3,
    ) -> SampledViews {
        let mut out = SampledViews {
            views: Vec::with_capacity(p.views as usize),
            unchecked: 0,
            occlusion: (0, 0),
        };
        for _ in 0..p.views {
            let Some(target) = self.occlusion else {
                let (v, ok) = self.checked_candidate(rng, p, scene, centre);
                out.unchecked += (!ok) as u32;
                out.views.push(v);
                continue;
            };
            let (v, passed, score) =
                self.occlusion_view(rng, p, scene, centre, &target, out.occlusion);
            out.unchecked += (!passed) as u32;
            out.occlusion.0 += score.0;
            out.occlusion.1 += score.1;
            out.views.push(v);
        }
        out
    }

    /// One view slot under an occlusion target: `candidates` views (each the first of its tries
    /// that passes the check), scored, and up to [`occlusion::EXTRA_DRAWS`] more sets while none
    /// brings the scene's running `(in range, in view)` counts to the aim; returns the chosen view,
    /// whether it passed the check, and its counts.
    fn occlusion_view(
        &self,
        rng: &mut SceneRng,
        p: &super::sample::SceneParams,
        scene: &ViewScene,
        centre: DVec3,
        target: &OcclusionTarget,
        running: (u32, u32),
    ) -> (Pose, bool, (u32, u32)) {
        use rayon::prelude::*;
        let margin = if target.by_keypoints {
            occlusion::AIM_ABOVE_KEYPOINTS
        } else {
            occlusion::AIM_ABOVE
        };
        let aim = (target.fraction + margin).min(1.0);
        let score = |v: &Pose| {
            let f = if target.by_keypoints {
                occlusion::external_keypoint_fractions(&self.camera, v, &scene.objects)
            } else {
                occlusion::visible_fractions(&self.camera, v, &scene.objects)
            };
            occlusion::in_range(&f, target.range)
        };
        let mut drawn: Vec<(Pose, bool)> = Vec::new();
        let mut scores: Vec<(u32, u32)> = Vec::new();
        let mut k = 0;
        for _ in 0..=occlusion::EXTRA_DRAWS {
            let more: Vec<(Pose, bool)> = (0..target.candidates.max(1))
                .map(|_| self.checked_candidate(rng, p, scene, centre))
                .collect();
            let more_scores: Vec<(u32, u32)> = more.par_iter().map(|(v, _)| score(v)).collect();
            drawn.extend(more);
            scores.extend(more_scores);
            // Candidates that failed the check only when none passed.
            let passed: Vec<usize> = (0..drawn.len()).filter(|&k| drawn[k].1).collect();
            let pool: Vec<usize> = if passed.is_empty() {
                (0..drawn.len()).collect()
            } else {
                passed
            };
            let pooled: Vec<(u32, u32)> = pool.iter().map(|&k| scores[k]).collect();
            let (best, reached) = occlusion::choose(running, &pooled, aim);
            k = pool[best];
            if reached {
                break;
            }
        }
        (drawn[k].0, drawn[k].1, scores[k])
    }
}

/// The rays of the obstacle-in-view check: a `grid x grid` lattice over the image, its outer rays
/// through the image's corners and edges (BlenderProc spaces its `sqrt_number_of_rays` so), as unit
/// directions in the camera frame.
pub fn check_rays(camera: &Camera, grid: u32) -> Vec<DVec3> {
    let n = grid.max(2);
    let (w, h) = (camera.width as f64, camera.height as f64);
    let mut rays = Vec::with_capacity((n * n) as usize);
    for row in 0..n {
        for col in 0..n {
            let u = w * col as f64 / (n - 1) as f64;
            let v = h * row as f64 / (n - 1) as f64;
            rays.push(
                DVec3::new(
                    (u - camera.cx) / camera.fx,
                    (v - camera.cy) / camera.fy,
                    1.0,
                )
                .normalize(),
            );
        }
    }
    rays
}

/// BlenderProc's obstacle-in-view check (`perform_obstacle_in_view_check` with `{"min": d}`): whether no
/// object lies closer than `min_distance_mm` to the camera of `view` (world to camera) along any ray of
/// [`check_rays`]. `objects` are the scene's objects (targets and distractors, not the floor or walls):
/// each its mesh's BVH and its model-to-world pose. Distances are along the ray, from the camera centre.
pub fn view_is_clear(
    view: &Pose,
    camera: &Camera,
    objects: &[(&MeshBvh, Pose)],
    min_distance_mm: f64,
    grid: u32,
) -> bool {
    let eye = view.camera_centre_in_model();
    let to_world = view.r.transpose();
    check_rays(camera, grid).iter().all(|d| {
        let dir = to_world * *d;
        objects.iter().all(|(bvh, m)| {
            let to_model = m.r.transpose();
            let (o, dm) = (to_model * (eye - m.t), to_model * dir);
            bvh.closest(o, dm, 0.0)
                .is_none_or(|(t, _)| t >= min_distance_mm)
        })
    })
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

#[cfg(test)]
mod obstacle_in_view_tests {
    use super::*;
    use crate::objects::Builtin;
    use crate::raytrace::triangle::occluded_brute_force;

    fn camera() -> Camera {
        Camera::LINEMOD
    }

    #[test]
    fn the_check_rays_span_the_image_corner_to_corner() {
        let c = camera();
        let rays = check_rays(&c, 10);
        assert_eq!(rays.len(), 100);
        for (ray, (u, v)) in [(rays[0], (0.0, 0.0)), (rays[99], (640.0, 480.0))] {
            let uv = c.project(ray * 1000.0);
            assert!((uv.x - u).abs() < 1e-9 && (uv.y - v).abs() < 1e-9, "{uv:?}");
        }
        assert!(rays.iter().all(|r| (r.length() - 1.0).abs() < 1e-12));
    }

    /// Against a brute force over every triangle of every object, on random views of a small pile.
    #[test]
    fn a_view_is_clear_exactly_when_no_ray_meets_an_object_within_the_distance() {
        let meshes = [
            Builtin::Brick.mesh(),
            Builtin::Mug.mesh(),
            Builtin::Can.mesh(),
        ];
        let bvhs: Vec<MeshBvh> = meshes
            .iter()
            .map(|m| MeshBvh::new(&m.positions, &m.triangles))
            .collect();
        let poses = [
            Pose::new(DMat3::IDENTITY, DVec3::new(0.0, 0.0, 15.0)),
            Pose::new(DMat3::from_rotation_z(0.7), DVec3::new(90.0, 20.0, 0.0)),
            Pose::new(DMat3::from_rotation_x(1.5), DVec3::new(-80.0, -40.0, 35.0)),
        ];
        let objects: Vec<(&MeshBvh, Pose)> = bvhs.iter().zip(poses).collect();
        let c = camera();
        let mut rng = SceneRng::new(11, 0);
        let (mut clear, mut blocked) = (0, 0);
        for _ in 0..40 {
            let view = sample_view(
                &mut rng,
                DVec3::ZERO,
                [150.0, 700.0],
                [10.0, 80.0],
                [-20.0, 20.0],
            );
            let min = 300.0;
            let got = view_is_clear(&view, &c, &objects, min, 10);
            let eye = view.camera_centre_in_model();
            let want = check_rays(&c, 10).iter().all(|d| {
                let dir = view.r.transpose() * *d;
                meshes.iter().zip(&poses).all(|(m, p)| {
                    let world: Vec<DVec3> = m.positions.iter().map(|x| p.apply(*x)).collect();
                    !occluded_brute_force(&world, &m.triangles, eye, dir, 0.0, min)
                })
            });
            assert_eq!(got, want, "{view:?}");
            if got {
                clear += 1
            } else {
                blocked += 1
            }
        }
        // The views sample both outcomes, so the comparison means something.
        assert!(
            clear >= 5 && blocked >= 5,
            "{clear} clear, {blocked} blocked"
        );
    }
}
