//! The jobs of a service as clients see them: look-up, listing, cancel, purge, shards and shared files.

use super::error::{internal, InternalIo};
use super::job_files;
use super::store::{JobRecord, JobState, ShardRecord};
use super::{Service, ServiceError};
use std::path::PathBuf;
use std::sync::atomic::Ordering;

impl Service {
    pub fn job(&self, id: &str) -> Result<JobRecord, ServiceError> {
        self.store()
            .job(id)
            .map_err(internal)?
            .ok_or_else(|| ServiceError::NotFound(format!("no job {id}")))
    }

    pub fn jobs(&self, after: i64, limit: u32) -> Result<Vec<JobRecord>, ServiceError> {
        self.store().jobs(after, limit).map_err(internal)
    }

    /// Cancels a job: a queued one never starts, a running one stops at its next image (its complete
    /// shards stay downloadable). A `done` job cannot be cancelled (409). Returns the job as it is now.
    pub fn cancel(&self, id: &str) -> Result<JobRecord, ServiceError> {
        let job = self.job(id)?;
        let cancelled = self.store().cancel(id).map_err(internal)?;
        if !cancelled && (job.state == JobState::Done || self.job(id)?.state == JobState::Done) {
            return Err(ServiceError::Conflict {
                field: "id".into(),
                message: format!(
                    "job {id} is done; DELETE /v1/jobs/{id}?purge=true deletes it and its files"
                ),
            });
        }
        if let Some((running, flag)) = &*self.running.lock().unwrap_or_else(|p| p.into_inner()) {
            if running == id {
                flag.store(true, Ordering::SeqCst);
            }
        }
        self.job(id)
    }

    /// Deletes a finished job (done, failed or cancelled), its records and its files. An active job must
    /// be cancelled first (409).
    pub fn purge(&self, id: &str) -> Result<JobRecord, ServiceError> {
        let job = self.job(id)?;
        if !self.store().delete_job(id).map_err(internal)? {
            return Err(ServiceError::Conflict {
                field: "purge".into(),
                message: format!(
                    "job {id} is {}; cancel it (DELETE without purge) and purge it once it has stopped",
                    job.state.name()
                ),
            });
        }
        let dir = self.job_dir(id);
        crate::util::atomic::remove_path(&dir)
            .map_err(|e| internal(InternalIo::new(dir.display(), e)))?;
        let _ = crate::util::atomic::sync_dir(&self.config.data.join("jobs"));
        Ok(job)
    }

    pub fn shards(&self, id: &str) -> Result<Vec<ShardRecord>, ServiceError> {
        self.job(id)?;
        self.store().shards(id).map_err(internal)
    }

    /// The file of complete shard `n` of job `id`.
    pub fn shard_file(&self, id: &str, n: u64) -> Result<(ShardRecord, PathBuf), ServiceError> {
        let s = self
            .shards(id)?
            .into_iter()
            .find(|s| s.n == n)
            .ok_or_else(|| ServiceError::NotFound(format!("job {id} has no complete shard {n}")))?;
        let path = self.job_dir(id).join(&s.name);
        Ok((s, path))
    }

    /// The shared files of job `id` ([`job_files`]): what exists now, with sizes and sha256.
    pub fn job_files(&self, id: &str) -> Result<Vec<job_files::JobFile>, ServiceError> {
        self.job(id)?;
        let dir = self.job_dir(id);
        if !dir.is_dir() {
            return Ok(Vec::new());
        }
        job_files::list(&dir).map_err(|e| internal(InternalIo::new(dir.display(), e)))
    }

    /// The real path and size of the shared file `path` of job `id`; 404 naming `path` for anything
    /// else.
    pub fn job_file(&self, id: &str, path: &str) -> Result<(PathBuf, u64), ServiceError> {
        self.job(id)?;
        job_files::resolve(&self.job_dir(id), path).map_err(|e| match e {
            job_files::JobFileError::Io(e) => internal(e),
            other => ServiceError::NotFoundField {
                field: "path".into(),
                message: other.to_string(),
            },
        })
    }
}
