//! A job spec that passed validation, with what validation resolved: the camera (a preset, the given
//! intrinsics or a `camera.json` read once) and the shard plan. The CLI builds one from a spec file; the
//! service builds one at submit, stores the spec's canonical JSON (which `job.json` and the manifests
//! hash) beside [`ValidSpec::resolved_json`], and its worker runs the stored value without validating
//! or reading the camera file again.

use crate::dataset::bop::DatasetCamera;
use crate::geometry::Camera;
use crate::objects::source::sha256_hex;
use crate::pipeline::plan::Plan;
use crate::pipeline::spec::{JobSpec, SpecError};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// See the module documentation.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidSpec {
    spec: JobSpec,
    camera: Camera,
    plan: Plan,
}

/// What validation resolved, as stored next to the spec.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Resolved {
    camera: DatasetCamera,
}

impl ValidSpec {
    /// Validates `spec` and resolves its camera (a `camera.json` relative to `base`).
    pub fn new(spec: JobSpec, base: &Path) -> Result<ValidSpec, SpecError> {
        ValidSpec::new_checked(spec, base, |_| Ok::<(), SpecError>(()))
    }

    /// [`ValidSpec::new`] with the caller's own checks between validation and reading any file (the
    /// service confines paths and applies its limits there).
    pub fn new_checked<E: From<SpecError>>(
        spec: JobSpec,
        base: &Path,
        check: impl FnOnce(&JobSpec) -> Result<(), E>,
    ) -> Result<ValidSpec, E> {
        spec.validate()?;
        check(&spec)?;
        Ok(ValidSpec::of_validated(spec, base)?)
    }

    /// A spec that already passed [`JobSpec::validate`] (as [`JobSpec::read`] and
    /// [`JobSpec::from_json`] do), with its camera resolved and its plan made; it is not validated again.
    pub fn of_validated(spec: JobSpec, base: &Path) -> Result<ValidSpec, SpecError> {
        let camera = spec.resolve_camera(base)?;
        let plan = Plan::for_spec(&spec);
        Ok(ValidSpec { spec, camera, plan })
    }

    /// A stored value: the canonical JSON of a spec that validated and its [`ValidSpec::resolved_json`].
    /// Neither is validated again; an error means the stored text is not what this binary wrote.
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
            camera: r.camera.camera(),
            plan,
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

    /// The spec's canonical JSON (field order is the struct's, so equal specs give equal text).
    pub fn canonical_json(&self) -> String {
        serde_json::to_string(&self.spec).expect("plain data")
    }

    /// sha256 of [`ValidSpec::canonical_json`]: what `job.json` and every manifest record.
    pub fn sha256(&self) -> String {
        sha256_hex(self.canonical_json().as_bytes())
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
        let (spec_json, resolved) = (v.canonical_json(), v.resolved_json());
        std::fs::remove_dir_all(&dir).unwrap();
        let back = ValidSpec::from_stored(&spec_json, &resolved).unwrap();
        assert_eq!(back, v);
        assert_eq!(back.sha256(), v.sha256());
        assert!(ValidSpec::from_stored(&spec_json, "{}").is_err());
    }
}
