//! The `vapo-synth` command line. All work is done by the library; this file parses arguments, prints
//! summaries and maps errors to exit codes.

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use vapo_synth::commands::bench;
use vapo_synth::commands::demo::run_demo;
use vapo_synth::commands::fixture::{write_fixture, FixtureSpec};
use vapo_synth::commands::label::{label_dataset, ExternalSource, InternalSource, LabelOptions};
use vapo_synth::commands::preview::{write_preview, PreviewOptions};
use vapo_synth::commands::render_gt::{render_gt, DepthOutput, DepthRule, RenderGtOptions};
use vapo_synth::geometry::Camera;
use vapo_synth::labels::LabelParams;
use vapo_synth::objects::prepare::{prepare_builtins, prepare_models};
use vapo_synth::objects::{Builtin, CardParams};
use vapo_synth::pipeline::plan::{worker_index_from_env, Plan};
use vapo_synth::pipeline::spec::JobSpec;
use vapo_synth::pipeline::visibility_report::visibility_report;
use vapo_synth::pipeline::{render_job, run_job, RunOptions};
use vapo_synth::report::preview::PreviewColour;
use vapo_synth::report::visibility::VisibilityReportOptions;
use vapo_synth::util::read_limits::{set_process_policy, ReadLimits, ReadPolicy};

#[derive(Parser)]
#[command(
    name = "vapo-synth",
    version,
    about = "Training data and labels for VAPO 6DoF pose estimation"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    #[command(flatten)]
    limits: LimitArgs,
}

/// Bounds of every reader of mesh and image files (every command; `serve` applies them to uploads too).
#[derive(clap::Args, Clone, Copy)]
struct LimitArgs {
    /// Largest width or height of an image a reader decodes (textures, backgrounds, maps).
    #[arg(long, global = true, default_value_t = ReadLimits::DEFAULT.max_image_side)]
    max_image_side: u32,
    /// Largest width x height of an image a reader decodes.
    #[arg(long, global = true, default_value_t = ReadLimits::DEFAULT.max_image_pixels)]
    max_image_pixels: u64,
    /// Most vertices a mesh file may declare.
    #[arg(long, global = true, default_value_t = ReadLimits::DEFAULT.max_vertices)]
    max_vertices: u64,
    /// Most faces a mesh file may declare.
    #[arg(long, global = true, default_value_t = ReadLimits::DEFAULT.max_faces)]
    max_faces: u64,
}

impl LimitArgs {
    fn limits(self) -> ReadLimits {
        ReadLimits {
            max_image_side: self.max_image_side,
            max_image_pixels: self.max_image_pixels,
            max_vertices: self.max_vertices,
            max_faces: self.max_faces,
        }
    }
}

#[derive(clap::Args, Clone, Copy)]
struct KeypointArgs {
    /// Number of keypoints N (FPS over mesh vertices).
    #[arg(long, default_value_t = 512)]
    n: usize,
    /// k of the k-NN graph.
    #[arg(long, default_value_t = 20)]
    k: usize,
    /// PPR damping factor c.
    #[arg(long, default_value_t = 0.85)]
    c: f64,
}

impl KeypointArgs {
    fn params(&self) -> CardParams {
        CardParams {
            n: self.n,
            k: self.k,
            c: self.c,
        }
    }
}

#[derive(clap::ValueEnum, Clone, Copy)]
enum VisibilityArg {
    BackFace,
    Raytraced,
}

#[derive(clap::ValueEnum, Clone, Copy)]
enum ExternalArg {
    Mask,
    Depth,
}

#[derive(clap::ValueEnum, Clone, Copy)]
enum DepthArg {
    Png,
    Exr,
}

#[derive(clap::ValueEnum, Clone, Copy)]
enum ColourArg {
    Visibility,
    Importance,
}

