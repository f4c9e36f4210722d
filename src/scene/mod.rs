//! Scene sampling (DESIGN section 7): objects resting on a plane in stable poses without
//! interpenetration, or floating; camera views on a shell with in-plane roll; lights, material jitter and
//! plane textures. Every draw comes from the ChaCha stream of `(job seed, scene index)`.
//!
//! World frame: z up, the plane is z = 0.

pub mod collider;
pub mod contact_hull;
pub(crate) mod hull;
pub mod mesh_depth;
pub mod occlusion;
pub mod part_growth;
pub mod physics;
pub mod placement;
pub mod rng;
pub(crate) mod room;
pub mod sample;
pub(crate) mod shape_delegation;
pub mod solid_mesh;
pub(crate) mod stable_poses;
pub mod support_climb;
pub mod surface_contacts;
pub mod views;
