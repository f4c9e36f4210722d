//! Objects: mesh I/O, normals, model info, built-in shapes, keypoints (FPS), k-NN, PPR matrix and cards.

pub mod builtin;
pub(crate) mod bundle;
pub mod card;
pub mod closed_surface;
pub(crate) mod error;
pub(crate) mod gltf_mesh;
pub mod hole_caps;
pub mod keypoints;
pub(crate) mod knn;
pub mod mesh;
pub mod model_info;
pub(crate) mod normals;
pub(crate) mod obj;
pub mod ply;
pub(crate) mod ppr_matrix;
pub mod prepare;
pub(crate) mod recon_keypoints;
pub mod recon_set;
pub mod source;
pub mod surface_samples;

pub use builtin::Builtin;
pub use card::{CardParams, ObjectCard};
pub use error::ObjectError;
pub use mesh::Mesh;
pub use model_info::ModelInfo;
pub use source::{MeshSource, ObjectSource};
