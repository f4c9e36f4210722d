//! One entry of `objects` or `distractors`: its forms, and a reader whose errors name the entry's
//! forms and the field at fault (the entry's JSON path comes from the caller).

use super::form_reader::{Form, FormError, Forms};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::PathBuf;

/// Where the objects of a job come from (each entry one of these forms).
// (Not in the doc comment, which is the schema's description.) Read by hand, by `entry_from_value`:
// the schema and the written form are the untagged enum's, but an error names the field at fault and
// the forms, not the enum.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
#[serde(untagged, deny_unknown_fields)]
pub enum ObjectEntry {
    /// A built-in object by name (`mug`, `can`, `brick`, `sphere`, `rock`, `spool`).
    Builtin { builtin: String },
    /// A BOP models folder (`obj_XXXXXX.ply` + `models_info.json`), all objects or the given ids.
    Models {
        models: PathBuf,
        #[serde(default)]
        #[schemars(length(min = 1))]
        ids: Option<Vec<u32>>,
    },
    /// One mesh file (PLY, OBJ, glTF/GLB) with the id it gets and a scale to mm.
    Mesh {
        mesh: PathBuf,
        #[schemars(range(min = 1))]
        obj_id: u32,
        #[serde(default = "one")]
        #[schemars(extend("exclusiveMinimum" = 0.0))]
        scale: f64,
    },
    /// A CAD-free object: a reconstruction set manifest (DESIGN section 11) and the id it gets. Each
    /// rendered instance draws the mesh of the nearest view.
    Recon {
        recon: PathBuf,
        #[schemars(range(min = 1))]
        obj_id: u32,
    },
    /// An object uploaded to the service (`POST /v1/objects`), by its content id.
    Uploaded {
        #[schemars(regex(pattern = r"^o[0-9a-f]{16}$"))]
        object: String,
        #[schemars(range(min = 1))]
        obj_id: u32,
        #[serde(default = "one")]
        #[schemars(extend("exclusiveMinimum" = 0.0))]
        scale: f64,
    },
}

fn one() -> f64 {
    1.0
}

/// The forms of an entry, as error messages list them.
const FORMS: &str = r#"{"builtin": NAME}, {"models": FOLDER, "ids"?: [ID, ...]}, {"mesh": FILE, "obj_id": ID, "scale"?: NUMBER}, {"recon": MANIFEST, "obj_id": ID} or {"object": UPLOAD_ID, "obj_id": ID, "scale"?: NUMBER}"#;

/// The forms: each picked by its key, with every field it may have.
static ENTRY_FORMS: Forms = Forms {
    a_kind: "an object entry",
    noun: "entry",
    listed: FORMS,
    forms: &[
        Form {
            name: "builtin",
            keys: &["builtin"],
            fields: &["builtin"],
        },
        Form {
            name: "models",
            keys: &["models"],
            fields: &["models", "ids"],
        },
        Form {
            name: "mesh",
            keys: &["mesh"],
            fields: &["mesh", "obj_id", "scale"],
        },
        Form {
            name: "recon",
            keys: &["recon"],
            fields: &["recon", "obj_id"],
        },
        Form {
            name: "object",
            keys: &["object"],
            fields: &["object", "obj_id", "scale"],
        },
    ],
};

impl<'de> Deserialize<'de> for ObjectEntry {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let value = Value::deserialize(d)?;
        entry_from_value(value).map_err(serde::de::Error::custom)
    }
}

