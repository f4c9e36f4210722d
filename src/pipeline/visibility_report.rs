//! `report visibility`: loads the models, builds cards and BVHs in memory, evaluates the back-face rule
//! against ray tracing and writes `report.json`, `report.md`, `report.svg` and `report.png`.

use crate::objects::card::{CardParams, CardSource, ObjectCard};
use crate::objects::model_info::{read_models_info, ModelInfo};
use crate::objects::prepare::list_models;
use crate::objects::source::{load_mesh_file, sha256_hex};
use crate::pipeline::error::{PipelineError, Result};
use crate::raytrace::MeshBvh;
use crate::report::visibility::{
    assemble, object_stats, VisibilityReport, VisibilityReportOptions,
};
use crate::util::atomic::write_atomic;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

/// Runs the report for the models of a BOP folder (all, or `ids`) and writes it into `out`.
pub fn visibility_report(
    models: &Path,
    ids: Option<&[u32]>,
    params: CardParams,
    opts: VisibilityReportOptions,
    out: &Path,
) -> Result<VisibilityReport> {
    if opts.views == 0 || opts.views > 100_000 {
        return Err(PipelineError::ReportOption {
            option: "--views",
            message: format!("must be in 1..=100000, got {}", opts.views),
        });
    }
    if !(opts.eps_fraction > 0.0 && opts.eps_fraction < 0.1) {
        return Err(PipelineError::ReportOption {
            option: "--eps",
            message: format!(
                "must be in (0, 0.1) (a fraction of the diameter), got {}",
                opts.eps_fraction
            ),
        });
    }
    // The card bounds before any file is read (one set: N in [8, 4096]).
    params.validate()?;
    let files = list_models(models)?;
    let info_path = models.join("models_info.json");
    let infos: BTreeMap<u32, ModelInfo> = if info_path.exists() {
        read_models_info(&info_path)?
    } else {
        BTreeMap::new()
    };
    let wanted: Vec<u32> = ids
        .map(|i| i.to_vec())
        .unwrap_or_else(|| files.keys().copied().collect());
    if wanted.is_empty() {
        return Err(PipelineError::input(
            models.display().to_string(),
            "no obj_XXXXXX.ply files",
        ));
    }
    let stats = wanted
        .par_iter()
        .map(|id| {
            let path = files.get(id).ok_or_else(|| {
                PipelineError::input(
                    models.display().to_string(),
                    format!("has no obj_{id:06}.ply"),
                )
            })?;
            let mesh = load_mesh_file(path)?;
            let info = infos
                .get(id)
                .cloned()
                .unwrap_or_else(|| ModelInfo::compute(&mesh.positions));
            let bytes = crate::util::bounded_file::read_regular(path)
                .map_err(|e| PipelineError::io("reading", path, e))?;
            let source = CardSource {
                file: path.display().to_string(),
                sha256: sha256_hex(&bytes),
            };
            let card = ObjectCard::build(*id, &mesh, &info, params, source, path)?;
            let bvh = MeshBvh::new(&mesh.positions, &mesh.triangles);
            Ok(object_stats(&card, &bvh, &opts))
        })
        .collect::<Result<Vec<_>>>()?;
    let report = assemble(stats, opts);
    std::fs::create_dir_all(out).map_err(|e| PipelineError::io("creating", out, e))?;
    let chart = report.chart();
    let json = serde_json::to_string_pretty(&report).expect("plain data") + "\n";
    for (name, bytes) in [
        ("report.json", json.into_bytes()),
        ("report.md", report.to_markdown().into_bytes()),
        ("report.svg", chart.to_svg().into_bytes()),
        ("report.png", chart.to_png()),
    ] {
        let p = out.join(name);
        write_atomic(&p, &bytes).map_err(|e| PipelineError::io("writing", p, e))?;
    }
    Ok(report)
}
