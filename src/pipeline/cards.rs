//! The object cards of a job, prepared before rendering: the label stage labels each image from its masks
//! in memory. They are prepared from the written `models/obj_{id}.ply` under the name `label` would give
//! them, so `label` run on the output finds them current and reproduces the same kp files.

use crate::labels::instance::LabelTables;
use crate::objects::card::{CardParams, CardSource, ObjectCard};
use crate::objects::model_info::exact_diameter;
use crate::objects::prepare::{prepare_one_as, write_card};
use crate::objects::source::sha256_hex;
use crate::objects::{MeshSource, ObjectError};
use crate::pipeline::error::{PipelineError, Result};
use crate::pipeline::objects::{JobObject, ReconSource};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

/// Each target's card and its label tables, by object id.
pub type Cards = BTreeMap<u32, (ObjectCard, LabelTables)>;

/// Prepares the targets' cards into `out/models_kp/` (in parallel) from the models written to
/// `out/models/`.
pub fn prepare_cards(targets: &[JobObject], params: CardParams, out: &Path) -> Result<Cards> {
    let cards_dir = out.join("models_kp");
    targets
        .par_iter()
        .map(|o| {
            let id = o.obj_id();
            let rel = format!("models/obj_{id:06}.ply");
            let card = match o {
                JobObject::Recon { recon, .. } => recon_card(id, recon, params, out, &rel),
                JobObject::Mesh(base) => {
                    let source = MeshSource::Cad {
                        path: out.join(&rel),
                        scale: 1.0,
                    };
                    prepare_one_as(
                        id,
                        &source,
                        Some(&rel),
                        Some(&base.info),
                        params,
                        &cards_dir,
                    )
                    .map(|(card, _)| card)
                }
            };
            card.map(|card| {
                let tables = LabelTables::new(&card);
                (id, (card, tables))
            })
            .map_err(|error| PipelineError::Object {
                at: Some(format!("objects: obj {id}")),
                error,
            })
        })
        .collect()
}

/// A CAD-free object's card: keypoints from the visible parts (DESIGN section 11); the card names the
/// written model (the combined visible parts) so `label` on the output finds it current.
fn recon_card(
    id: u32,
    r: &ReconSource,
    params: CardParams,
    out: &Path,
    rel: &str,
) -> std::result::Result<ObjectCard, ObjectError> {
    let bytes = std::fs::read(out.join(rel)).map_err(|e| ObjectError::io(out.join(rel), e))?;
    let source = CardSource {
        file: rel.to_string(),
        sha256: sha256_hex(&bytes),
    };
    let card = r.object.card(id, params, source, &r.spec_path)?;
    let combined = &r.object.combined;
    let computed = exact_diameter(&combined.positions);
    write_card(
        &card,
        &out.join("models_kp"),
        combined.normals_computed,
        computed,
    )?;
    Ok(card)
}
