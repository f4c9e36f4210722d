//! `export-scene`: one image's sampled scene as glTF 2.0 with its lights in documented extras
//! ([`crate::pipeline::export_scene`]), to render exactly that scene in Blender or elsewhere.

use crate::commands::error::Result;
use crate::pipeline::export_scene::export_scene;
use crate::pipeline::ValidSpec;
use std::path::PathBuf;

/// The arguments of `export-scene`.
#[derive(clap::Args, Debug)]
pub struct ExportSceneArgs {
    /// The job spec.
    job: PathBuf,
    /// The job's image (0-based): view `N % views_per_scene` of scene `N / views_per_scene`.
    #[arg(long)]
    image: u64,
    /// A new folder: scene.gltf, scene.bin, textures/, environment.hdr.
    #[arg(long)]
    out: PathBuf,
}

/// Runs `export-scene`.
pub fn run(a: ExportSceneArgs) -> Result<()> {
    let job = ValidSpec::read(&a.job)?;
    let base = a.job.parent().unwrap_or(std::path::Path::new("."));
    let s = export_scene(&job, base, a.image, &a.out)?;
    eprintln!(
        "exported image {} (scene {}, view {}): {} files -> {}",
        a.image,
        s.scene,
        s.view,
        s.files.len(),
        a.out.display()
    );
    Ok(())
}
