//! Admission of a spec into the service: the one checked entry point ([`ValidSpec::check`]) under the
//! service's roots and limits, at submit and for jobs stored before validation was recorded.

use super::error::internal;
use super::store::JobRecord;
use super::{Service, ServiceError};
use crate::pipeline::spec::JobSpec;
use crate::pipeline::{SpecRules, ValidSpec};

impl Service {
    /// Checks a parsed spec under this service's rules: its limits, its paths confined to the model
    /// roots (relative ones against the first), its uploads in the store.
    pub(super) fn check_spec(&self, spec: JobSpec) -> Result<ValidSpec, ServiceError> {
        let base = self.base();
        let has_upload = |id: &str| -> Result<bool, Box<dyn std::error::Error + Send + Sync>> {
            Ok(self.store().has_object(id)?)
        };
        let rules = SpecRules {
            has_upload: Some(&has_upload),
            ..self.rules(&base)
        };
        Ok(ValidSpec::check(spec, &rules)?)
    }

    /// The rules a spec is confined by (without the upload look-up, which only submit needs).
    pub(super) fn rules<'a>(&'a self, base: &'a std::path::Path) -> SpecRules<'a> {
        SpecRules {
            base,
            roots: Some(&self.canonical_roots),
            max_images: self.config.max_images,
            max_pixels: self.config.max_pixels,
            max_path_work: self.config.max_path_work,
            has_upload: None,
        }
    }

    /// Validates a submitted spec (JSON bytes) once into a [`ValidSpec`] and queues it: the spec's
    /// canonical JSON (what `job.json` and the manifests hash) and what validation resolved.
    pub fn submit(&self, body: &[u8]) -> Result<JobRecord, ServiceError> {
        self.check_free_space()?;
        let spec = JobSpec::parse(body)?;
        // Before any file is read: the paths are confined and the server's limits apply (422 with code
        // `too_large`; the OpenAPI document states both).
        let job = self.check_spec(spec)?;
        let plan = job.plan();
        let record = self
            .store()
            .insert_job(
                job.canonical_json(),
                &job.resolved_json(),
                plan.images,
                plan.shards(),
            )
            .map_err(internal)?;
        let (lock, cv) = &self.wake;
        *lock.lock().unwrap_or_else(|p| p.into_inner()) = true;
        cv.notify_all();
        Ok(record)
    }

    /// Jobs queued or running under schema version 3 have no resolved value: check them once now, as
    /// submit does (limits, confined paths, uploads), or fail them with the reason.
    pub(super) fn migrate_unresolved(&self) -> Result<(), ServiceError> {
        let jobs = self.store().unresolved_jobs().map_err(internal)?;
        for job in jobs {
            // The store's lock is not held here: the check looks up uploads in it.
            let valid = JobSpec::parse(job.spec.as_bytes())
                .map_err(ServiceError::from)
                .and_then(|spec| self.check_spec(spec));
            match valid {
                Ok(v) => self.store().set_resolved(&job.id, &v.resolved_json()),
                Err(e) => {
                    let message = self.client_text(&format!("the job no longer validates: {e}"));
                    tracing::warn!(job_id = %job.id, error = %message, "migrating a queued job");
                    self.store().fail_active(&job.id, &message)
                }
            }
            .map_err(internal)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    //! Jobs queued by the previous schema (version 3: the spec only) are validated once when the
    //! service opens the database: a valid one gets its resolved value and runs from it; one that no
    //! longer validates is failed with the reason.
    use crate::pipeline::spec::JobSpec;
    use crate::pipeline::ValidSpec;
    use crate::service::store::{JobState, Store, MIGRATIONS};
    use crate::service::{Service, ServiceConfig};
    use std::path::Path;

    fn version_3_database(path: &Path, specs: &[&str]) {
        let c = rusqlite::Connection::open(path).unwrap();
        for sql in &MIGRATIONS[..3] {
            c.execute_batch(sql).unwrap();
        }
        c.pragma_update(None, "user_version", 3).unwrap();
        for (i, spec) in specs.iter().enumerate() {
            c.execute(
                "INSERT INTO jobs (id, seq, spec, state, images_total, shards_total, created_unix, \
                 updated_unix) VALUES (?1, ?2, ?3, 'queued', 4, 1, 0, 0)",
                rusqlite::params![format!("j{i}"), i as i64 + 1, spec],
            )
            .unwrap();
        }
    }

    #[test]
    fn jobs_queued_by_schema_3_are_resolved_or_failed_at_open() {
        let tmp = tempfile::tempdir().unwrap();
        let data = tmp.path().join("data");
        std::fs::create_dir_all(&data).unwrap();
        let valid = JobSpec::from_json(
            br#"{"objects": [{"builtin": "mug"}], "camera": {"preset": "ycbv"}, "counts": {"images": 4}}"#,
        )
        .unwrap();
        let canonical = serde_json::to_string(&valid).unwrap();
        // Stored by an older binary: it parses, but a later bound refuses it (no images).
        let stale = canonical.replace("\"images\":4", "\"images\":0");
        assert_ne!(stale, canonical);
        version_3_database(&data.join("vapo.sqlite"), &[&canonical, &stale]);

        let service = Service::open(ServiceConfig {
            data: data.clone(),
            model_roots: vec![],
            max_images: 10,
            max_pixels: 1 << 20,
            max_path_work: u64::MAX,
            limits: Default::default(),
            min_free_bytes: 0,
            max_concurrent_uploads: 1,
            max_concurrent_reports: 1,
        })
        .unwrap();
        let failed = service.job("j1").unwrap();
        assert_eq!(failed.state, JobState::Failed);
        assert!(
            failed.error.as_deref().unwrap().contains("counts.images"),
            "{:?}",
            failed.error
        );
        assert_eq!(service.job("j0").unwrap().state, JobState::Queued);
        drop(service);

        let store = Store::open(&data.join("vapo.sqlite")).unwrap();
        assert_eq!(store.schema_version().unwrap(), MIGRATIONS.len() as i64);
        let job = store.job("j0").unwrap().unwrap();
        let resolved = job.resolved.expect("resolved at open");
        let run = ValidSpec::from_stored(&job.spec, &resolved).unwrap();
        // The worker's value is what submit would have built, and the stored spec (what job.json
        // and the manifests hash) is unchanged.
        assert_eq!(run, ValidSpec::new(valid, Path::new(".")).unwrap());
        assert_eq!(job.spec, canonical);
        assert_eq!(run.camera().fx, 1066.778);
    }
}
