//! Keypoint labels for one object instance, as pure functions on plain data (DESIGN sections 5 and 6).
//!
//! Each function implements one equation of the paper and names it in its doc comment.

pub mod batch_visibility;
pub mod instance;
pub(crate) mod mask;
pub mod ppr;
pub(crate) mod ppr_groups;
pub(crate) mod selection;
pub mod symmetry;
pub mod visibility;

pub use instance::{label_instance, InstanceLabels, LabelParams};
pub use mask::MaskView;
pub use symmetry::{canonical_pose, Canonical, SymmetryChoice};
