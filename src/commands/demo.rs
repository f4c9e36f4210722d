//! `demo --out DIR`: the built-in job (`examples/demo.json`: the six built-in objects on a textured plane,
//! 12 images) rendered into `DIR`, its spec written next to it as `demo_job.json`, and
//! `contact_sheet.png`: every image with its keypoints coloured by visibility and importance. Running it
//! again into the same folder replaces the earlier demo output.

use crate::commands::error::{write_file, CommandError, IoContext, Result};
use crate::commands::output::Output;
use crate::dataset::store_output::StoreOutput;
use crate::pipeline::spec::JobSpec;
use crate::pipeline::{run_valid_job, RenderSummary, RunOptions, ValidSpec, SPLIT};
use crate::report::canvas::RgbCanvas;
use crate::report::contact_sheet::{contact_sheet, Tile};
use crate::util::atomic::remove_path;
use crate::util::image_file::read_rgba;
use crate::util::npz::{read_npz, NpyError};
use std::path::Path;

/// The demo's job spec.
pub const DEMO_SPEC: &str = include_str!("../../examples/demo.json");

/// Runs the demo into `output`: a folder, or a store (then the contact sheet is drawn from the images
/// read back from it, and uploaded with `demo_job.json`).
pub fn run_demo(output: &Output, progress: bool) -> Result<RenderSummary> {
    let out = output.folder();
    // The one checked entry point: validated, the camera resolved once.
    let job = JobSpec::parse(DEMO_SPEC.as_bytes())
        .and_then(|spec| ValidSpec::new(spec, out))
        .map_err(|e| CommandError::invalid(format!("the built-in demo spec: {e}")))?;
    std::fs::create_dir_all(out).at("creating", out)?;
    // Rerunning the demo into its own earlier output replaces it (only when that output is a demo's).
    let previous = out.join("demo_job.json");
    if previous.exists() && std::fs::read(&previous).ok().as_deref() == Some(DEMO_SPEC.as_bytes()) {
        for sub in [
            SPLIT,
            "models_kp",
            "models",
            "manifests",
            "tars",
            "job.json",
        ] {
            let p = out.join(sub);
            remove_path(&p).at("removing", &p)?;
        }
    }
    write_file(&out.join("demo_job.json"), DEMO_SPEC.as_bytes())?;
    let opts = RunOptions {
        progress,
        store: output.store(),
        ..RunOptions::default()
    };
    let images = job.spec().counts.images;
    let summary = run_valid_job(&job, out, out, &opts)?;
    if let Some(store) = output.store() {
        read_back_first_chunk(store, out, images)?;
    }
    let sheet = sheet_of(out, images)?;
    let png = sheet.to_png();
    write_file(&out.join("contact_sheet.png"), &png)?;
    if let Some(store) = output.store() {
        for (name, bytes) in [
            ("demo_job.json", DEMO_SPEC.as_bytes()),
            ("contact_sheet.png", &png),
        ] {
            let sha = crate::objects::source::sha256_hex(bytes);
            store
                .put(name, bytes.to_vec(), &sha)
                .map_err(|e| CommandError::invalid(e.to_string()))?;
        }
    }
    Ok(summary)
}

/// Downloads the RGB and kp files of the first chunk's first 12 images from the store into `dir`,
/// where [`sheet_of`] reads them.
fn read_back_first_chunk(store: &StoreOutput, dir: &Path, images: u64) -> Result<()> {
    let chunk = format!("{SPLIT}/000000");
    let get = |rel: &str| {
        store
            .get(rel, 256 << 20)
            .map_err(|e| CommandError::invalid(e.to_string()))
    };
    for im in 0..images.min(12) as u32 {
        // The kp file, then the colour image under the first extension the store has.
        let wanted = [
            vec![format!("{chunk}/kp/{im:06}.npz")],
            ["jpg", "png"]
                .iter()
                .map(|ext| format!("{chunk}/rgb/{im:06}.{ext}"))
                .collect(),
        ];
        for candidates in wanted {
            let mut found = None;
            for rel in &candidates {
                if let Some(bytes) = get(rel)? {
                    found = Some((rel, bytes));
                    break;
                }
            }
            let (rel, bytes) = found.ok_or_else(|| {
                CommandError::invalid(format!("{}: missing", store.shown(&candidates[0])))
            })?;
            write_file(&dir.join(rel), &bytes)?;
        }
    }
    Ok(())
}

/// The contact sheet of the first chunk's images (up to 12).
pub fn sheet_of(out: &Path, images: u64) -> Result<RgbCanvas> {
    let chunk = out.join(SPLIT).join("000000");
    let mut tiles = Vec::new();
    for im in 0..images.min(12) as u32 {
        let rgb_path = ["jpg", "png"]
            .iter()
            .map(|e| chunk.join("rgb").join(format!("{im:06}.{e}")))
            .find(|p| p.exists())
            .ok_or_else(|| {
                CommandError::invalid(format!("{}: no rgb image {im}", chunk.display()))
            })?;
        let img = read_rgba(&rgb_path).map_err(CommandError::invalid)?;
        let kp_path = chunk.join("kp").join(format!("{im:06}.npz"));
        let kp = read_npz(&std::fs::read(&kp_path).at("reading", &kp_path)?)
            .map_err(|e| CommandError::invalid(format!("{}: {e}", kp_path.display())))?;
        let arr = |k: &str| {
            kp.get(k)
                .ok_or_else(|| CommandError::invalid(format!("{}: no `{k}`", kp_path.display())))
        };
        let bad = |e: NpyError| CommandError::invalid(format!("{}: {e}", kp_path.display()));
        let uv = arr("uv")?.to_f32().map_err(bad)?;
        let v_ex = arr("v_ex")?.to_u8().map_err(bad)?;
        let v_in = arr("v_in")?.to_u8().map_err(bad)?;
        let imp = arr("importance")?.to_f32().map_err(bad)?;
        let n = *arr("v_ex")?.shape.get(1).unwrap_or(&0);
        let mut keypoints = Vec::with_capacity(v_ex.len());
        for (inst, chunk_imp) in imp.chunks(n.max(1)).enumerate() {
            let max_imp = chunk_imp.iter().copied().fold(0f32, f32::max);
            for i in 0..n {
                let p = inst * n + i;
                keypoints.push((uv[2 * p], uv[2 * p + 1], v_ex[p], v_in[p], imp[p], max_imp));
            }
        }
        tiles.push(Tile {
            image: RgbCanvas::from_rgba(&img),
            keypoints,
        });
    }
    Ok(contact_sheet(&tiles, 4, 2))
}

/// The arguments of `demo`.
#[derive(clap::Args, Debug)]
pub struct DemoArgs {
    /// Output folder, or an object-store URL (s3://bucket/prefix).
    #[arg(long)]
    out: String,
    /// With a store URL: where the shard is staged before it is uploaded.
    #[arg(long)]
    scratch: Option<std::path::PathBuf>,
}

/// Runs `demo` and prints where its contact sheet is.
pub fn run(a: DemoArgs) -> Result<()> {
    let output = Output::open(&a.out, a.scratch.as_deref())?;
    let s = run_demo(&output, true)?;
    crate::commands::render::print_summary(&s, &output.shown());
    match output.store() {
        Some(store) => eprintln!("contact sheet: {}", store.shown("contact_sheet.png")),
        None => eprintln!(
            "contact sheet: {}",
            output.folder().join("contact_sheet.png").display()
        ),
    }
    Ok(())
}
