//! Pure geometry on plain data: poses, cameras and projection, sphere sampling, symmetry transforms.
//!
//! No I/O, no GPU, no globals. All math is f64 (DESIGN section 3).

pub(crate) mod camera;
pub(crate) mod chamfer;
pub mod nearest_view;
pub(crate) mod pose;
pub mod so3;
pub mod sphere;
pub mod symmetry;
pub mod triangle_distance;

pub use camera::Camera;
pub use pose::Pose;
pub use symmetry::{ContinuousSymmetry, DiscreteSymmetry, Symmetries};
