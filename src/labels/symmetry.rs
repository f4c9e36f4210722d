//! Canonical poses of symmetric objects (paper section "Handling Visibility of Symmetric Objects";
//! DESIGN section 6). All labels of an instance use the canonical pose.

use crate::geometry::symmetry::axis_frame;
use crate::geometry::{ContinuousSymmetry, DiscreteSymmetry, Pose, Symmetries};
use glam::{DMat3, DVec3};
use serde::Serialize;

/// Which symmetry produced the canonical pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SymmetryChoice {
    /// Asymmetric object: the annotated pose.
    None,
    /// Discrete symmetry: candidate `index` (0 = identity, i = `symmetries_discrete[i-1]`).
    Discrete { index: usize },
    /// One continuous axis: rotation `theta` (radians) about it.
    Continuous { theta: f64 },
    /// Variation I: discrete candidate `index`, then `theta` about the continuous axis.
    ContinuousDiscrete { index: usize, theta: f64 },
    /// Variation II: SO(3)-symmetric about the offset.
    Rotational,
}

/// A canonical pose and the symmetry that produced it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Canonical {
    pub pose: Pose,
    pub choice: SymmetryChoice,
}

/// The analytic angle of Eq. cont_sym_analytic, written without the division: with `(a', b')` the first
/// two entries of `Q (R^T t + o)`, `theta = atan2(-b', -a')` minimises `a' cos(theta) + b' sin(theta)`,
/// i.e. the second term of Eq. visib_internal_detail for `n0 = u`, so `n0` faces the camera.
/// `theta = 0` when `a' = b' = 0`.
pub fn continuous_angle(pose: &Pose, sym: &ContinuousSymmetry) -> f64 {
    let q = axis_frame(sym.axis);
    let v = q * (pose.r.transpose() * pose.t + sym.offset);
    if v.x == 0.0 && v.y == 0.0 {
        0.0
    } else {
        (-v.y).atan2(-v.x)
    }
}

/// Applies a symmetry to a pose: `(R S_R, R S_t + t)`.
pub fn apply_symmetry(pose: &Pose, s: &DiscreteSymmetry) -> Pose {
    pose.compose(&s.as_pose())
}

/// Resolves one continuous axis (base case): the pose with `theta` of [`continuous_angle`] applied.
pub fn resolve_continuous(pose: &Pose, sym: &ContinuousSymmetry) -> (Pose, f64) {
    let theta = continuous_angle(pose, sym);
    (apply_symmetry(pose, &sym.at_angle(theta)), theta)
}

/// The score of a candidate pose on `p_sym`: (number of internally visible keypoints, sum of `d.n / |d|`).
/// The count is the paper's criterion; the sum is DESIGN's pose-invariant tie-break.
fn p_sym_score(pose: &Pose, keypoints: &[DVec3], normals: &[DVec3], p_sym: &[u32]) -> (usize, f64) {
    let mut count = 0;
    let mut sum = 0.0;
    for &i in p_sym {
        let (p, n) = (keypoints[i as usize], normals[i as usize]);
        let d = -(pose.r * p + pose.t);
        let dn = d.dot(pose.r * n);
        if dn > 0.0 {
            count += 1;
        }
        sum += dn / d.length();
    }
    (count, sum)
}

/// Picks the candidate with the most internally visible `p_sym` keypoints; ties by the larger sum of
/// `d.n/|d|`, then the lower index.
fn best_candidate(
    candidates: &[Pose],
    keypoints: &[DVec3],
    normals: &[DVec3],
    p_sym: &[u32],
) -> usize {
    let mut best = 0usize;
    let mut best_score = p_sym_score(&candidates[0], keypoints, normals, p_sym);
    for (i, c) in candidates.iter().enumerate().skip(1) {
        let s = p_sym_score(c, keypoints, normals, p_sym);
        if s.0 > best_score.0 || (s.0 == best_score.0 && s.1 > best_score.1) {
            best = i;
            best_score = s;
        }
    }
    best
}

/// The canonical pose of DESIGN section 6 for any combination of symmetries:
/// - none: the pose itself;
/// - discrete: the candidate `(R S_R, R S_t + t)` (identity included) maximising internally visible
///   `p_sym` keypoints (paper: "enumerate the finite equivalent poses");
/// - one continuous axis: Eq. cont_sym_analytic;
/// - one continuous axis + discrete (variation I): theta resolved for each discrete candidate, then the
///   discrete choice among the resolved candidates;
/// - two or more continuous axes (variation II): the rotation mapping model x towards the camera and
///   model z to the camera's y orthogonalised against it.
///
/// `p_sym` is needed when there are discrete symmetries (an empty slice picks the identity).
pub fn canonical_pose(
    pose: &Pose,
    sym: &Symmetries,
    keypoints: &[DVec3],
    normals: &[DVec3],
    p_sym: &[u32],
) -> Canonical {
    if sym.continuous.len() >= 2 {
        return Canonical {
            pose: rotational_canonical(pose, sym.continuous[0].offset),
            choice: SymmetryChoice::Rotational,
        };
    }
    let candidates: Vec<Pose> = std::iter::once(*pose)
        .chain(sym.discrete.iter().map(|s| apply_symmetry(pose, s)))
        .collect();
    match sym.continuous.first() {
        None if sym.discrete.is_empty() => Canonical {
            pose: *pose,
            choice: SymmetryChoice::None,
        },
        None => {
            let index = best_candidate(&candidates, keypoints, normals, p_sym);
            Canonical {
                pose: candidates[index],
                choice: SymmetryChoice::Discrete { index },
            }
        }
        Some(axis) if sym.discrete.is_empty() => {
            let (p, theta) = resolve_continuous(pose, axis);
            Canonical {
                pose: p,
                choice: SymmetryChoice::Continuous { theta },
            }
        }
        Some(axis) => {
            let resolved: Vec<(Pose, f64)> = candidates
                .iter()
                .map(|c| resolve_continuous(c, axis))
                .collect();
            let poses: Vec<Pose> = resolved.iter().map(|r| r.0).collect();
            let index = best_candidate(&poses, keypoints, normals, p_sym);
            Canonical {
                pose: poses[index],
                choice: SymmetryChoice::ContinuousDiscrete {
                    index,
                    theta: resolved[index].1,
                },
            }
        }
    }
}

/// Variation II (SO(3)-symmetric about `o`): `x_c = -normalize(R o + t)`,
/// `z_c = normalize(e_y - (e_y.x_c) x_c)`, `y_c = z_c x x_c`, `R~ = [x_c y_c z_c]`, `t~ = R o + t - R~ o`.
pub fn rotational_canonical(pose: &Pose, o: DVec3) -> Pose {
    let centre = pose.r * o + pose.t;
    let x = -centre.normalize();
    let mut z = DVec3::Y - DVec3::Y.dot(x) * x;
    if z.length_squared() < 1e-24 {
        // The centre lies on the camera's y axis: any perpendicular works; take e_z's.
        z = DVec3::Z - DVec3::Z.dot(x) * x;
    }
    let z = z.normalize();
    let y = z.cross(x);
    let r = DMat3::from_cols(x, y, z);
    Pose::new(r, centre - r * o)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_frame_is_a_rotation_mapping_the_axis_to_z() {
        for a in [DVec3::Z, DVec3::X, DVec3::new(1.0, 2.0, -0.5).normalize()] {
            let q = axis_frame(a);
            assert!((q * a - DVec3::Z).length() < 1e-12);
            assert!((q.determinant() - 1.0).abs() < 1e-12);
        }
    }
}
