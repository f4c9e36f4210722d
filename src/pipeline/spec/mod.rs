//! The job spec: everything that changes the bytes of a synthetic dataset (DESIGN section 10). JSON, read
//! with serde; unknown fields are rejected and every error names its JSON path
//! (`counts.objects_per_scene[1]: must be >= objects_per_scene[0] (2), got 1`).
//!
//! Bounds (documented in docs/job-spec.md): at most [`MAX_IMAGES`] images, [`MAX_VIEWS`] views per scene,
//! [`MAX_OBJECTS_PER_SCENE`] objects and distractors per scene, image sides of at most [`MAX_IMAGE_SIDE`]
//! pixels, `n` keypoints in [8, 4096].

mod camera;
mod form_reader;
mod input_shim;
mod keypoints;
mod lights;
mod object_entry;
pub mod occlusion;
pub mod recipe;
pub mod render;
pub mod room;
mod sections;
mod validate;

pub use crate::dataset::shards::Layout;
pub use camera::{camera_preset, CameraSpec, CAMERA_PRESETS};
pub use keypoints::{cap_k, default_k_for, KeypointSpec};
pub use lights::LightSpec;
pub use object_entry::ObjectEntry;
pub use sections::{
    BackgroundSpec, Counts, DepthFormat, MaterialSpec, OutputSpec, PhysicsSpec, Placement,
    RgbFormat, SceneSpec,
};
pub use validate::check_card_params;

use crate::labels::LabelParams;
use crate::objects::card::CardParams;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const MAX_IMAGES: u64 = 10_000_000;
pub const MAX_VIEWS: u32 = 1000;
pub const MAX_OBJECTS_PER_SCENE: u32 = 32;
pub const MAX_IMAGE_SIDE: u32 = 4096;
/// The card parameters' bounds on N (one set for specs, `prepare` and reports: [`CardParams::validate`]).
pub const MIN_KEYPOINTS: usize = crate::objects::card::MIN_N;
pub const MAX_KEYPOINTS: usize = crate::objects::card::MAX_N;
pub const MAX_CHUNK_SIZE: u32 = 1_000_000;
pub const MAX_SPEC_BYTES: usize = 1 << 20;

/// A spec error: the JSON path and what was expected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{path}: {message}")]
pub struct SpecError {
    pub path: String,
    pub message: String,
}

fn fail<T>(path: &str, message: impl Into<String>) -> Result<T, SpecError> {
    Err(SpecError {
        path: path.to_string(),
        message: message.into(),
    })
}

/// The spec's JSON with its `scene.recipe` expanded ([`recipe::expand`]), or `None` when it names none
/// (or is no JSON: the reader reports that).
fn expand_recipe(bytes: &[u8]) -> Result<Option<Vec<u8>>, SpecError> {
    if !bytes.windows(8).any(|w| w == b"\"recipe\"") {
        return Ok(None);
    }
    let Ok(mut value) = serde_json::from_slice::<serde_json::Value>(bytes) else {
        return Ok(None);
    };
    if value
        .pointer("/scene/recipe")
        .is_none_or(serde_json::Value::is_null)
    {
        return Ok(None);
    }
    recipe::expand(&mut value).map_err(|(path, message)| SpecError { path, message })?;
    Ok(Some(
        serde_json::to_vec(&value).expect("a JSON value serializes"),
    ))
}

/// A render job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct JobSpec {
    #[schemars(length(min = 1))]
    pub objects: Vec<ObjectEntry>,
    #[serde(default)]
    pub distractors: Vec<ObjectEntry>,
    pub counts: Counts,
    pub camera: CameraSpec,
    #[serde(default)]
    pub scene: SceneSpec,
    #[serde(default)]
    pub lights: LightSpec,
    #[serde(default)]
    pub materials: MaterialSpec,
    #[serde(default)]
    pub background: BackgroundSpec,
    #[serde(default)]
    pub keypoints: KeypointSpec,
    #[serde(default)]
    pub output: OutputSpec,
    /// How RGB is made (`render.appearance`: raster or path traced); absent: the raster mode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub render: Option<render::RenderSpec>,
    #[serde(default)]
    pub seed: u64,
}

impl JobSpec {
    /// Parses and validates a spec.
    pub fn from_json(bytes: &[u8]) -> Result<JobSpec, SpecError> {
        let spec = JobSpec::parse(bytes)?;
        spec.validate()?;
        Ok(spec)
    }

    /// Parses a spec without validating it ([`crate::pipeline::ValidSpec`] validates).
    pub fn parse(bytes: &[u8]) -> Result<JobSpec, SpecError> {
        if bytes.len() > MAX_SPEC_BYTES {
            return fail(
                "(spec)",
                format!("is {} bytes; at most {MAX_SPEC_BYTES}", bytes.len()),
            );
        }
        let expanded = expand_recipe(bytes)?;
        let bytes = expanded.as_deref().unwrap_or(bytes);
        let spec: JobSpec =
            crate::util::json_request::parse_json_request(bytes).map_err(|e| SpecError {
                path: if e.path == "(body)" {
                    "(spec)".into()
                } else {
                    e.path
                },
                message: e.message,
            })?;
        Ok(spec)
    }

    /// Reads a spec file.
    pub fn read(path: &Path) -> Result<JobSpec, SpecError> {
        let bytes = crate::util::bounded_file::read_regular(path).map_err(|e| SpecError {
            path: path.display().to_string(),
            message: format!("cannot read: {e}"),
        })?;
        JobSpec::from_json(&bytes).map_err(|e| SpecError {
            path: format!("{}: {}", path.display(), e.path),
            message: e.message,
        })
    }

    /// The card parameters of the keypoint spec.
    pub fn card_params(&self) -> CardParams {
        CardParams {
            n: self.keypoints.n,
            k: self.keypoints.k,
            c: self.keypoints.c,
        }
    }

    pub fn label_params(&self) -> LabelParams {
        LabelParams {
            min_visible_fraction: self.keypoints.min_visible_fraction,
        }
    }
}