/// Reads an entry from its JSON value ([`Forms::read`] picks the form).
fn entry_from_value(value: Value) -> Result<ObjectEntry, FormError> {
    let mut f = ENTRY_FORMS.read(value)?;
    Ok(match f.form() {
        "builtin" => ObjectEntry::Builtin {
            builtin: f.required("builtin")?,
        },
        "models" => ObjectEntry::Models {
            models: f.required("models")?,
            ids: f.optional::<Option<Vec<u32>>>("ids")?.flatten(),
        },
        "mesh" => ObjectEntry::Mesh {
            mesh: f.required("mesh")?,
            obj_id: f.required("obj_id")?,
            scale: f.optional("scale")?.unwrap_or_else(one),
        },
        "recon" => ObjectEntry::Recon {
            recon: f.required("recon")?,
            obj_id: f.required("obj_id")?,
        },
        _ => ObjectEntry::Uploaded {
            object: f.required("object")?,
            obj_id: f.required("obj_id")?,
            scale: f.optional("scale")?.unwrap_or_else(one),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::spec::JobSpec;

    fn spec_error(objects: &str) -> crate::pipeline::spec::SpecError {
        let text = format!(
            r#"{{"objects": {objects}, "counts": {{"images": 1}}, "camera": {{"preset": "lm"}}}}"#
        );
        JobSpec::parse(text.as_bytes()).unwrap_err()
    }

    #[test]
    fn a_wrong_field_in_an_object_entry_is_named_with_its_path_and_the_forms() {
        let e = spec_error(r#"[{"builtin": "mug", "scale": 2}]"#);
        assert_eq!(e.path, "objects[0]");
        assert!(
            e.message.starts_with(
                "unknown field `scale` in a `builtin` entry (its fields: builtin); an object entry \
                 is one of {\"builtin\": NAME}, {\"models\": FOLDER, \"ids\"?: [ID, ...]}, {\"mesh\": \
                 FILE, \"obj_id\": ID, \"scale\"?: NUMBER}, {\"recon\": MANIFEST, \"obj_id\": ID} or \
                 {\"object\": UPLOAD_ID, \"obj_id\": ID, \"scale\"?: NUMBER}"
            ),
            "{}",
            e.message
        );
        assert!(e.message.contains("line 1 column"), "{}", e.message);
        for (objects, path, wanted) in [
            (
                r#"[{"builtin": "mug"}, {"mesh": "a.ply"}]"#,
                "objects[1]",
                "needs the field `obj_id`",
            ),
            (
                r#"[{"mesh": "a.ply", "obj_id": "x"}]"#,
                "objects[0]",
                "`obj_id` of a `mesh` entry",
            ),
            (
                r#"[{"mesh": "a.ply", "builtin": "mug"}]"#,
                "objects[0]",
                "gives both `builtin` and `mesh`",
            ),
            (
                r#"[{"obj_id": 3}]"#,
                "objects[0]",
                "has the fields `obj_id` but none of",
            ),
            (r#"["mug"]"#, "objects[0]", "must be an object entry"),
        ] {
            let e = spec_error(objects);
            assert_eq!(e.path, path, "{objects}");
            assert!(e.message.contains(wanted), "{objects}: {}", e.message);
            assert!(!e.message.contains("ObjectEntry") && !e.message.contains("untagged"));
        }
    }

    #[test]
    fn every_form_reads_as_before() {
        let v: Vec<ObjectEntry> = serde_json::from_str(
            r#"[{"builtin": "mug"}, {"models": "m", "ids": null}, {"models": "m", "ids": [2]},
                {"mesh": "a.ply", "obj_id": 3}, {"recon": "s.json", "obj_id": 4},
                {"object": "o0123456789abcdef", "obj_id": 5, "scale": 2}]"#,
        )
        .unwrap();
        let back = serde_json::to_string(&v).unwrap();
        assert_eq!(
            back,
            r#"[{"builtin":"mug"},{"models":"m","ids":null},{"models":"m","ids":[2]},{"mesh":"a.ply","obj_id":3,"scale":1.0},{"recon":"s.json","obj_id":4},{"object":"o0123456789abcdef","obj_id":5,"scale":2.0}]"#
        );
        // Integral floats read as integers, as for every other field.
        let s = JobSpec::parse(
            br#"{"objects": [{"mesh": "a.ply", "obj_id": 3.0}], "counts": {"images": 1},
                 "camera": {"preset": "lm"}}"#,
        )
        .unwrap();
        assert!(matches!(s.objects[0], ObjectEntry::Mesh { obj_id: 3, .. }));
    }
}
