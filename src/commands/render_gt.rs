//! `render-gt`: renders the ground truth of an existing BOP dataset (masks, `scene_gt_info.json`, keypoint
//! labels). The command parses its flags and prints the summary; the workflow is
//! [`crate::pipeline::existing_dataset::render_gt`].

use crate::pipeline::existing_dataset::label::{ExternalSource, InternalSource, LabelOptions};
use crate::pipeline::existing_dataset::render_gt::{
    render_gt, DepthOutput, DepthRule, RenderGtOptions,
};
use std::path::PathBuf;

/// `--write-depth` on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum DepthArg {
    Png,
    Exr,
}

/// The arguments of `render-gt`.
#[derive(clap::Args, Debug)]
pub struct RenderGtArgs {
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
    #[arg(long, default_value_t = crate::dataset::visib_bop19::DEFAULT_DELTA_MM)]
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
    kp: crate::commands::args::KeypointArgs,
}

/// Runs `render-gt` and prints its summary.
pub fn run(a: RenderGtArgs) -> crate::commands::error::Result<()> {
    if !(a.delta.is_finite() && a.delta >= 0.0) {
        return Err(crate::commands::error::CommandError::argument(
            "--delta",
            format!("must be a non-negative number of mm, got {}", a.delta),
        ));
    }
    let labels = (!a.no_labels).then(|| LabelOptions {
        root: a.dataset.clone(),
        split: a.split.clone(),
        card: a.kp.params(),
        labels: crate::labels::LabelParams::default(),
        internal: InternalSource::BackFace,
        external: ExternalSource::Mask,
        keep_going: false,
        progress: true,
        recon: Default::default(),
    });
    let opts = RenderGtOptions {
        root: a.dataset,
        split: a.split,
        overwrite: a.overwrite,
        depth_rule: if a.ignore_depth {
            DepthRule::Ignore
        } else {
            DepthRule::Bop19 { delta_mm: a.delta }
        },
        write_depth: a.write_depth.map(|d| match d {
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
    Ok(())
}
