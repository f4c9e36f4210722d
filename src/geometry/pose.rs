//! Rigid model-to-camera poses `x_c = R x_m + t` (BOP's `cam_R_m2c`, `cam_t_m2c`; millimetres).

use glam::{DMat3, DVec3};

/// A rigid transform from model to camera coordinates: `x_c = r * x_m + t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub r: DMat3,
    pub t: DVec3,
}

impl Pose {
    pub const IDENTITY: Pose = Pose {
        r: DMat3::IDENTITY,
        t: DVec3::ZERO,
    };

    pub fn new(r: DMat3, t: DVec3) -> Self {
        Pose { r, t }
    }

    /// The 4x4 model-to-camera transform `[R t; 0 1]`.
    pub fn to_mat4(&self) -> glam::DMat4 {
        glam::DMat4::from_cols(
            self.r.x_axis.extend(0.0),
            self.r.y_axis.extend(0.0),
            self.r.z_axis.extend(0.0),
            self.t.extend(1.0),
        )
    }

    /// Builds a pose from BOP's row-major `cam_R_m2c` (9 numbers) and `cam_t_m2c` (3 numbers).
    pub fn from_bop(r_row_major: &[f64; 9], t: &[f64; 3]) -> Self {
        Pose {
            r: mat3_from_row_major(r_row_major),
            t: DVec3::from_array(*t),
        }
    }

    /// The rotation as BOP's row-major 9 numbers.
    pub fn r_row_major(&self) -> [f64; 9] {
        mat3_to_row_major(&self.r)
    }

    /// Maps a model point into the camera frame.
    #[inline]
    pub fn apply(&self, p: DVec3) -> DVec3 {
        self.r * p + self.t
    }

    /// Composes `self` after `other`: `(self * other)(x) = self(other(x))`.
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            r: self.r * other.r,
            t: self.r * other.t + self.t,
        }
    }

    /// The inverse pose, `(R^T, -R^T t)`.
    pub fn inverse(&self) -> Pose {
        let rt = self.r.transpose();
        Pose {
            r: rt,
            t: -(rt * self.t),
        }
    }

    /// The camera centre in model coordinates, `-R^T t`.
    pub fn camera_centre_in_model(&self) -> DVec3 {
        self.inverse().t
    }

    /// The pose of a camera at `eye` (model coordinates) looking at `target`, with `up` towards the top of
    /// the image; OpenCV axes (x right, y down, z forward).
    pub fn look_at(eye: DVec3, target: DVec3, up: DVec3) -> Pose {
        let z = (target - eye).normalize();
        let mut x = z.cross(up);
        if x.length_squared() < 1e-18 {
            x = z.cross(DVec3::X);
            if x.length_squared() < 1e-18 {
                x = z.cross(DVec3::Y);
            }
        }
        // Right = forward x up; down = forward x right (right-handed, y down).
        let x = x.normalize();
        let y = z.cross(x);
        // Rows of R are the camera axes expressed in model coordinates.
        let r = DMat3::from_cols(x, y, z).transpose();
        Pose { r, t: -(r * eye) }
    }
}

/// A 3x3 matrix from 9 row-major numbers.
pub fn mat3_from_row_major(m: &[f64; 9]) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(m[0], m[3], m[6]),
        DVec3::new(m[1], m[4], m[7]),
        DVec3::new(m[2], m[5], m[8]),
    )
}

/// A 3x3 matrix as 9 row-major numbers.
pub fn mat3_to_row_major(m: &DMat3) -> [f64; 9] {
    let r0 = m.row(0);
    let r1 = m.row(1);
    let r2 = m.row(2);
    [r0.x, r0.y, r0.z, r1.x, r1.y, r1.z, r2.x, r2.y, r2.z]
}

/// Largest absolute entry of `R^T R - I`: how far a matrix is from orthonormal.
pub fn orthonormality_error(r: &DMat3) -> f64 {
    let e = r.transpose() * *r - DMat3::IDENTITY;
    e.to_cols_array().iter().fold(0.0f64, |a, v| a.max(v.abs()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_major_round_trip_and_orientation() {
        let m = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
        let r = mat3_from_row_major(&m);
        // Row 0 times e_x is m[0], row 1 times e_x is m[3].
        assert_eq!(r * DVec3::X, DVec3::new(1.0, 4.0, 7.0));
        assert_eq!(mat3_to_row_major(&r), m);
    }

    #[test]
    fn look_at_puts_target_on_the_optical_axis_with_y_down() {
        let eye = DVec3::new(300.0, -200.0, 500.0);
        let pose = Pose::look_at(eye, DVec3::ZERO, DVec3::Z);
        let c = pose.apply(DVec3::ZERO);
        assert!(c.x.abs() < 1e-9 && c.y.abs() < 1e-9 && c.z > 0.0);
        assert!(orthonormality_error(&pose.r) < 1e-12);
        assert!((pose.r.determinant() - 1.0).abs() < 1e-12);
        // The "up" direction of the model maps to negative image y.
        let up = pose.apply(DVec3::new(0.0, 0.0, 10.0)) - c;
        assert!(up.y < 0.0);
        assert!((pose.camera_centre_in_model() - eye).length() < 1e-9);
    }
}
