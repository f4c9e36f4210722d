//! `assets fetch`: CC0 HDRIs from Poly Haven and CC0 material sets from ambientCG, for machines with
//! internet, into the folders the renderer reads (`DIR/hdri`, `DIR/materials`). See
//! [`crate::assets::fetch`].

use crate::assets::fetch::{
    ambientcg, fetch, polyhaven, FetchError, FetchOptions, FetchSummary, Note, Resolution,
};
use crate::commands::error::Result;
use std::path::PathBuf;

/// The `assets` commands.
#[derive(clap::Subcommand, Debug)]
pub enum AssetsCommand {
    /// Download CC0 HDRIs (Poly Haven) into DIR/hdri and CC0 material sets (ambientCG) into
    /// DIR/materials, verified, with sha256 in DIR/manifest.json; rerunning resumes and skips what is
    /// complete.
    ///
    /// The selection is deterministic: the first N HDRIs by id that offer the resolution (EXR, else
    /// HDR), and the first N materials in ambientCG's alphabetical order that offer a <RES>-JPG zip.
    Fetch(FetchArgs),
}

/// The arguments of `assets fetch`.
#[derive(clap::Args, Debug)]
pub struct FetchArgs {
    /// HDRIs to fetch from Poly Haven.
    #[arg(long = "hdri", value_name = "N", default_value_t = 0)]
    hdri: usize,
    /// Material sets to fetch from ambientCG.
    #[arg(long, value_name = "N", default_value_t = 0)]
    materials: usize,
    /// Resolution: 1k, 2k, 4k, ... (Poly Haven's `1k`, ambientCG's `1K-JPG`).
    #[arg(long, default_value = "1k")]
    resolution: Resolution,
    /// Output folder (DIR/hdri, DIR/materials, DIR/manifest.json, DIR/SHA256SUMS).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Poly Haven's API base (or VAPO_POLYHAVEN_API); for tests.
    #[arg(long, value_name = "URL", hide = true)]
    polyhaven_api: Option<String>,
    /// ambientCG's API v2 base (or VAPO_AMBIENTCG_API); for tests.
    #[arg(long, value_name = "URL", hide = true)]
    ambientcg_api: Option<String>,
}

/// Runs an `assets` command.
pub fn run(c: AssetsCommand) -> Result<()> {
    match c {
        AssetsCommand::Fetch(a) => run_fetch(a),
    }
}

fn run_fetch(a: FetchArgs) -> Result<()> {
    let base = |flag: Option<String>, var: &str, default: &str| {
        flag.or_else(|| std::env::var(var).ok().filter(|v| !v.is_empty()))
            .unwrap_or_else(|| default.to_string())
    };
    let options = FetchOptions {
        out: a.out,
        hdris: a.hdri,
        materials: a.materials,
        resolution: a.resolution,
        polyhaven_api: base(
            a.polyhaven_api,
            "VAPO_POLYHAVEN_API",
            polyhaven::DEFAULT_API,
        ),
        ambientcg_api: base(
            a.ambientcg_api,
            "VAPO_AMBIENTCG_API",
            ambientcg::DEFAULT_API,
        ),
    };
    let summary = fetch(&options, &mut |n| match n {
        Note::Info(m) => println!("{m}"),
        Note::Warning(m) => eprintln!("warning: {m}"),
        Note::Failed(m) => eprintln!("error: {m}"),
    })?;
    println!("{}", summary_line(&summary, &options));
    if summary.failed > 0 {
        return Err(FetchError::Incomplete {
            failed: summary.failed,
            total: summary.hdris + summary.materials + summary.failed,
        }
        .into());
    }
    Ok(())
}

/// The last line: what is in DIR, and what this run downloaded (or that it downloaded nothing).
fn summary_line(s: &FetchSummary, o: &FetchOptions) -> String {
    let what = format!(
        "{} HDRI(s) and {} material set(s) in {}",
        s.hdris,
        s.materials,
        o.out.display()
    );
    if s.downloaded == 0 && s.failed == 0 {
        format!("assets fetch: {what}, all complete and verified; nothing to download")
    } else {
        format!(
            "assets fetch: {what}: {} downloaded ({} bytes), {} already complete, {} failed",
            s.downloaded, s.bytes, s.complete, s.failed
        )
    }
}
