//! # vapo-synth
//!
//! Training data and labels for visibility-aware keypoint-based 6DoF object pose estimation (VAPO:
//! "Visibility-Aware Keypoint Localization for Efficient 6DoF Object Pose Estimation", Lian et al.).
//!
//! ## Architecture
//!
//! One crate, layered; a module uses only the modules below it (`util` is used by all):
//!
//! ```text
//! main.rs ─> commands   one module per CLI command: its clap arguments and `run` (CommandError)
//!            server     the HTTP layer: axum routes, status codes, OpenAPI (ApiError); no business logic
//!             └─> service   serve's job system: validate once, queue, worker, uploads, reports (Service, Store)
//!   commands, service ─> pipeline   a job from a ValidSpec to shard manifests (run_valid_job, PipelineError)
//!   commands ─> pipeline::existing_dataset::evaluate   `eval`: reads a split, renders VSD's depth (render::gpu)
//!   pipeline ─> eval   the metrics as pure functions: VSD, MSSD, MSPD, ADD(-S), matching, AR, AUC, keypoints
//!                          └─> dataset   every output format: BOP files, ShardWriter, manifests, masks, depth;
//!                                        the output sink: a folder, or an object store (StoreOutput)
//!                          └─> scene     scene sampling: hulls, stable poses, placement, views, lights
//!                          └─> render    render::gpu (the only wgpu code: GpuRenderer) and CPU frames
//!                          └─> raytrace, report   BVH visibility (MeshBvh) and the accuracy report
//!                               └─> labels    the paper's label equations, pure functions (InstanceLabels)
//!                               └─> objects   mesh importers and object cards (Mesh, ObjectCard)
//!                                    └─> geometry  pose, camera, projection, symmetry (Pose, Camera)
//! util: bounded readers, npz, image files, atomic writes, the one SIMD dispatch (Simd)
//! ```
//!
//! The path of a job spec visits each module once, in layer order:
//!
//! 1. `POST /v1/jobs` ([`server`]) hands the body to [`service::Service::submit`], which checks it once
//!    ([`ValidSpec::check`] under the service's rules) into a [`ValidSpec`]: camera resolved, plan made,
//!    every path confined to the configured roots and each reconstruction set's files recorded with
//!    their identity; the spec's canonical JSON is stored as it was hashed. The CLI's `render` and
//!    `batch` (`commands::render`) build the `ValidSpec` from a file through the same check.
//! 2. The worker (or the command) calls [`pipeline::run_valid_job`]: `pipeline::objects` loads each
//!    `pipeline::objects::JobObject` and hashes the inputs, [`pipeline::cards`] prepares the cards, and
//!    then the stages run connected by a bounded channel — `pipeline::sample_stage` (scene from
//!    `(seed, index)`), [`pipeline::render_stage`] on the GPU thread (`pipeline::gpu_scene` holds the
//!    uploaded meshes under `pipeline::gpu_scene::MeshKey`s), [`pipeline::label_stage`] (encode + label)
//!    on the worker pool.
//! 3. [`dataset::shard_writer::ShardWriter`] writes each [`dataset::shard_writer::ImageRecord`], and
//!    `finish` writes the shard's tar and its [`dataset::manifest::Manifest`] last. With `--out
//!    s3://...` that folder is local staging: [`dataset::store_shards::publish_shard`] uploads the
//!    shard's files, its tar, then its manifest (create-only) and removes it from staging.
//!
//! - [`geometry`] and [`labels`] are pure functions on plain data: no I/O, no globals. Each label equation
//!   lives in one small function whose doc comment names the paper equation (`\label{eq:...}`) it
//!   implements.
//! - Importers in [`objects`] produce a CPU [`objects::Mesh`] before anything else looks at it. An object's
//!   origin is an [`objects::ObjectSource`]: one mesh ([`objects::MeshSource`], a CAD file or a built-in)
//!   or a reconstruction set ([`objects::recon_set`], made ready by [`pipeline::recon`]: its visibility
//!   needs the ray tracer, a layer above `objects`).
//! - Only [`render::gpu`] touches wgpu (shaders in `shaders/*.wgsl`, uniform blocks as plain-old-data
//!   structs in `render::gpu::uniforms` checked against the shaders); its device, pipelines and buffers
//!   are created once, meshes are uploaded once per object, and every wait on the GPU is bounded.
//! - Errors are `thiserror` enums, one per layer, that name the file and element (line, vertex, face,
//!   JSON path, spec field, shard); the server maps them to status codes in one place
//!   (`server::error`).
//!
//! Conventions (DESIGN section 3): millimetres; OpenCV camera axes; `x_c = R x_m + t`; pixel (i, j) covers
//! `[i, i+1) x [j, j+1)` and a point's pixel is `(floor u, floor v)` — bop_toolkit's convention.

// The module docs explain the architecture down to the internals (`pub(crate)` modules), for the
// crate's developers, who read them with `cargo doc --document-private-items`; links from public items
// to those internals are meant.
#![allow(rustdoc::private_intra_doc_links)]

pub mod assets;
pub mod commands;
pub mod dataset;
pub mod eval;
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

// The types a user of the library reaches first.
pub use dataset::bop::{
    list_scenes, read_dataset_camera, read_scene_camera, read_scene_gt, DatasetCamera, GtInstance,
    ImageCamera,
};
pub use dataset::depth_png::read_depth_png;
pub use dataset::manifest::Manifest;
pub use dataset::mask_png::read_mask_png;
pub use objects::card::{CardParams, ObjectCard};
pub use pipeline::spec::JobSpec;
pub use pipeline::{run_valid_job, PipelineError, RenderSummary, RunOptions, ValidSpec};
