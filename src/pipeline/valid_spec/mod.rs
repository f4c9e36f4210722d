//! A job spec that passed the one checked entry point ([`ValidSpec::check`]), with what the check
//! resolved: the camera (a preset, the given intrinsics or a `camera.json` read once), the shard plan,
//! and under confinement the real files of each reconstruction set ([`ReconFiles`]). The CLI builds one
//! from a spec file ([`ValidSpec::read`]); the service builds one at submit, stores the spec's canonical
//! JSON (which `job.json` and the manifests hash, as stored) beside [`ValidSpec::resolved_json`], and its
//! worker runs the stored value without validating or reading the camera file again, re-checking the
//! confined paths and the recorded files first ([`ValidSpec::confine_again`]).

mod check;
mod files;

pub use check::{CheckError, SpecRules};
pub use files::{FileChanged, ReconFiles};

use crate::dataset::bop::DatasetCamera;
use crate::geometry::Camera;
use crate::objects::source::sha256_hex;
use crate::pipeline::plan::Plan;
use crate::pipeline::spec::{JobSpec, SpecError};
use serde::{Deserialize, Serialize};

/// See the module documentation.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidSpec {
    spec: JobSpec,
    /// The spec's canonical JSON as stored (written once, from `spec`, when the spec was checked).
    text: String,
    camera: Camera,
    plan: Plan,
    /// The reconstruction sets' files as the check found them (only under confinement).
    recon: Vec<ReconFiles>,
}

/// What validation resolved, as stored next to the spec.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Resolved {
    camera: DatasetCamera,
    /// Absent for a spec without reconstruction sets, or checked without confinement (and in values
    /// stored before the field existed: their paths are confined again when they run, without
    /// identities to compare).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    recon: Vec<ReconFiles>,
}

impl ValidSpec {
    /// A checked spec: its canonical text is written here, once.
    fn checked(spec: JobSpec, camera: Camera, recon: Vec<ReconFiles>) -> ValidSpec {
        let text = serde_json::to_string(&spec).expect("plain data");
        let plan = Plan::for_spec(&spec);
        ValidSpec {
            spec,
            text,
            camera,
            plan,
            recon,
        }
    }

    /// A stored value: the canonical JSON of a spec that was checked and its
    /// [`ValidSpec::resolved_json`]. Neither is validated again; an error means the stored text is not
    /// what this binary wrote.
    pub fn from_stored(spec_json: &str, resolved_json: &str) -> Result<ValidSpec, SpecError> {
        let stored = |what: &str, e: serde_json::Error| SpecError {
            path: format!("(stored {what})"),
            message: e.to_string(),
        };
        let spec: JobSpec = serde_json::from_str(spec_json).map_err(|e| stored("spec", e))?;
        let r: Resolved = serde_json::from_str(resolved_json).map_err(|e| stored("camera", e))?;
        let plan = Plan::for_spec(&spec);
        Ok(ValidSpec {
            spec,
            text: spec_json.to_string(),
            camera: r.camera.camera(),
            plan,
            recon: r.recon,
        })
    }

    pub fn spec(&self) -> &JobSpec {
        &self.spec
    }

    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// The files recorded for the reconstruction set at spec field `field` (`objects[0].recon`), if the
    /// check recorded them.
    pub fn recon_files(&self, field: &str) -> Option<&ReconFiles> {
        self.recon.iter().find(|r| r.field == field)
    }

    /// The spec's canonical JSON (field order is the struct's, so equal specs give equal text), as
    /// stored.
    pub fn canonical_json(&self) -> &str {
        &self.text
    }

    /// sha256 of the stored [`ValidSpec::canonical_json`], as stored: what `job.json` and every
    /// manifest record.
    pub fn sha256(&self) -> String {
        sha256_hex(self.text.as_bytes())
    }

    /// The dataset's `camera.json`: the resolved camera and the depth scale of the output.
    pub fn dataset_camera(&self) -> DatasetCamera {
        let c = &self.camera;
        DatasetCamera {
            cx: c.cx,
            cy: c.cy,
            fx: c.fx,
            fy: c.fy,
            width: c.width,
            height: c.height,
            depth_scale: self.spec.output.depth_scale,
        }
    }

    /// The resolved camera as JSON, for [`ValidSpec::from_stored`].
    pub fn resolved_json(&self) -> String {
        let r = Resolved {
            camera: self.dataset_camera(),
            recon: self.recon.clone(),
        };
        serde_json::to_string(&r).expect("plain data")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stored_value_round_trips_without_the_camera_file() {
        let dir = std::env::temp_dir().join(format!("vapo-valid-spec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join("camera.json"),
            r#"{"cx": 100.5, "cy": 80.25, "fx": 500.0, "fy": 501.0, "width": 200, "height": 160}"#,
        )
        .unwrap();
        let spec = JobSpec::from_json(
            br#"{"objects": [{"builtin": "mug"}], "camera": {"file": "camera.json"},
                 "counts": {"images": 7}, "output": {"chunk_size": 3}}"#,
        )
        .unwrap();
        let v = ValidSpec::new(spec, &dir).unwrap();
        assert_eq!(v.camera().fy, 501.0);
        assert_eq!(v.plan().shards(), 3);
        let (spec_json, resolved) = (v.canonical_json().to_string(), v.resolved_json());
        std::fs::remove_dir_all(&dir).unwrap();
        let back = ValidSpec::from_stored(&spec_json, &resolved).unwrap();
        assert_eq!(back, v);
        assert_eq!(back.sha256(), v.sha256());
        assert!(ValidSpec::from_stored(&spec_json, "{}").is_err());
    }

    /// Every spec this repository ships hashes as before: the text stored at submit is the canonical
    /// JSON `serde_json::to_string(&spec)` that `sha256()` re-serialised, and a stored value hashes its
    /// text as stored.
    #[test]
    fn the_stored_text_hashes_as_the_canonical_json_did() {
        let examples = concat!(env!("CARGO_MANIFEST_DIR"), "/examples");
        let mut n = 0;
        for e in std::fs::read_dir(examples).unwrap().flatten() {
            let path = e.path();
            if path.extension().and_then(|x| x.to_str()) != Some("json") {
                continue;
            }
            let Ok(spec) = JobSpec::parse(&std::fs::read(&path).unwrap()) else {
                continue;
            };
            let Ok(v) = ValidSpec::new(spec.clone(), path.parent().unwrap()) else {
                continue;
            };
            let before = sha256_hex(serde_json::to_string(&spec).unwrap().as_bytes());
            assert_eq!(v.sha256(), before, "{}", path.display());
            assert_eq!(v.canonical_json(), serde_json::to_string(&spec).unwrap());
            let back = ValidSpec::from_stored(v.canonical_json(), &v.resolved_json()).unwrap();
            assert_eq!(back.sha256(), before, "{}", path.display());
            n += 1;
        }
        assert!(n >= 3, "only {n} example specs checked");
    }
}
