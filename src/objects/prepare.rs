//! `prepare`: object cards for a BOP models folder or for built-in objects.

use super::builtin::Builtin;
use super::card::{CardParams, CardSource, ObjectCard};
use super::error::{ObjectError, Result};
use super::model_info::{exact_diameter, read_models_info, ModelInfo};
use super::source::MeshSource;
use crate::util::atomic::write_atomic;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What was prepared for one object.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub obj_id: u32,
    pub source: String,
    pub vertices: usize,
    pub diameter: f64,
    pub computed_diameter: f64,
    pub info_from_file: bool,
    pub npz: PathBuf,
}

/// The mesh files of a BOP models folder (`obj_{id:06}.ply`), by id.
pub fn list_models(models: &Path) -> Result<BTreeMap<u32, PathBuf>> {
    let rd = std::fs::read_dir(models).map_err(|e| ObjectError::io(models, e))?;
    let mut out = BTreeMap::new();
    for entry in rd {
        let entry = entry.map_err(|e| ObjectError::io(models, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if let Some(id) = name
            .strip_prefix("obj_")
            .and_then(|r| r.strip_suffix(".ply"))
            .and_then(|d| d.parse::<u32>().ok())
        {
            out.insert(id, entry.path());
        }
    }
    Ok(out)
}

/// Builds and writes (atomically) the card of one object; `info` overrides computed model info.
pub fn prepare_one(
    obj_id: u32,
    source: &MeshSource,
    info: Option<&ModelInfo>,
    params: CardParams,
    out: &Path,
) -> Result<(ObjectCard, Prepared)> {
    prepare_one_as(obj_id, source, None, info, params, out)
}

/// [`prepare_one`], recording `file_label` (e.g. a path relative to the dataset root, so that cards do
/// not depend on where the dataset lies) as the card's source file instead of the path it was read from.
pub fn prepare_one_as(
    obj_id: u32,
    source: &MeshSource,
    file_label: Option<&str>,
    info: Option<&ModelInfo>,
    params: CardParams,
    out: &Path,
) -> Result<(ObjectCard, Prepared)> {
    let mut loaded = source.load()?;
    if let Some(l) = file_label {
        loaded.label = l.to_string();
    }
    let mesh_path = source.path();
    let computed_diameter = exact_diameter(&loaded.mesh.positions);
    let info_from_file = info.is_some();
    let info = info
        .cloned()
        .unwrap_or_else(|| source.model_info(&loaded.mesh));
    let card = ObjectCard::build(
        obj_id,
        &loaded.mesh,
        &info,
        params,
        CardSource {
            file: loaded.label.clone(),
            sha256: loaded.sha256.clone(),
        },
        &mesh_path,
    )?;
    let npz = write_card(&card, out, loaded.mesh.normals_computed, computed_diameter)?;
    let prepared = Prepared {
        obj_id,
        source: loaded.label,
        vertices: loaded.mesh.positions.len(),
        diameter: info.diameter,
        computed_diameter,
        info_from_file,
        npz,
    };
    Ok((card, prepared))
}

/// Writes a card's npz and JSON into `out` (each atomically); returns the npz path.
pub fn write_card(
    card: &ObjectCard,
    out: &Path,
    normals_computed: bool,
    computed_diameter: f64,
) -> Result<PathBuf> {
    let (npz, json) = ObjectCard::paths(out, card.obj_id);
    let js = serde_json::to_string_pretty(&card.to_json(normals_computed, computed_diameter))
        .expect("plain data serialises");
    write_atomic(&npz, &card.to_npz()).map_err(|e| ObjectError::io(&npz, e))?;
    write_atomic(&json, format!("{js}\n").as_bytes()).map_err(|e| ObjectError::io(&json, e))?;
    Ok(npz)
}

/// Prepares cards for the models of a BOP folder (all, or `ids`), in parallel.
pub fn prepare_models(
    models: &Path,
    ids: Option<&[u32]>,
    params: CardParams,
    scale: f64,
    out: &Path,
) -> Result<Vec<Prepared>> {
    params.validate()?;
    let files = list_models(models)?;
    let info_path = models.join("models_info.json");
    let infos = if info_path.exists() {
        read_models_info(&info_path)?
    } else {
        BTreeMap::new()
    };
    let wanted: Vec<u32> = match ids {
        Some(ids) => ids.to_vec(),
        None => files.keys().copied().collect(),
    };
    if wanted.is_empty() {
        return Err(ObjectError::unusable(
            models,
            "no obj_XXXXXX.ply files in this folder",
        ));
    }
    let jobs: Vec<(u32, PathBuf)> = wanted
        .iter()
        .map(|id| {
            files.get(id).cloned().map(|p| (*id, p)).ok_or_else(|| {
                ObjectError::unusable(
                    models,
                    format!(
                        "has no obj_{id:06}.ply (ids present: {:?})",
                        files.keys().collect::<Vec<_>>()
                    ),
                )
            })
        })
        .collect::<Result<_>>()?;
    std::fs::create_dir_all(out).map_err(|e| ObjectError::io(out, e))?;
    jobs.par_iter()
        .map(|(id, path)| {
            let source = MeshSource::Cad {
                path: path.clone(),
                scale,
            };
            prepare_one(*id, &source, infos.get(id), params, out).map(|(_, p)| p)
        })
        .collect()
}

/// Prepares cards of built-in objects (ids as in [`Builtin::id`]).
pub fn prepare_builtins(
    which: &[Builtin],
    params: CardParams,
    out: &Path,
) -> Result<Vec<Prepared>> {
    params.validate()?;
    std::fs::create_dir_all(out).map_err(|e| ObjectError::io(out, e))?;
    which
        .par_iter()
        .map(|b| prepare_one(b.id(), &MeshSource::Builtin(*b), None, params, out).map(|(_, p)| p))
        .collect()
}
