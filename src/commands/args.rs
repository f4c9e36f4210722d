//! Arguments several commands share: the readers' limits, the card parameters, `--recon ID=SET.json`
//! and `--builtin NAMES`.

use crate::commands::error::{CommandError, Result};
use crate::objects::{Builtin, CardParams};
use crate::util::read_limits::ReadLimits;
use std::path::PathBuf;

/// Bounds of every reader of mesh and image files (every command; `serve` applies them to uploads too).
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct LimitArgs {
    /// Largest width or height of an image a reader decodes (textures, backgrounds, maps).
    #[arg(long, global = true, default_value_t = ReadLimits::DEFAULT.max_image_side)]
    pub max_image_side: u32,
    /// Largest width x height of an image a reader decodes.
    #[arg(long, global = true, default_value_t = ReadLimits::DEFAULT.max_image_pixels)]
    pub max_image_pixels: u64,
    /// Most vertices a mesh file may declare.
    #[arg(long, global = true, default_value_t = ReadLimits::DEFAULT.max_vertices)]
    pub max_vertices: u64,
    /// Most faces a mesh file may declare.
    #[arg(long, global = true, default_value_t = ReadLimits::DEFAULT.max_faces)]
    pub max_faces: u64,
}

impl LimitArgs {
    pub fn limits(self) -> ReadLimits {
        ReadLimits {
            max_image_side: self.max_image_side,
            max_image_pixels: self.max_image_pixels,
            max_vertices: self.max_vertices,
            max_faces: self.max_faces,
        }
    }
}

/// The card parameters (DESIGN section 4).
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct KeypointArgs {
    /// Number of keypoints N (FPS over mesh vertices).
    #[arg(long, default_value_t = 512)]
    pub n: usize,
    /// k of the k-NN graph.
    #[arg(long, default_value_t = 20)]
    pub k: usize,
    /// PPR damping factor c.
    #[arg(long, default_value_t = 0.85)]
    pub c: f64,
}

impl KeypointArgs {
    pub fn params(&self) -> CardParams {
        CardParams {
            n: self.n,
            k: self.k,
            c: self.c,
        }
    }
}

/// A `--recon` value that is not `ID=SET.json`.
#[derive(Debug, thiserror::Error)]
pub enum ReconArgError {
    #[error("expected ID=SET.json, got `{0}`")]
    NoEquals(String),
    #[error("`{0}` is not an object id (expected ID=SET.json)")]
    NotAnId(String),
    #[error("expected ID=SET.json with ID >= 1, got `{0}`")]
    Empty(String),
}

/// `--recon ID=SET.json`.
pub fn parse_recon_arg(s: &str) -> std::result::Result<(u32, PathBuf), ReconArgError> {
    let (id, path) = s
        .split_once('=')
        .ok_or_else(|| ReconArgError::NoEquals(s.to_string()))?;
    let id: u32 = id
        .trim()
        .parse()
        .map_err(|_| ReconArgError::NotAnId(id.to_string()))?;
    if id == 0 || path.is_empty() {
        return Err(ReconArgError::Empty(s.to_string()));
    }
    Ok((id, PathBuf::from(path)))
}

/// `--builtin NAMES`: built-in objects by name, or `all`.
pub fn parse_builtins(names: &[String]) -> Result<Vec<Builtin>> {
    if names.iter().any(|n| n == "all") {
        return Ok(Builtin::ALL.to_vec());
    }
    names
        .iter()
        .map(|n| {
            Builtin::from_name(n).ok_or_else(|| {
                let all: Vec<&str> = Builtin::ALL.iter().map(|b| b.name()).collect();
                CommandError::invalid(format!(
                    "--builtin: unknown object `{n}` (expected one of {} or all)",
                    all.join(", ")
                ))
            })
        })
        .collect()
}
