//! Uniform sampling of rotations.

use glam::{DMat3, DQuat};
use std::f64::consts::PI;

/// A rotation uniformly distributed over SO(3) from three independent uniforms in [0, 1)
/// (Shoemake's subgroup algorithm).
pub fn rotation_from_uniforms(u1: f64, u2: f64, u3: f64) -> DMat3 {
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let (t1, t2) = (2.0 * PI * u2, 2.0 * PI * u3);
    let q = DQuat::from_xyzw(a * t1.sin(), a * t1.cos(), b * t2.sin(), b * t2.cos());
    DMat3::from_quat(q.normalize())
}
