//! `label`: adds keypoint labels to an existing BOP dataset without touching its files. The command
//! parses its flags and prints the summary; the workflow is [`crate::pipeline::existing_dataset::label`].

use crate::labels::LabelParams;
use crate::pipeline::existing_dataset::label::{
    label_dataset, ExternalSource, InternalSource, LabelOptions,
};
use std::path::PathBuf;

/// Internal visibility on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum VisibilityArg {
    BackFace,
    Raytraced,
}

/// External visibility on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum ExternalArg {
    Mask,
    Depth,
}

/// The arguments of `label`.
#[derive(clap::Args, Debug)]
pub struct LabelArgs {
    /// Dataset root (with models/ and the split folder).
    #[arg(long)]
    dataset: PathBuf,
    /// Split folder, e.g. train_pbr, test.
    #[arg(long)]
    split: String,
    #[command(flatten)]
    kp: crate::commands::args::KeypointArgs,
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
    #[arg(long, value_parser = crate::commands::args::parse_recon_arg)]
    recon: Vec<(u32, PathBuf)>,
}

/// Runs `label` and prints its summary; failed scenes are listed and make it fail.
pub fn run(a: LabelArgs) -> crate::commands::error::Result<()> {
    use crate::commands::error::CommandError;
    if !(a.depth_tolerance.is_finite() && a.depth_tolerance > 0.0) {
        return Err(CommandError::argument(
            "--depth-tolerance",
            format!("must be a positive number of mm, got {}", a.depth_tolerance),
        ));
    }
    if !(0.0..=1.0).contains(&a.min_visible_fraction) {
        return Err(CommandError::argument(
            "--min-visible-fraction",
            format!("must be in [0, 1], got {}", a.min_visible_fraction),
        ));
    }
    let opts = LabelOptions {
        root: a.dataset,
        split: a.split,
        card: a.kp.params(),
        labels: LabelParams {
            min_visible_fraction: a.min_visible_fraction,
        },
        internal: match a.visibility {
            VisibilityArg::BackFace => InternalSource::BackFace,
            VisibilityArg::Raytraced => InternalSource::Raytraced,
        },
        external: match a.external {
            ExternalArg::Mask => ExternalSource::Mask,
            ExternalArg::Depth => ExternalSource::Depth {
                tolerance_mm: a.depth_tolerance,
            },
        },
        keep_going: a.keep_going,
        progress: true,
        recon: a.recon.into_iter().collect(),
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
        return Err(CommandError::ScenesFailed(s.errors.len()));
    }
    Ok(())
}
