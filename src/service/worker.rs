//! The worker: runs runnable jobs one at a time in submission order (the GPU is one device), records
//! shards as they complete, and turns a job's end (done, failed, cancelled, stopped by a shutdown) into
//! its state.

use super::store::{JobRecord, JobState, ShardRecord, StartOutcome};
use super::Service;
use crate::dataset::manifest::Manifest;
use crate::pipeline::{run_valid_job, PipelineError, RunOptions, ValidSpec};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Test hook: a job whose spec has `"seed"` equal to this value panics in the worker (the poison-job
/// test), when the process runs with `VAPO_TEST_PANIC_SEED` set to it.
fn poison_seed() -> Option<u64> {
    std::env::var("VAPO_TEST_PANIC_SEED").ok()?.parse().ok()
}

/// A panic's message.
pub(super) fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".to_string())
}

impl Service {
    /// The worker: runs runnable jobs in submission order until [`Service::shutdown`]. A panic inside a
    /// job fails that job (with the panic's message) and the loop goes on.
    pub fn run_worker(self: Arc<Self>) {
        self.worker_alive.store(true, Ordering::SeqCst);
        while !self.stopping.load(Ordering::SeqCst) {
            let next = self.store().next_runnable();
            match next {
                Ok(Some(job)) => self.run_one(job),
                Ok(None) => {
                    let (lock, cv) = &self.wake;
                    let mut woken = lock.lock().unwrap_or_else(|p| p.into_inner());
                    if !*woken {
                        woken = cv
                            .wait_timeout(woken, std::time::Duration::from_secs(1))
                            .unwrap_or_else(|p| p.into_inner())
                            .0;
                    }
                    *woken = false;
                }
                Err(e) => {
                    tracing::error!(error = %e, "job store");
                    std::thread::sleep(std::time::Duration::from_secs(1));
                }
            }
        }
        self.worker_alive.store(false, Ordering::SeqCst);
    }

    /// Records the job the worker runs (with its cancel flag), or that it runs none.
    fn set_running(&self, running: Option<(String, Arc<AtomicBool>)>) {
        *self.running.lock().unwrap_or_else(|p| p.into_inner()) = running;
    }

