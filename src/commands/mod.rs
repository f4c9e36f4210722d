//! The commands of the CLI. Each module owns its clap arguments and a `run` function; [`Command`] lists
//! them and [`dispatch`] runs one. `main.rs` only parses the command line and calls [`dispatch`].

pub mod args;
pub(crate) mod assets;
pub(crate) mod bench;
pub(crate) mod bench_filtering;
pub(crate) mod bench_physics;
pub(crate) mod bench_pipeline;
pub(crate) mod bench_sample;
pub(crate) mod check_input;
pub mod demo;
pub(crate) mod error;
pub(crate) mod eval;
pub(crate) mod export_scene;
pub(crate) mod fixture;
pub(crate) mod label;
pub(crate) mod output;
pub(crate) mod prepare;
pub(crate) mod preview;
pub mod recon_fixture;
pub(crate) mod recon_report;
pub(crate) mod render;
pub(crate) mod render_gt;
pub(crate) mod report;
pub(crate) mod serve;

use crate::util::read_limits::ReadLimits;

/// The commands of `vapo-synth`.
#[derive(clap::Subcommand, Debug)]
pub enum Command {
    /// Write object cards (keypoints, normals, k-NN, t_ppr, p_sym) for a BOP models folder or built-ins.
    Prepare(prepare::PrepareArgs),
    /// Add keypoint labels (kp/*.npz, scene_kp_info.json, models_kp/) to an existing BOP dataset.
    Label(label::LabelArgs),
    /// Write a small BOP dataset (poses from a seed, masks from a CPU rasteriser) for tests and benchmarks.
    Fixture(fixture::FixtureArgs),
    /// Render mask/, mask_visib/ and scene_gt_info.json (wgpu) for a BOP dataset from its scene_gt and
    /// scene_camera, then its keypoint labels.
    RenderGt(render_gt::RenderGtArgs),
    /// Score a BOP19 results file against a BOP-layout dataset (VSD, MSSD, MSPD, AR as bop_toolkit;
    /// ADD(-S) and its AUC) into eval.json, eval.md and charts.
    Eval(eval::EvalArgs),
    /// Draw one labelled image: mask outlines and keypoints coloured by visibility or importance.
    Preview(preview::PreviewArgs),
    /// Write a reconstruction set made from a CAD mesh (views on a Fibonacci sphere, each corrupted
    /// where it cannot see), to try the CAD-free path without an image-based reconstructor.
    ReconFixture(recon_fixture::ReconFixtureArgs),
    /// Render a synthetic BOP dataset (train_pbr) from a job spec (JSON).
    Render(render::RenderArgs),
    /// Write one image's sampled scene as glTF 2.0 (meshes, poses, materials, textures, camera) with
    /// its lights, environment map and full intrinsics in documented extras, for Blender or any renderer.
    ExportScene(export_scene::ExportSceneArgs),
    /// Render some or all shards of a job (BOP chunks or webdataset tars); rerunning resumes.
    ///
    /// Shards whose manifest verifies are skipped, the rest are rendered again. With `--workers N`
    /// and no `--worker`, the index comes from JOB_COMPLETION_INDEX (Kubernetes Indexed Job) or
    /// SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN (Slurm array).
    Batch(render::BatchArgs),
    /// Serve the HTTP job API (jobs, shards, metrics) from a data folder.
    ///
    /// Without tokens (--tokens FILE or VAPO_TOKENS=a,b) it binds loopback addresses only.
    Serve(serve::ServeArgs),
    /// Run one reader of untrusted files on FILE and say what it read or why it refused it (exit 3).
    #[command(hide = true)]
    CheckInput(check_input::CheckInputArgs),
    /// Render the built-in demo job (the built-in objects, 12 images) and its contact sheet.
    Demo(demo::DemoArgs),
    /// Reports (visibility: back-face rule vs ray tracing).
    #[command(subcommand)]
    Report(report::ReportCommand),
    /// CC0 assets for machines with internet: `assets fetch` downloads HDRIs (Poly Haven) and material
    /// sets (ambientCG) into the folders the renderer reads, verified and resumable.
    #[command(subcommand)]
    Assets(assets::AssetsCommand),
    /// Benchmarks (see bench/run.sh, which runs the peers on the same input).
    #[command(subcommand, hide = true)]
    Bench(bench::BenchCommand),
}

impl Command {
    /// Whether the command reads untrusted files (`serve`: uploads and specs from clients), so that
    /// the files a mesh refers to are confined to its folder.
    pub fn confines_references(&self) -> bool {
        matches!(self, Command::Serve(_))
    }
}

/// Runs one command; `limits` are the readers' bounds from the global flags.
pub fn dispatch(command: Command, limits: ReadLimits) -> error::Result<()> {
    match command {
        Command::Prepare(a) => prepare::run(a),
        Command::Label(a) => label::run(a),
        Command::Fixture(a) => fixture::run(a),
        Command::RenderGt(a) => render_gt::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Preview(a) => preview::run(a),
        Command::ReconFixture(a) => recon_fixture::run(a),
        Command::Render(a) => render::run_render(a),
        Command::ExportScene(a) => export_scene::run(a),
        Command::Batch(a) => render::run_batch(a),
        Command::Serve(a) => serve::run(a, limits),
        Command::CheckInput(a) => check_input::run(a, limits),
        Command::Demo(a) => demo::run(a),
        Command::Report(c) => report::run(c),
        Command::Assets(c) => assets::run(c),
        Command::Bench(c) => bench::run(c),
    }
}
