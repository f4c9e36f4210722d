//! Object symmetry transforms (BOP `symmetries_discrete` / `symmetries_continuous`).
//!
//! A symmetry `S = (S_R, S_t)` maps the model onto itself: `x' = S_R x + S_t`. A pose `(R, t)` and
//! `(R S_R, R S_t + t)` show the object identically.

use super::pose::Pose;
use glam::{DMat3, DVec3};

/// A discrete symmetry: row-major 4x4 in BOP, translation in mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiscreteSymmetry {
    pub r: DMat3,
    pub t: DVec3,
}

impl DiscreteSymmetry {
    pub fn as_pose(&self) -> Pose {
        Pose::new(self.r, self.t)
    }
}

/// The orthonormal frame `Q` with rows `(u, w, a)` of DESIGN section 6 for the unit axis `a`:
/// `u = normalize(e_x - (e_x.a) a)` (`e_y` instead when `|a.e_x| > 0.9`), `w = a x u`.
pub fn axis_frame(a: DVec3) -> DMat3 {
    let e = if a.dot(DVec3::X).abs() > 0.9 {
        DVec3::Y
    } else {
        DVec3::X
    };
    let u = (e - e.dot(a) * a).normalize();
    let w = a.cross(u);
    DMat3::from_cols(u, w, a).transpose()
}

/// A continuous symmetry: rotation by any angle about `axis` (unit) through `offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContinuousSymmetry {
    pub axis: DVec3,
    pub offset: DVec3,
}

impl ContinuousSymmetry {
    /// The symmetry that rotates by `theta` about the axis (DESIGN section 6): `S_R = Q^T R_z(theta) Q`
    /// with `Q` = [`axis_frame`], `S_t = o - S_R o`.
    pub fn at_angle(&self, theta: f64) -> DiscreteSymmetry {
        let q = axis_frame(self.axis);
        let r = q.transpose() * DMat3::from_rotation_z(theta) * q;
        DiscreteSymmetry {
            r,
            t: self.offset - r * self.offset,
        }
    }
}

/// All symmetries of an object.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Symmetries {
    pub discrete: Vec<DiscreteSymmetry>,
    pub continuous: Vec<ContinuousSymmetry>,
}

impl Symmetries {
    pub fn none() -> Self {
        Self::default()
    }

    pub fn is_empty(&self) -> bool {
        self.discrete.is_empty() && self.continuous.is_empty()
    }
}
