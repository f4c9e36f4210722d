//! `export-scene`: image N of a job as the path tracer sees it, written as glTF 2.0 with its lights,
//! environment and intrinsics in documented extras ([`crate::render::scene_export`]), for Blender (the
//! Cycles peer, `bench/peers/cycles_render.py`) or any renderer. The scene is sampled exactly as
//! `render` samples it (the same seed, scene index and view); the job's `render` settings are recorded,
//! the path-traced mode's scene is exported whatever `render.appearance` says.

use super::{Inputs, PipelineError, Result, SceneDraws, ValidSpec};
use crate::pipeline::path_render::PathRender;
use crate::pipeline::spec::render::{RenderSpec, ToneCurve};
use crate::render::gpu::GpuRenderer;
use crate::render::scene_export::{export_gltf, ExportRender};
use std::path::Path;

/// What an export wrote.
#[derive(Debug, Clone)]
pub struct ExportSummary {
    pub scene: u64,
    pub view: u64,
    pub files: Vec<String>,
}

/// Exports image `image` of `job` into the new folder `out` (written under a temporary name, renamed
/// when complete; an existing `out` is refused).
pub fn export_scene(job: &ValidSpec, base: &Path, image: u64, out: &Path) -> Result<ExportSummary> {
    let images = job.spec().counts.images;
    if image >= images {
        return Err(PipelineError::input(
            "--image",
            format!("{image} is outside the job's images 0..{images}"),
        ));
    }
    if out.exists() {
        return Err(PipelineError::OutputFolder {
            path: out.to_path_buf(),
            reason: "exists",
        });
    }
    let inputs = Inputs::load(job, base, None)?;
    let render = job.spec().render.clone().unwrap_or_default();
    let path = super::path_render::for_spec_with(
        job.spec(),
        RenderSpec {
            appearance: crate::pipeline::spec::render::Appearance::Path,
            ..render.clone()
        },
    );
    let mut gpu = inputs.gpu_scene(GpuRenderer::new()?, Some(path))?;
    let views = job.plan().views_per_scene;
    let (scene, view) = (image / views, image % views);
    let s = inputs.scene_sampler(job).sample(scene);
    let draws = SceneDraws::new(&s, &inputs.targets);
    gpu.begin(&s, &draws)?;
    let w2c = s.scene.views[view as usize];
    let lists = draws.for_view(&w2c, &s, &inputs.targets, &inputs.distractors);
    let settings = ExportRender {
        image,
        samples: render.samples,
        max_bounces: render.max_bounces,
        tone_curve: match render.tone_curve {
            ToneCurve::Aces => "aces".into(),
            ToneCurve::Standard => "standard".into(),
        },
    };
    let path: &PathRender = gpu.path().expect("the export's scene is path traced");
    let files = path.with_scene(&lists.appearance, |scene| {
        export_gltf(scene, job.camera(), &w2c, &settings)
    })?;
    write_folder(out, &files)?;
    Ok(ExportSummary {
        scene,
        view,
        files: files.into_iter().map(|(name, _)| name).collect(),
    })
}

/// Writes `files` into a temporary folder beside `out` (`.NAME.tmp-PID`), then renames it to `out`.
fn write_folder(out: &Path, files: &[(String, Vec<u8>)]) -> Result<()> {
    let name = out
        .file_name()
        .map_or("export".into(), |n| n.to_string_lossy().into_owned());
    let tmp = out.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let written = (|| {
        for (rel, bytes) in files {
            let p = tmp.join(rel);
            if let Some(dir) = p.parent() {
                std::fs::create_dir_all(dir).map_err(|e| PipelineError::io("creating", dir, e))?;
            }
            std::fs::write(&p, bytes).map_err(|e| PipelineError::io("writing", &p, e))?;
        }
        std::fs::rename(&tmp, out).map_err(|e| PipelineError::io("renaming the export to", out, e))
    })();
    if written.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    written
}
