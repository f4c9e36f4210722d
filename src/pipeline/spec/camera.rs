//! The camera of a spec (`camera`): its forms, the presets, and its resolution to one [`Camera`].

use super::{fail, JobSpec, SpecError, MAX_IMAGE_SIDE};
use crate::geometry::Camera;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The camera presets (`camera.preset`).
pub const CAMERA_PRESETS: [&str; 2] = ["lm", "ycbv"];

/// The camera: a preset, a BOP `camera.json`, or intrinsics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(untagged, deny_unknown_fields)]
pub enum CameraSpec {
    Preset {
        preset: String,
    },
    File {
        file: PathBuf,
    },
    Intrinsics {
        #[schemars(extend("exclusiveMinimum" = 0.0))]
        fx: f64,
        #[schemars(extend("exclusiveMinimum" = 0.0))]
        fy: f64,
        cx: f64,
        cy: f64,
        #[schemars(range(min = 1, max = MAX_IMAGE_SIDE))]
        width: u32,
        #[schemars(range(min = 1, max = MAX_IMAGE_SIDE))]
        height: u32,
    },
}

impl JobSpec {
    /// The camera of every image (a `camera.json` is read relative to `base`).
    pub fn resolve_camera(&self, base: &Path) -> Result<Camera, SpecError> {
        match &self.camera {
            CameraSpec::Preset { preset } => Ok(camera_preset(preset).expect("validated")),
            CameraSpec::Intrinsics {
                fx,
                fy,
                cx,
                cy,
                width,
                height,
            } => Ok(Camera {
                fx: *fx,
                fy: *fy,
                cx: *cx,
                cy: *cy,
                width: *width,
                height: *height,
            }),
            CameraSpec::File { file } => {
                let p = base.join(file);
                let c = crate::dataset::bop::read_dataset_camera(&p).map_err(|e| SpecError {
                    path: "camera.file".into(),
                    message: e.to_string(),
                })?;
                if c.width == 0
                    || c.height == 0
                    || c.width > MAX_IMAGE_SIDE
                    || c.height > MAX_IMAGE_SIDE
                {
                    return fail(
                        "camera.file",
                        format!(
                            "{}: image size must be in [1, {MAX_IMAGE_SIDE}]",
                            p.display()
                        ),
                    );
                }
                Ok(c.camera())
            }
        }
    }
}

/// The camera presets: BOP's Linemod (`lm`) and YCB-Video (`ycbv`) cameras.
pub fn camera_preset(name: &str) -> Option<Camera> {
    match name {
        "lm" => Some(Camera::LINEMOD),
        "ycbv" => Some(Camera {
            fx: 1066.778,
            fy: 1067.487,
            cx: 312.9869,
            cy: 241.3109,
            width: 640,
            height: 480,
        }),
        _ => None,
    }
}
