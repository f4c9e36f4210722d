//! The camera of a spec (`camera`): its forms, the presets, and its resolution to one [`Camera`].

use super::form_reader::{Form, FormError, Forms};
use super::{fail, JobSpec, SpecError, MAX_IMAGE_SIDE};
use crate::geometry::Camera;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The camera presets (`camera.preset`).
pub const CAMERA_PRESETS: [&str; 2] = ["lm", "ycbv"];

/// The camera: a preset, a BOP `camera.json`, or intrinsics.
// (Not in the doc comment, which is the schema's description.) Read by hand ([`Forms::read`]): the
// schema and the written form are the untagged enum's, but an error names the field at fault and the
// forms, not the enum.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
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

/// The forms as error messages list them.
const CAMERA_FORMS: &str = r#"{"preset": NAME}, {"file": CAMERA_JSON} or {"fx": F, "fy": F, "cx": C, "cy": C, "width": W, "height": H}"#;

const INTRINSICS: &[&str] = &["fx", "fy", "cx", "cy", "width", "height"];

static FORMS: Forms = Forms {
    a_kind: "a camera",
    noun: "camera",
    listed: CAMERA_FORMS,
    forms: &[
        Form {
            name: "preset",
            keys: &["preset"],
            fields: &["preset"],
        },
        Form {
            name: "file",
            keys: &["file"],
            fields: &["file"],
        },
        Form {
            name: "intrinsics",
            keys: INTRINSICS,
            fields: INTRINSICS,
        },
    ],
};

impl<'de> Deserialize<'de> for CameraSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        camera_from_value(Value::deserialize(d)?).map_err(serde::de::Error::custom)
    }
}

fn camera_from_value(value: Value) -> Result<CameraSpec, FormError> {
    let mut f = FORMS.read(value)?;
    Ok(match f.form() {
        "preset" => CameraSpec::Preset {
            preset: f.required("preset")?,
        },
        "file" => CameraSpec::File {
            file: f.required("file")?,
        },
        _ => CameraSpec::Intrinsics {
            fx: f.required("fx")?,
            fy: f.required("fy")?,
            cx: f.required("cx")?,
            cy: f.required("cy")?,
            width: f.required("width")?,
            height: f.required("height")?,
        },
    })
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

#[cfg(test)]
mod tests {
    use super::*;

    fn camera_error(camera: &str) -> SpecError {
        let text = format!(r#"{{"objects": [{{"builtin": "mug"}}], "camera": {camera}}}"#);
        JobSpec::parse(text.as_bytes()).unwrap_err()
    }

    #[test]
    fn a_wrong_camera_is_named_with_its_field_and_the_forms() {
        for (camera, wanted) in [
            (r#"{"fx": 1}"#, "a `intrinsics` camera needs the field `fy`"),
            (
                r#"{"preset": "lm", "fx": 1}"#,
                "gives both `preset` and `fx`",
            ),
            (
                r#"{"preset": "lm", "zoom": 2}"#,
                "unknown field `zoom` in a `preset` camera",
            ),
            (
                r#"{"zoom": 2}"#,
                "has the fields `zoom` but none of `preset`, `file` or `fx`",
            ),
            (
                r#"{"preset": 3}"#,
                "`preset` of a `preset` camera: invalid type",
            ),
            (r#""lm""#, "must be a camera, one of {\"preset\": NAME}"),
        ] {
            let e = camera_error(camera);
            assert_eq!(e.path, "camera", "{camera}");
            assert!(e.message.contains(wanted), "{camera}: {}", e.message);
            // Every error but a field's own type error lists the forms.
            if !wanted.contains("invalid type") {
                assert!(e.message.contains(CAMERA_FORMS), "{camera}: {}", e.message);
            }
            assert!(
                !e.message.contains("CameraSpec") && !e.message.contains("untagged"),
                "{}",
                e.message
            );
        }
    }

    #[test]
    fn every_form_reads_and_writes_as_before() {
        let v: Vec<CameraSpec> = serde_json::from_str(
            r#"[{"preset": "lm"}, {"file": "camera.json"},
                {"fx": 500, "fy": 501.5, "cx": 320, "cy": 240, "width": 640, "height": 480}]"#,
        )
        .unwrap();
        assert_eq!(
            serde_json::to_string(&v).unwrap(),
            r#"[{"preset":"lm"},{"file":"camera.json"},{"fx":500.0,"fy":501.5,"cx":320.0,"cy":240.0,"width":640,"height":480}]"#
        );
    }
}