    pub(super) fn run_one(&self, job: JobRecord) {
        let id = job.id.clone();
        let log_err = |r: Result<(), crate::service::store::StoreError>| {
            if let Err(e) = r {
                tracing::error!(job_id = %id, error = %e, "job store");
            }
        };
        let cancel = Arc::new(AtomicBool::new(false));
        // Registered before the start, so a DELETE from now on reaches the flag or finds the job
        // cancelled in the store (the start is guarded by the state).
        self.set_running(Some((id.clone(), cancel.clone())));
        match self.store().start(&id) {
            Ok(StartOutcome::Started) => {}
            Ok(StartOutcome::NotRunnable) => {
                self.set_running(None);
                return;
            }
            Ok(StartOutcome::FailedAfterCrashes) => {
                tracing::warn!(job_id = %id, "job failed: it ended the process twice without progress");
                self.set_running(None);
                return;
            }
            Err(e) => {
                tracing::error!(job_id = %id, error = %e, "job store");
                self.set_running(None);
                std::thread::sleep(std::time::Duration::from_secs(1));
                return;
            }
        }
        if self.stopping.load(Ordering::SeqCst) {
            cancel.store(true, Ordering::SeqCst);
        }
        tracing::info!(job_id = %id, "job started");
        let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            self.run_spec(&job, &cancel)
        }));
        let result = match run {
            Ok(r) => r.map_err(|e| e.to_string()),
            Err(p) => Err(format!(
                "internal error: the job panicked: {}",
                panic_text(&*p)
            )),
        };
        self.set_running(None);
        let state_now = self.store().job(&id).ok().flatten().map(|j| j.state);
        match result {
            _ if state_now == Some(JobState::Cancelled) => {}
            _ if cancel.load(Ordering::SeqCst) && self.stopping.load(Ordering::SeqCst) => {
                log_err(self.store().requeue(&id))
            }
            Ok(seconds) => {
                log_err(self.store().add_render_seconds(&id, seconds));
                log_err(self.store().finish(&id, JobState::Done, None));
                tracing::info!(job_id = %id, render_seconds = seconds, "job done");
            }
            Err(e) => {
                tracing::warn!(job_id = %id, error = %e, "job failed");
                let e = self.client_text(&e);
                log_err(self.store().finish(&id, JobState::Failed, Some(&e)));
            }
        }
    }

    /// Runs one job's spec into its folder, recording shards as they complete.
    fn run_spec(&self, job: &JobRecord, cancel: &Arc<AtomicBool>) -> Result<f64, PipelineError> {
        let id = &job.id;
        let resolved = job.resolved.as_deref().unwrap_or_default();
        let valid = ValidSpec::from_stored(&job.spec, resolved)?;
        if poison_seed().is_some_and(|s| s == valid.spec().seed) {
            panic!("VAPO_TEST_PANIC_SEED: a poison job (test hook)");
        }
        let base = self.base();
        // The paths were confined at submit; links may have changed since, and a reconstruction set's
        // files must still be those recorded then.
        valid
            .confine_again(&self.rules(&base))
            .map_err(|e| PipelineError::Spec(e.into_spec_error()))?;
        let on_shard = |m: &Manifest| {
            let Some(tar) = m.files.iter().find(|f| f.path == m.tar) else {
                return;
            };
            let record = ShardRecord {
                n: m.shard,
                name: m.tar.clone(),
                size: tar.size,
                sha256: tar.sha256.clone(),
            };
            let s = self.store();
            let _ = s.set_adapter(id, &m.adapter.name);
            if let Err(e) = s.add_shard(id, &record, m.images) {
                tracing::error!(job_id = %id, error = %e, "job store");
            }
        };
        let on_shard_cleared = |n: u64| {
            if let Err(e) = self.store().remove_shard(id, n) {
                tracing::error!(job_id = %id, error = %e, "job store");
            }
        };
        let opts = RunOptions {
            shards: None,
            progress: false,
            cancel: Some(cancel.clone()),
            on_shard: Some(&on_shard),
            on_shard_cleared: Some(&on_shard_cleared),
            uploads: Some(self.objects_dir()),
            on_view: None,
            // The service keeps its outputs in its local data folder.
            store: None,
            worker: None,
        };
        run_valid_job(&valid, &base, &self.job_dir(id), &opts).map(|s| s.render_seconds)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::service::ServiceConfig;
    use std::path::Path;

    /// A reconstruction set (one view) inside a model root: `set/set.json` and `set/view_0.ply` (the
    /// check reads only the manifest; the meshes are recorded, not loaded).
    fn write_set(root: &Path) {
        std::fs::create_dir_all(root.join("set")).unwrap();
        std::fs::write(
            root.join("set/set.json"),
            r#"{"views": [{"mesh": "view_0.ply", "cam_R_m2c": [1,0,0, 0,1,0, 0,0,1]}]}"#,
        )
        .unwrap();
        std::fs::write(root.join("set/view_0.ply"), b"ply\n(the checked mesh)\n").unwrap();
    }

    fn service(dir: &Path) -> Arc<Service> {
        Service::open(ServiceConfig {
            data: dir.join("data"),
            model_roots: vec![dir.join("root")],
            max_images: 100,
            max_pixels: 1 << 22,
            max_path_work: u64::MAX,
            limits: Default::default(),
            min_free_bytes: 0,
            max_concurrent_uploads: 1,
            max_concurrent_reports: 1,
        })
        .unwrap()
    }

    /// Submits a job on the set, changes the set's mesh with `change`, then runs the job through the
    /// worker's own step: returns the job's state and error.
    fn run_after(dir: &Path, change: impl FnOnce(&Path)) -> (JobState, String) {
        let root = dir.join("root");
        write_set(&root);
        let s = service(dir);
        let job = s
            .submit(
                br#"{"objects": [{"recon": "set/set.json", "obj_id": 1}], "counts": {"images": 1},
                     "camera": {"preset": "lm"}}"#,
            )
            .unwrap();
        change(&root.join("set/view_0.ply"));
        let next = s
            .store()
            .next_runnable()
            .unwrap()
            .expect("the job is queued");
        assert_eq!(next.id, job.id);
        s.run_one(next);
        let after = s.job(&job.id).unwrap();
        (after.state, after.error.unwrap_or_default())
    }

    fn temp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("vapo-worker-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_recon_mesh_swapped_for_a_link_outside_the_roots_after_submit_fails_the_job() {
        let dir = temp("swap");
        let outside = dir.join("outside.ply");
        std::fs::write(&outside, b"ply\n(not in the roots)\n").unwrap();
        let (state, error) = run_after(&dir, |mesh| {
            std::fs::remove_file(mesh).unwrap();
            std::os::unix::fs::symlink(&outside, mesh).unwrap();
        });
        assert_eq!(state, JobState::Failed);
        assert_eq!(
            error,
            "objects[0].recon: set/view_0.ply is outside the configured model roots"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_recon_mesh_replaced_inside_the_roots_after_submit_fails_the_job() {
        let dir = temp("replace");
        let (state, error) = run_after(&dir, |mesh| {
            let other = mesh.with_file_name("other.ply");
            std::fs::write(&other, b"ply\n(another mesh)\n").unwrap();
            std::fs::rename(&other, mesh).unwrap();
        });
        assert_eq!(state, JobState::Failed);
        assert!(
            error.starts_with("objects[0].recon: set/view_0.ply changed since the job was checked"),
            "{error}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
