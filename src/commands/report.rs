//! `report visibility` (the back-face rule against BVH ray tracing) and `report recon` (Chamfer error of
//! a reconstruction set against its CAD model).

use crate::commands::args::KeypointArgs;
use crate::commands::error::Result;
use crate::commands::recon_report::recon_report;
use crate::pipeline::visibility_report::visibility_report;
use crate::report::visibility::VisibilityReportOptions;
use std::path::PathBuf;

/// The reports.
#[derive(clap::Subcommand, Debug)]
pub enum ReportCommand {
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

/// Writes the report and prints its headline numbers.
pub fn run(command: ReportCommand) -> Result<()> {
    let t0 = std::time::Instant::now();
    match command {
        ReportCommand::Visibility {
            models,
            ids,
            views,
            eps,
            kp,
            out,
        } => {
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
        ReportCommand::Recon {
            set,
            cad,
            out,
            name,
        } => {
            let r = recon_report(&set, &cad, name.as_deref(), &out)?;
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
    }
    Ok(())
}
