//! `prepare`: object cards (keypoints, normals, k-NN, t_ppr, p_sym) for a BOP models folder, built-in
//! objects or reconstruction sets.

use crate::commands::args::{parse_builtins, parse_recon_arg, KeypointArgs};
use crate::commands::error::{CommandError, IoContext, Result};
use crate::objects::prepare::{prepare_builtins, prepare_models};
use crate::objects::ObjectCard;
use crate::pipeline::recon::recon_card;
use std::path::PathBuf;

/// The arguments of `prepare`.
#[derive(clap::Args, Debug)]
pub struct PrepareArgs {
    /// BOP models folder with obj_XXXXXX.ply (and models_info.json).
    #[arg(long, conflicts_with = "builtin")]
    models: Option<PathBuf>,
    /// Built-in objects by name (mug, can, brick, sphere, rock, spool) or `all`.
    #[arg(long, value_delimiter = ',')]
    builtin: Option<Vec<String>>,
    /// Object ids to prepare (default: all in the folder).
    #[arg(long, value_delimiter = ',')]
    ids: Option<Vec<u32>>,
    /// Scale from the mesh units to millimetres.
    #[arg(long, default_value_t = 1.0)]
    scale: f64,
    /// A CAD-free object: `ID=SET.json`, its card from the reconstruction set's visible parts
    /// (repeatable; alone or with --models / --builtin).
    #[arg(long, value_parser = parse_recon_arg)]
    recon: Vec<(u32, PathBuf)>,
    #[command(flatten)]
    kp: KeypointArgs,
    /// Output folder for obj_XXXXXX.npz / .json.
    #[arg(long)]
    out: PathBuf,
}

/// Runs `prepare` and prints a line per object.
pub fn run(a: PrepareArgs) -> Result<()> {
    let params = a.kp.params();
    let done = match (&a.models, &a.builtin) {
        (Some(m), None) => prepare_models(m, a.ids.as_deref(), params, a.scale, &a.out)?,
        (None, Some(b)) => prepare_builtins(&parse_builtins(b)?, params, &a.out)?,
        (None, None) if !a.recon.is_empty() => Vec::new(),
        _ => {
            return Err(CommandError::argument(
                "prepare",
                "needs --models DIR, --builtin NAMES or --recon ID=SET.json",
            ))
        }
    };
    if !a.recon.is_empty() {
        params.validate()?;
        std::fs::create_dir_all(&a.out).at("creating", &a.out)?;
    }
    for (id, set) in &a.recon {
        let (card, _) = recon_card(&a.out, *id, params, set)?;
        let r = card.recon.as_ref().expect("a set's card");
        println!(
            "obj {:>3}: reconstruction set, {} views, visible vertices {:?}, keypoints per view {:?}, \
             diameter {:.3} mm, {} -> {}",
            id,
            r.views,
            r.visible_vertices,
            r.keypoints_per_view,
            card.info.diameter,
            set.display(),
            ObjectCard::paths(&a.out, *id).0.display()
        );
    }
    for p in &done {
        println!(
            "obj {:>3}: {} vertices, diameter {:.3} mm (mesh: {:.3}), {} -> {}",
            p.obj_id,
            p.vertices,
            p.diameter,
            p.computed_diameter,
            p.source,
            p.npz.display()
        );
    }
    Ok(())
}