#[derive(Subcommand)]
enum Command {
    /// Write object cards (keypoints, normals, k-NN, t_ppr, p_sym) for a BOP models folder or built-ins.
    Prepare {
        /// BOP models folder with obj_XXXXXX.ply (and models_info.json).
        #[arg(long, conflicts_with = "builtin")]
        models: Option<PathBuf>,
        /// Built-in objects by name (mug, can, brick, sphere, rock, spool) or `all`.
        #[arg(long, value_delimiter = ',')]
        builtin: Option<Vec<String>>,
        /// Object ids to prepare (default: all in the folder).
        #[arg(long, value_delimiter = ',')]
        ids: Option<Vec<u32>>,
        /// Scale from the mesh units to millimetres.
        #[arg(long, default_value_t = 1.0)]
        scale: f64,
        /// A CAD-free object: `ID=SET.json`, its card from the reconstruction set's visible parts
        /// (repeatable; alone or with --models / --builtin).
        #[arg(long, value_parser = parse_recon_arg)]
        recon: Vec<(u32, PathBuf)>,
        #[command(flatten)]
        kp: KeypointArgs,
        /// Output folder for obj_XXXXXX.npz / .json.
        #[arg(long)]
        out: PathBuf,
    },
    /// Add keypoint labels (kp/*.npz, scene_kp_info.json, models_kp/) to an existing BOP dataset.
    Label {
        /// Dataset root (with models/ and the split folder).
        #[arg(long)]
        dataset: PathBuf,
        /// Split folder, e.g. train_pbr, test.
        #[arg(long)]
        split: String,
        #[command(flatten)]
        kp: KeypointArgs,
        /// Visible fraction below which the first N/2 FPS keypoints are selected.
        #[arg(long, default_value_t = 0.1)]
        min_visible_fraction: f64,
        /// Internal visibility: the paper's back-face rule, or exact ray-traced self-occlusion.
        #[arg(long, value_enum, default_value = "back-face")]
        visibility: VisibilityArg,
        /// External visibility: from mask_visib, or from the scene's depth images (depth/).
        #[arg(long, value_enum, default_value = "mask")]
        external: ExternalArg,
        /// With --external depth: the largest |Z - depth| (mm) of a visible keypoint.
        #[arg(long, default_value_t = 15.0)]
        depth_tolerance: f64,
        /// Label all other scenes when one fails (the exit status still reports the failure).
        #[arg(long)]
        keep_going: bool,
        /// A CAD-free object: `ID=SET.json`, its card from the reconstruction set's visible parts
        /// (repeatable).
        #[arg(long, value_parser = parse_recon_arg)]
        recon: Vec<(u32, PathBuf)>,
    },
    /// Write a small BOP dataset (poses from a seed, masks from a CPU rasteriser) for tests and benchmarks.
    Fixture {
        /// BOP models folder to draw objects from (default: the built-in objects).
        #[arg(long)]
        models: Option<PathBuf>,
        #[arg(long, value_delimiter = ',')]
        ids: Option<Vec<u32>>,
        #[arg(long, default_value = "train")]
        split: String,
        #[arg(long, default_value_t = 1)]
        scenes: u32,
        /// Images per scene.
        #[arg(long, default_value_t = 10)]
        images: u32,
        /// Objects per image.
        #[arg(long, default_value_t = 3)]
        objects: u32,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
    },
    /// Render mask/, mask_visib/ and scene_gt_info.json (wgpu) for a BOP dataset from its scene_gt and
    /// scene_camera, then its keypoint labels.
    RenderGt {
        /// Dataset root (with models/, camera.json and the split folder).
        #[arg(long)]
        dataset: PathBuf,
        /// Split folder, e.g. test.
        #[arg(long)]
        split: String,
        /// Replace existing mask/, mask_visib/ and scene_gt_info.json.
        #[arg(long)]
        overwrite: bool,
        /// With depth images: bop_toolkit's bop19 tolerance (mm).
        #[arg(long, default_value_t = 15.0)]
        delta: f64,
        /// Ignore depth images (exclusive masks from the id buffer).
        #[arg(long)]
        ignore_depth: bool,
        /// Also write the rendered scene depth into depth_rendered/ (png: 16-bit, the image's depth_scale;
        /// exr: float32 mm).
        #[arg(long, value_enum)]
        write_depth: Option<DepthArg>,
        /// Masks and scene_gt_info only, no keypoint labels.
        #[arg(long)]
        no_labels: bool,
        #[command(flatten)]
        kp: KeypointArgs,
    },
    /// Draw one labelled image: mask outlines and keypoints coloured by visibility or importance.
    Preview {
        #[arg(long)]
        dataset: PathBuf,
        #[arg(long)]
        split: String,
        #[arg(long)]
        scene: u32,
        #[arg(long)]
        image: u32,
        /// Keypoint colours.
        #[arg(long, value_enum, default_value = "visibility")]
        colour: ColourArg,
        /// Enlargement of the drawing (1 to 8), so that dense keypoints stay legible.
        #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=8))]
        zoom: u32,
        /// Output PNG.
        #[arg(long)]
        out: PathBuf,
    },
    /// Write a reconstruction set made from a CAD mesh (views on a Fibonacci sphere, each corrupted
    /// where it cannot see), to try the CAD-free path without an image-based reconstructor.
    ReconFixture {
        /// The CAD mesh (PLY, OBJ, glTF) in mm.
        #[arg(long, conflicts_with = "builtin")]
        mesh: Option<PathBuf>,
        /// A built-in object instead (mug, can, brick, sphere, rock, spool).
        #[arg(long)]
        builtin: Option<String>,
        #[arg(long, default_value_t = 8)]
        views: usize,
        /// Largest displacement of unseen vertices, as a fraction of the diameter.
        #[arg(long, default_value_t = 0.1)]
        corrupt: f64,
        /// Write the meshes as Wonder3D does (and the manifest with the wonder3d preset).
        #[arg(long)]
        wonder3d: bool,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output folder for set.json and view_{i}.ply.
        #[arg(long)]
        out: PathBuf,
    },
    /// Render a synthetic BOP dataset (train_pbr) from a job spec (JSON).
    Render {
        /// The job spec.
        job: PathBuf,
        /// Output folder (models/, models_kp/, camera.json, train_pbr/, job.json).
        #[arg(long)]
        out: PathBuf,
    },
    /// Render some or all shards of a job (BOP chunks or webdataset tars); rerunning resumes.
    ///
    /// Shards whose manifest verifies are skipped, the rest are rendered again. With `--workers N`
    /// and no `--worker`, the index comes from JOB_COMPLETION_INDEX (Kubernetes Indexed Job) or
    /// SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN (Slurm array).
    Batch {
        /// The job spec.
        job: PathBuf,
        /// Output folder (shared by all workers).
        #[arg(long)]
        out: PathBuf,
        /// Shards to render, e.g. `0,5-9` (default: all, or this worker's).
        #[arg(long, conflicts_with_all = ["worker", "workers"])]
        shards: Option<String>,
        /// This worker's index (0-based); shards index, index + N, index + 2N, ...
        #[arg(long, requires = "workers")]
        worker: Option<u64>,
        /// Number of workers splitting the job.
        #[arg(long)]
        workers: Option<u64>,
    },
    /// Serve the HTTP job API (jobs, shards, metrics) from a data folder.
    ///
    /// Without tokens (--tokens FILE or VAPO_TOKENS=a,b) it binds loopback addresses only.
    Serve {
        /// Database (vapo.sqlite) and job outputs (jobs/{id}/).
        #[arg(long)]
        data: PathBuf,
        #[arg(long, default_value = "127.0.0.1:8080")]
        addr: std::net::SocketAddr,
        /// Folders specs may read models, cameras, HDR maps and backgrounds from (repeatable);
        /// relative spec paths resolve against the first.
        #[arg(long = "models-root")]
        models_roots: Vec<PathBuf>,
        /// A file of bearer tokens, one per line.
        #[arg(long)]
        tokens: Option<PathBuf>,
        /// Largest request body in bytes.
        #[arg(long, default_value_t = 1 << 20)]
        max_body: usize,
        /// Largest object upload (POST /v1/objects) in bytes.
        #[arg(long, default_value_t = 256 << 20)]
        max_upload: usize,
        /// Most images per job.
        #[arg(long, default_value_t = 1_000_000)]
        max_images: u64,
        /// Largest image in pixels (width x height).
        #[arg(long, default_value_t = 4096 * 4096)]
        max_pixels: u64,
        /// Free space (MiB) the data folder keeps: uploads and jobs are refused (507) below it.
        #[arg(long, default_value_t = 1024)]
        min_free_mb: u64,
        /// Most uploads checked at once (429 beyond).
        #[arg(long, default_value_t = 2)]
        max_concurrent_uploads: usize,
        /// Most visibility reports computed at once (429 beyond).
        #[arg(long, default_value_t = 1)]
        max_concurrent_reports: usize,
        /// Seconds a client has to send a request's line and headers, and between pieces of a body.
        #[arg(long, default_value_t = 30)]
        request_timeout_s: u64,
        /// Log lines on stderr: `text` for people, `json` (one object per line) for log collectors.
        #[arg(long, value_enum, default_value_t = LogFormat::Text)]
        log_format: LogFormat,
    },
    /// Run one reader of untrusted files on FILE and say what it read or why it refused it (exit 3).
    #[command(hide = true)]
    CheckInput {
        /// mesh, image, hdr, exr, tar, npz, spec, recon, models-info, depth-png, mask-png or bundle.
        kind: String,
        file: PathBuf,
        /// Confine the files a mesh refers to its folder, as `serve` does.
        #[arg(long)]
        confined: bool,
    },
    /// Render the built-in demo job (the built-in objects, 12 images) and its contact sheet.
    Demo {
        #[arg(long)]
        out: PathBuf,
    },
    /// Reports (visibility: back-face rule vs ray tracing).
    #[command(subcommand)]
    Report(ReportCommand),
    /// Benchmarks (see bench/run.sh, which runs the peers on the same input).
    #[command(subcommand, hide = true)]
    Bench(BenchCommand),
}

