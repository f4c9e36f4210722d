//! # vapo-synth
//!
//! Training data and labels for visibility-aware keypoint-based 6DoF object pose estimation (VAPO:
//! "Visibility-Aware Keypoint Localization for Efficient 6DoF Object Pose Estimation", Lian et al.).
//!
//! ## Architecture
//!
//! One crate, layered; a layer uses only the layers below it:
//!
//! ```text
//! cli (main.rs) ──> jobs (spec, render, demo, label, render-gt, preview, fixture, report: orchestration)
//!                     ├──> dataset (BOP reader/writer, scene_gt_info, bop19 rule, label files, mask/depth files)
//!                     ├──> scene   (convex hulls, stable poses, placement, views, lights, materials)
//!                     ├──> render  (gpu/ = wgpu only: geometry and appearance passes; frames come back as
//!                     │             CPU images; lighting inputs, environment maps, procedural textures)
//!                     ├──> raytrace, report (BVH visibility, reference buffers; the accuracy report)
//!                     ├──> labels  (visibility, symmetry, ppr, selection: pure functions)
//!                     └──> objects (mesh I/O, normals, model info, built-ins, FPS, k-NN, PPR matrix, cards,
//!                                reconstruction sets and their visible-part keypoints)
//!                            └──> geometry (pose, camera, projection, sphere sampling, symmetry transforms)
//! util (npz containers, PNG frames, image files, atomic writes, SIMD dispatch) is used by every layer.
//! `scene` draws the plain lighting types of `render::lighting`; nothing in `render` depends on `scene`.
//! ```
//!
//! - [`geometry`] and [`labels`] are pure functions on plain data: no I/O, no globals. Each label equation
//!   lives in one small function whose doc comment names the paper equation (`\label{eq:...}`) it implements.
//! - Importers in [`objects`] produce a CPU [`objects::Mesh`] before anything else looks at it. An object's
//!   origin is an [`objects::ObjectSource`]: one mesh ([`objects::MeshSource`], a CAD file or a built-in)
//!   or a reconstruction set ([`objects::recon_set`], made ready by [`pipeline::recon`]: its visibility needs
//!   the ray tracer, a layer above `objects`); layers above take an [`objects::ObjectCard`] plus the mesh
//!   to draw for a pose.
//! - Only [`render::gpu`] touches wgpu (shaders in `shaders/*.wgsl`); its device, pipelines and buffers are
//!   created once, meshes are uploaded once per object, and every wait on the GPU is bounded.
//! - Errors are `thiserror` enums that name the file and element (line, vertex, face, JSON path).
//!
//! Conventions (DESIGN section 3): millimetres; OpenCV camera axes; `x_c = R x_m + t`; pixel (i, j) covers
//! `[i, i+1) x [j, j+1)` and a point's pixel is `(floor u, floor v)` — bop_toolkit's convention.

pub mod commands;
pub mod dataset;
pub mod geometry;
pub mod labels;
pub mod objects;
pub mod pipeline;
pub mod raytrace;
pub mod render;
pub mod report;
pub mod scene;
pub mod server;
pub mod service;
pub mod util;
