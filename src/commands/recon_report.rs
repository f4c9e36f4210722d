//! `report recon --set SET.json --cad MODEL.ply --out DIR`: the Chamfer error of each single-view
//! reconstruction (its whole mesh) and of the combined visible parts against a CAD model (DESIGN
//! section 11), written as `report_recon.json` and `report_recon.md`.

use crate::geometry::chamfer::chamfer_distance;
use crate::objects::mesh::Mesh;
use crate::objects::model_info::exact_diameter;
use crate::objects::recon_set::load_recon_set;
use crate::objects::source::load_mesh_file;
use crate::objects::surface_samples::{area_uniform_samples, CHAMFER_SAMPLES};
use crate::pipeline::recon::ReconObject;
use crate::report::recon::{ChamferEntry, ReconReport};
use crate::util::atomic::write_atomic;
use rayon::prelude::*;
use std::path::Path;

/// A failure of `report recon`, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum ReconReportError {
    /// A mesh (CAD or reconstruction) with no surface to sample: `file: what has no area`.
    #[error("{file}: {what} has no area")]
    NoArea { file: String, what: String },
    #[error(transparent)]
    Object(#[from] crate::objects::ObjectError),
    #[error("{}: {error}", path.display())]
    Io {
        path: std::path::PathBuf,
        error: std::io::Error,
    },
}

/// The seed of the surface samples (fixed: the report is reproducible).
pub const SAMPLE_SEED: u64 = 0x7ec0;

/// Computes the report of `recon` against the CAD mesh `cad`.
pub fn chamfer_report(
    recon: &ReconObject,
    cad: &Mesh,
    object: &str,
    set_label: &str,
    cad_label: &str,
) -> Result<ReconReport, ReconReportError> {
    let diameter = exact_diameter(&cad.positions);
    let cad_samples = area_uniform_samples(cad, CHAMFER_SAMPLES, SAMPLE_SEED);
    if cad_samples.is_empty() || diameter.is_nan() || diameter <= 0.0 {
        return Err(ReconReportError::NoArea {
            file: cad_label.to_string(),
            what: "the CAD mesh".into(),
        });
    }
    let entry = |name: String, mesh: &Mesh, file: String, seed: u64| {
        let s = area_uniform_samples(mesh, CHAMFER_SAMPLES, seed);
        if s.is_empty() {
            return Err(ReconReportError::NoArea { file, what: name });
        }
        let c = chamfer_distance(&s, &cad_samples);
        Ok(ChamferEntry {
            name,
            mesh: file,
            chamfer_percent: 100.0 * c.symmetric / diameter,
            chamfer_mm: c.symmetric,
            recon_to_cad_mm: c.a_to_b,
            cad_to_recon_mm: c.b_to_a,
            area_mm2: mesh.area(),
        })
    };
    // Every distance on its own thread (each is computed sequentially, so the values do not depend on
    // the number of threads): the views, the combination, and the CAD against itself.
    let m = recon.set.views.len();
    let mut entries = (0..m + 1)
        .into_par_iter()
        .map(|i| match recon.set.views.get(i) {
            Some(v) => entry(
                format!("view {}", i + 1),
                &v.mesh,
                v.file.display().to_string(),
                SAMPLE_SEED + 1 + i as u64,
            ),
            None => entry(
                "combined".into(),
                &recon.combined,
                "visible parts of all views".into(),
                SAMPLE_SEED + 1000,
            ),
        })
        .collect::<Result<Vec<_>, _>>()?;
    let again = area_uniform_samples(cad, CHAMFER_SAMPLES, SAMPLE_SEED + 2000);
    let floor = 100.0 * chamfer_distance(&again, &cad_samples).symmetric / diameter;
    let combined = entries.pop().expect("m + 1 entries");
    let views = entries;
    let best_view = (0..views.len())
        .min_by(|&a, &b| {
            views[a]
                .chamfer_percent
                .total_cmp(&views[b].chamfer_percent)
        })
        .unwrap_or(0);
    Ok(ReconReport {
        object: object.to_string(),
        set: set_label.to_string(),
        cad: cad_label.to_string(),
        cad_diameter: diameter,
        samples: CHAMFER_SAMPLES,
        sampling_floor_percent: floor,
        seed: SAMPLE_SEED,
        views,
        combined,
        best_view,
    })
}

/// Runs `report recon` and writes its files into `out`; `name` labels the table's row (default: the
/// manifest's file stem).
pub fn recon_report(
    set: &Path,
    cad: &Path,
    name: Option<&str>,
    out: &Path,
) -> Result<ReconReport, ReconReportError> {
    let recon = ReconObject::new(load_recon_set(set)?)?;
    let cad_mesh = load_mesh_file(cad)?;
    let object = name.map(str::to_string).unwrap_or_else(|| {
        set.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "object".into())
    });
    let report = chamfer_report(
        &recon,
        &cad_mesh,
        &object,
        &set.display().to_string(),
        &cad.display().to_string(),
    )?;
    let io = |p: &Path, error| ReconReportError::Io {
        path: p.to_path_buf(),
        error,
    };
    std::fs::create_dir_all(out).map_err(|x| io(out, x))?;
    let json = out.join("report_recon.json");
    let text = serde_json::to_string_pretty(&report).expect("plain data") + "\n";
    write_atomic(&json, text.as_bytes()).map_err(|x| io(&json, x))?;
    let md = out.join("report_recon.md");
    write_atomic(&md, report.to_markdown().as_bytes()).map_err(|x| io(&md, x))?;
    Ok(report)
}