#[derive(Subcommand)]
enum ReportCommand {
    /// Accuracy of the back-face internal visibility against BVH ray tracing, per object and overall.
    Visibility {
        /// BOP models folder with obj_XXXXXX.ply (and models_info.json).
        #[arg(long)]
        models: PathBuf,
        #[arg(long, value_delimiter = ',')]
        ids: Option<Vec<u32>>,
        /// Views per object (camera centres 2 x diameter x Fibonacci directions).
        #[arg(long, default_value_t = 8)]
        views: usize,
        /// Segment end tolerance as a fraction of the diameter.
        #[arg(long, default_value_t = 1e-3)]
        eps: f64,
        #[command(flatten)]
        kp: KeypointArgs,
        /// Output folder for report.json, report.md, report.svg, report.png.
        #[arg(long)]
        out: PathBuf,
    },
    /// Chamfer error (% of the CAD diameter) of each single-view reconstruction of a set and of the
    /// combined visible parts, against the CAD model.
    Recon {
        /// Reconstruction set manifest (JSON).
        #[arg(long)]
        set: PathBuf,
        /// The CAD model in the object frame (PLY, OBJ, glTF).
        #[arg(long)]
        cad: PathBuf,
        /// Output folder for report_recon.json and report_recon.md.
        #[arg(long)]
        out: PathBuf,
        /// The object's name in the table (default: the manifest's file name without extension).
        #[arg(long)]
        name: Option<String>,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Per-instance labels on one core; writes the numpy peer's input.
    Labels {
        /// PLY of the object (default: the built-in mug).
        #[arg(long)]
        mesh: Option<PathBuf>,
        #[arg(long, default_value_t = 2000)]
        instances: usize,
        #[arg(long, default_value_t = 64)]
        distinct: usize,
        #[arg(long, default_value_t = 3)]
        repeat: usize,
        #[arg(long)]
        out: PathBuf,
    },
    /// Occlusion and closest-hit rays/s; writes the Open3D peer's input.
    Raycast {
        #[arg(long)]
        mesh: Option<PathBuf>,
        #[arg(long, default_value_t = 1_000_000)]
        rays: usize,
        #[arg(long, default_value_t = 3)]
        repeat: usize,
        /// Use the portable kernels even where the CPU has AVX2 (what a CPU without it gets).
        #[arg(long)]
        portable: bool,
        #[arg(long)]
        out: PathBuf,
    },
    /// FPS, k-NN and t_ppr times for several N.
    Prepare {
        #[arg(long)]
        mesh: Option<PathBuf>,
        #[arg(long, value_delimiter = ',', default_value = "512,1024,2048,4096")]
        n: Vec<usize>,
        #[arg(long, default_value_t = 20)]
        k: usize,
        #[arg(long, default_value_t = 0.85)]
        c: f64,
    },
}

fn print_render_summary(s: &vapo_synth::pipeline::RenderSummary, out: &std::path::Path) {
    eprintln!(
        "rendered {} images ({} scenes, {} instances, {} shards, {} complete shards skipped, {} fallbacks) in {:.1} s ({:.1} images/s rendering, peak memory {}) on {} -> {}",
        s.images,
        s.scenes,
        s.instances,
        s.shards_rendered,
        s.shards_skipped,
        s.fallbacks,
        s.seconds,
        s.images as f64 / s.render_seconds.max(1e-9),
        s.peak_rss_bytes
            .map(|b| format!("{:.0} MiB", b as f64 / (1 << 20) as f64))
            .unwrap_or_else(|| "unknown".into()),
        s.adapter,
        out.display()
    );
    if s.depth_overflow > 0 {
        eprintln!(
            "warning: {} depth values did not fit the 16-bit PNG and were written 0",
            s.depth_overflow
        );
    }
}

#[global_allocator]
static ALLOCATOR: vapo_synth::util::capped_alloc::CappedAllocator =
    vapo_synth::util::capped_alloc::CappedAllocator;

fn main() {
    // Test hook of the hostile-input suite: cap live heap bytes.
    if let Some(cap) = std::env::var("VAPO_MAX_LIVE_BYTES")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
    {
        vapo_synth::util::capped_alloc::set_cap(cap);
    }
    if let Err(e) = run() {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn parse_builtins(names: &[String]) -> Result<Vec<Builtin>> {
    if names.iter().any(|n| n == "all") {
        return Ok(Builtin::ALL.to_vec());
    }
    names
        .iter()
        .map(|n| {
            Builtin::from_name(n).with_context(|| {
                let all: Vec<&str> = Builtin::ALL.iter().map(|b| b.name()).collect();
                format!(
                    "--builtin: unknown object `{n}` (expected one of {} or all)",
                    all.join(", ")
                )
            })
        })
        .collect()
}

fn run() -> Result<()> {
    let cli = Cli::parse();
    let confine = matches!(cli.command, Command::Serve { .. });
    set_process_policy(ReadPolicy {
        limits: cli.limits.limits(),
        confine_references: confine,
    });
    match cli.command {
        Command::Prepare {
            models,
            builtin,
            ids,
            scale,
            recon,
            kp,
            out,
        } => {
            let done = match (models, builtin) {
                (Some(m), None) => prepare_models(&m, ids.as_deref(), kp.params(), scale, &out)?,
                (None, Some(b)) => prepare_builtins(&parse_builtins(&b)?, kp.params(), &out)?,
                (None, None) if !recon.is_empty() => Vec::new(),
                _ => bail!("prepare needs --models DIR, --builtin NAMES or --recon ID=SET.json"),
            };
            if !recon.is_empty() {
                kp.params().validate()?;
                std::fs::create_dir_all(&out)
                    .with_context(|| format!("creating {}", out.display()))?;
            }
            for (id, set) in &recon {
                let (card, _) =
                    vapo_synth::pipeline::recon::recon_card(&out, *id, kp.params(), set)?;
                let r = card.recon.as_ref().expect("a set's card");
                println!(
                    "obj {:>3}: reconstruction set, {} views, visible vertices {:?}, keypoints per view {:?}, \
                     diameter {:.3} mm, {} -> {}",
                    id,
                    r.views,
                    r.visible_vertices,
                    r.keypoints_per_view,
                    card.info.diameter,
                    set.display(),
                    vapo_synth::objects::ObjectCard::paths(&out, *id).0.display()
                );
            }
            for p in &done {
                println!(
                    "obj {:>3}: {} vertices, diameter {:.3} mm (mesh: {:.3}), {} -> {}",
                    p.obj_id,
                    p.vertices,
                    p.diameter,
                    p.computed_diameter,
                    p.source,
                    p.npz.display()
                );
            }
        }
        Command::ReconFixture {
            mesh,
            builtin,
            views,
            corrupt,
            wonder3d,
            seed,
            out,
        } => {
            let cad = match (mesh, builtin) {
                (Some(p), None) => vapo_synth::objects::source::load_mesh_file(&p)?,
                (None, Some(b)) => Builtin::from_name(&b)
                    .with_context(|| format!("--builtin: unknown built-in `{b}`"))?
                    .mesh(),
                _ => bail!("recon-fixture needs --mesh FILE or --builtin NAME"),
            };
            let frame = if wonder3d {
                vapo_synth::commands::recon_fixture::FixtureFrame::Wonder3d
            } else {
                vapo_synth::commands::recon_fixture::FixtureFrame::Camera
            };
            let set = vapo_synth::commands::recon_fixture::write_recon_fixture(
                &cad, &out, views, corrupt, frame, seed,
            )?;
            println!("{views} views -> {}", set.display());
        }
        Command::Label {
            dataset,
            split,
            kp,
            min_visible_fraction,
            visibility,
            external,
            depth_tolerance,
            keep_going,
            recon,
        } => {
            if !(depth_tolerance.is_finite() && depth_tolerance > 0.0) {
                bail!("--depth-tolerance must be a positive number of mm, got {depth_tolerance}");
            }
            if !(0.0..=1.0).contains(&min_visible_fraction) {
                bail!("--min-visible-fraction must be in [0, 1], got {min_visible_fraction}");
            }
            let opts = LabelOptions {
                root: dataset,
                split,
                card: kp.params(),
                labels: LabelParams {
                    min_visible_fraction,
                },
                internal: match visibility {
                    VisibilityArg::BackFace => InternalSource::BackFace,
                    VisibilityArg::Raytraced => InternalSource::Raytraced,
                },
                external: match external {
                    ExternalArg::Mask => ExternalSource::Mask,
                    ExternalArg::Depth => ExternalSource::Depth {
                        tolerance_mm: depth_tolerance,
                    },
                },
                keep_going,
                progress: true,
                recon: recon.into_iter().collect(),
            };
            let s = label_dataset(&opts)?;
            eprintln!(
                "labelled {} images, {} instances in {} scenes ({} fallbacks, {} cards prepared) in {:.2} s",
                s.images, s.instances, s.scenes, s.fallbacks, s.cards_prepared, s.seconds
            );
            if !s.errors.is_empty() {
                for e in &s.errors {
                    eprintln!("error: {e}");
                }
                bail!("{} scene(s) failed", s.errors.len());
            }
        }
        Command::Fixture {
            models,
            ids,
            split,
            scenes,
            images,
            objects,
            seed,
            out,
        } => {
            let spec = FixtureSpec {
                models,
                ids,
                split,
                scenes,
                images,
                objects,
                seed,
                camera: Camera::LINEMOD,
            };
            let n = write_fixture(&spec, &out)?;
            eprintln!("wrote {n} images to {}", out.display());
        }
        Command::RenderGt {
            dataset,
            split,
            overwrite,
            delta,
            ignore_depth,
            write_depth,
            no_labels,
            kp,
        } => {
            if !(delta.is_finite() && delta >= 0.0) {
                bail!("--delta must be a non-negative number of mm, got {delta}");
            }
            let labels = (!no_labels).then(|| LabelOptions {
                root: dataset.clone(),
                split: split.clone(),
                card: kp.params(),
                labels: LabelParams::default(),
                internal: InternalSource::BackFace,
                external: ExternalSource::Mask,
                keep_going: false,
                progress: true,
                recon: Default::default(),
            });
            let opts = RenderGtOptions {
                root: dataset,
                split,
                overwrite,
                depth_rule: if ignore_depth {
                    DepthRule::Ignore
                } else {
                    DepthRule::Bop19 { delta_mm: delta }
                },
                write_depth: write_depth.map(|d| match d {
                    DepthArg::Png => DepthOutput::Png,
                    DepthArg::Exr => DepthOutput::Exr,
                }),
                labels,
                progress: true,
            };
            let s = render_gt(&opts)?;
            if s.depth_overflow > 0 {
                eprintln!(
                    "warning: {} rendered depth values did not fit the 16-bit PNG and were written 0",
                    s.depth_overflow
                );
            }
            eprintln!(
                "rendered {} images, {} instances in {} scenes ({} with depth, bop19 rule) in {:.2} s ({:.1} frames/s) on {}",
                s.images,
                s.instances,
                s.scenes,
                s.images_with_depth,
                s.render_seconds,
                s.images as f64 / s.render_seconds.max(1e-9),
                s.adapter
            );
            if let Some(l) = s.labels {
                eprintln!(
                    "labelled {} images, {} instances ({} fallbacks, {} cards prepared) in {:.2} s",
                    l.images, l.instances, l.fallbacks, l.cards_prepared, l.seconds
                );
            }
        }
        Command::Render { job, out } => {
            let spec = JobSpec::read(&job)?;
            let base = job.parent().unwrap_or(std::path::Path::new("."));
            let s = render_job(&spec, base, &out, true)?;
            print_render_summary(&s, &out);
        }
        Command::Batch {
            job,
            out,
            shards,
            worker,
            workers,
        } => {
            let spec = JobSpec::read(&job)?;
            spec.validate()?;
            let base = job.parent().unwrap_or(std::path::Path::new("."));
            let plan = Plan::new(
                spec.counts.images,
                spec.output.chunk_size as u64,
                spec.counts.views_per_scene as u64,
            );
            let selected = match (shards, workers) {
                (Some(list), _) => Some(plan.parse_shards(&list)?),
                (None, Some(n)) => {
                    let i = match worker {
                        Some(i) => i,
                        None => {
                            worker_index_from_env(|k| std::env::var(k).ok())?.ok_or_else(|| {
                                anyhow::anyhow!(
                                    "--workers {n} needs --worker I, JOB_COMPLETION_INDEX or \
                                     SLURM_ARRAY_TASK_ID"
                                )
                            })?
                        }
                    };
                    let s = plan.worker_shards(i, n)?;
                    eprintln!("worker {i} of {n}: shards {s:?} of {}", plan.shards());
                    Some(s)
                }
                (None, None) => None,
            };
            let s = run_job(
                &spec,
                base,
                &out,
                &RunOptions {
                    shards: selected,
                    progress: true,
                    ..RunOptions::default()
                },
            )?;
            print_render_summary(&s, &out);
        }
        Command::Serve {
            data,
            addr,
            models_roots,
            tokens,
            max_body,
            max_upload,
            max_images,
            max_pixels,
            min_free_mb,
            max_concurrent_uploads,
            max_concurrent_reports,
            request_timeout_s,
            log_format,
        } => serve(ServeArgs {
            data,
            addr,
            models_roots,
            tokens_file: tokens,
            max_body,
            max_upload,
            max_images,
            max_pixels,
            min_free_mb,
            max_concurrent_uploads,
            max_concurrent_reports,
            request_timeout_s,
            log_format,
            limits: cli.limits.limits(),
        })?,
        Command::CheckInput {
            kind,
            file,
            confined,
        } => {
            let policy = ReadPolicy {
                limits: cli.limits.limits(),
                confine_references: confined,
            };
            match vapo_synth::commands::check_input::check_input(&kind, &file, &policy) {
                Ok(summary) => println!("{summary}"),
                Err(e) => {
                    eprintln!("refused: {e}");
                    std::process::exit(3);
                }
            }
        }
        Command::Demo { out } => {
            let s = run_demo(&out, true)?;
            print_render_summary(&s, &out);
            eprintln!("contact sheet: {}", out.join("contact_sheet.png").display());
        }
        Command::Preview {
            dataset,
            split,
            scene,
            image,
            colour,
            zoom,
            out,
        } => {
            let n = write_preview(&PreviewOptions {
                root: dataset,
                split,
                scene,
                image,
                colour: match colour {
                    ColourArg::Visibility => PreviewColour::Visibility,
                    ColourArg::Importance => PreviewColour::Importance,
                },
                zoom,
                out: out.clone(),
            })?;
            eprintln!("drew {n} instances -> {}", out.display());
        }
        Command::Report(ReportCommand::Visibility {
            models,
            ids,
            views,
            eps,
            kp,
            out,
        }) => {
            let t0 = std::time::Instant::now();
            let opts = VisibilityReportOptions {
                views,
                eps_fraction: eps,
            };
            let r = visibility_report(&models, ids.as_deref(), kp.params(), opts, &out)?;
            eprintln!(
                "{} objects, {} views: binary precision {:.1}%, accuracy {:.1}%, PPR@N' {:.1}% ({:.2} s) -> {}",
                r.objects.len(),
                r.overall.views,
                100.0 * r.overall.binary_precision,
                100.0 * r.overall.binary_accuracy,
                100.0 * r.overall.ppr_top_k[1].precision,
                t0.elapsed().as_secs_f64(),
                out.display()
            );
        }
        Command::Report(ReportCommand::Recon {
            set,
            cad,
            out,
            name,
        }) => {
            let t0 = std::time::Instant::now();
            let r = vapo_synth::commands::recon_report::recon_report(
                &set,
                &cad,
                name.as_deref(),
                &out,
            )?;
            let best = &r.views[r.best_view];
            eprintln!(
                "{} views: best single view {} {:.1}%, combined visible parts {:.1}% of the diameter \
                 ({:.2} s) -> {}",
                r.views.len(),
                r.best_view + 1,
                best.chamfer_percent,
                r.combined.chamfer_percent,
                t0.elapsed().as_secs_f64(),
                out.display()
            );
        }
        Command::Bench(BenchCommand::Labels {
            mesh,
            instances,
            distinct,
            repeat,
            out,
        }) => bench::bench_labels(mesh.as_deref(), instances, distinct, repeat, &out)?,
        Command::Bench(BenchCommand::Raycast {
            mesh,
            rays,
            repeat,
            portable,
            out,
        }) => bench::bench_raycast(mesh.as_deref(), rays, repeat, portable, &out)?,
        Command::Bench(BenchCommand::Prepare { mesh, n, k, c }) => {
            bench::bench_prepare(mesh.as_deref(), &n, k, c)?
        }
    }
    Ok(())
}

/// The format of `serve`'s log lines.
#[derive(clap::ValueEnum, Clone, Copy, PartialEq, Eq)]
enum LogFormat {
    Text,
    Json,
}

/// The flags of `serve`.
struct ServeArgs {
    data: PathBuf,
    addr: std::net::SocketAddr,
    models_roots: Vec<PathBuf>,
    tokens_file: Option<PathBuf>,
    max_body: usize,
    max_upload: usize,
    max_images: u64,
    max_pixels: u64,
    min_free_mb: u64,
    max_concurrent_uploads: usize,
    max_concurrent_reports: usize,
    request_timeout_s: u64,
    log_format: LogFormat,
    limits: ReadLimits,
}

/// `serve`: tokens, loopback rule, the data-folder lock, the worker thread, then the HTTP server until
/// SIGINT or SIGTERM (stop accepting, stop the running job at its next image and requeue it, exit 0).
fn serve(a: ServeArgs) -> anyhow::Result<()> {
    let logs = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(false);
    match a.log_format {
        LogFormat::Text => logs.init(),
        LogFormat::Json => logs.json().flatten_event(true).init(),
    }
    use vapo_synth::server::listen::{serve_until, ListenTimeouts};
    use vapo_synth::server::{router, AppState, HttpMetrics};
    use vapo_synth::service::{Service, ServiceConfig};
    let mut tokens: Vec<String> = Vec::new();
    if let Some(f) = &a.tokens_file {
        let text = vapo_synth::util::bounded_file::read_regular_text(f)
            .map_err(|e| anyhow::anyhow!("--tokens {}: {e}", f.display()))?;
        tokens.extend(
            text.lines()
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .map(String::from),
        );
        if tokens.is_empty() {
            anyhow::bail!("--tokens {}: no tokens in the file", f.display());
        }
    }
    if let Ok(v) = std::env::var("VAPO_TOKENS") {
        tokens.extend(
            v.split(',')
                .map(str::trim)
                .filter(|t| !t.is_empty())
                .map(String::from),
        );
    }
    let addr = a.addr;
    if tokens.is_empty() && !addr.ip().is_loopback() {
        anyhow::bail!(
            "refusing to serve {addr} without authentication: give --tokens FILE or VAPO_TOKENS, or bind \
             a loopback address (127.0.0.1)"
        );
    }
    let service = Service::open(ServiceConfig {
        data: a.data,
        model_roots: a.models_roots,
        max_images: a.max_images,
        max_pixels: a.max_pixels,
        limits: a.limits,
        min_free_bytes: a.min_free_mb << 20,
        max_concurrent_uploads: a.max_concurrent_uploads,
        max_concurrent_reports: a.max_concurrent_reports,
    })?;
    let worker = service.clone();
    let worker_thread = std::thread::Builder::new()
        .name("vapo-worker".into())
        .spawn(move || worker.run_worker())?;
    let document =
        vapo_synth::server::openapi::document(&vapo_synth::server::openapi::DocumentLimits {
            max_images: a.max_images,
            max_pixels: a.max_pixels,
            max_body: a.max_body,
            max_upload: a.max_upload,
        });
    let state = AppState {
        service: service.clone(),
        tokens: std::sync::Arc::new(tokens),
        metrics: std::sync::Arc::new(HttpMetrics::default()),
        openapi: document.to_string().into(),
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let t = std::time::Duration::from_secs(a.request_timeout_s.max(1));
    let timeouts = ListenTimeouts {
        headers: t,
        body: t,
        drain: std::time::Duration::from_secs(10),
    };
    let (max_body, max_upload) = (a.max_body, a.max_upload);
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .map_err(|e| anyhow::anyhow!("binding {addr}: {e}"))?;
        eprintln!("listening on http://{}", listener.local_addr()?);
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
        let shutdown = async move {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
            }
            tracing::info!("shutting down: the running job stops at its next image");
        };
        serve_until(
            listener,
            router(state, max_body, max_upload),
            timeouts,
            shutdown,
        )
        .await?;
        anyhow::Ok(())
    })?;
    service.shutdown();
    let _ = worker_thread.join();
    Ok(())
}

/// `--recon ID=SET.json`.
fn parse_recon_arg(s: &str) -> std::result::Result<(u32, PathBuf), String> {
    let (id, path) = s
        .split_once('=')
        .ok_or_else(|| format!("expected ID=SET.json, got `{s}`"))?;
    let id: u32 = id
        .trim()
        .parse()
        .map_err(|_| format!("`{id}` is not an object id (expected ID=SET.json)"))?;
    if id == 0 || path.is_empty() {
        return Err(format!("expected ID=SET.json with ID >= 1, got `{s}`"));
    }
    Ok((id, PathBuf::from(path)))
}
