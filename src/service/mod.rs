//! The job service behind `serve` (DESIGN section 10): validates and persists submitted jobs, runs them
//! one at a time on a worker thread (the GPU is one device), records each shard as it completes, and
//! resumes queued and running jobs after a restart (the shards already complete verify and are skipped, so
//! the bytes equal an uninterrupted run). The HTTP layer only translates requests into these calls.

mod admission;
mod data_lock;
mod error;
mod free_space;
pub(crate) mod job_files;
mod jobs;
mod objects;
mod reports;
mod slots;
pub mod store;
mod worker;

pub use data_lock::{DataLock, DataLockError};
pub use error::{InternalIo, ServiceError};
pub use reports::{ReportRequest, ReportState, MAX_REPORT_VIEWS};

use crate::service::store::{JobState, Store};
use crate::util::read_limits::ReadLimits;
use error::internal;
use slots::Slots;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};

/// Limits and roots of a service.
#[derive(Debug, Clone)]
pub struct ServiceConfig {
    /// Database and job outputs.
    pub data: PathBuf,
    /// The only folders a spec's paths may point into; relative paths resolve against the first.
    pub model_roots: Vec<PathBuf>,
    /// Most images one job may ask for.
    pub max_images: u64,
    /// Largest image (width x height) a job may ask for.
    pub max_pixels: u64,
    /// Most path-traced work per image a job may ask for: `render.samples` x width x height.
    pub max_path_work: u64,
    /// Bounds of every reader of uploaded or referenced files (images, meshes).
    pub limits: ReadLimits,
    /// Free bytes the data folder must keep: uploads and new jobs are refused (507) below it.
    pub min_free_bytes: u64,
    /// Most uploads checked at once, and most visibility reports computed at once (429 beyond).
    pub max_concurrent_uploads: usize,
    pub max_concurrent_reports: usize,
}

/// The service's counters for `/metrics`.
pub struct ServiceMetrics {
    pub jobs_by_state: Vec<(JobState, u64)>,
    pub images_rendered: u64,
    pub render_seconds: f64,
}

/// The service: the store, the roots, and the worker's wake-up, cancel and shutdown signals.
pub struct Service {
    config: ServiceConfig,
    canonical_roots: Vec<PathBuf>,
    store: Mutex<Store>,
    wake: (Mutex<bool>, Condvar),
    running: Mutex<Option<(String, Arc<AtomicBool>)>>,
    /// Set by [`Service::shutdown`]: the worker stops the running job at its next image and exits.
    stopping: AtomicBool,
    /// True while the worker thread is in its loop (`/healthz` answers 503 otherwise).
    worker_alive: AtomicBool,
    /// The exclusive lock on `DATA/serve.lock`, held for the service's life.
    _lock: DataLock,
    uploads_running: Slots,
    reports_running: Slots,
    /// Reports being computed or failed in this process (done ones are on disk).
    reports: Mutex<std::collections::HashMap<String, ReportState>>,
}

impl Service {
    /// Opens `DATA/vapo.sqlite` (creating `DATA`), checking the model roots exist.
    pub fn open(config: ServiceConfig) -> Result<Arc<Service>, ServiceError> {
        std::fs::create_dir_all(config.data.join("jobs"))
            .map_err(|e| internal(InternalIo::new(config.data.display(), e)))?;
        let mut canonical_roots = Vec::new();
        for r in &config.model_roots {
            canonical_roots.push(r.canonicalize().map_err(|e| {
                internal(InternalIo::new(format!("--models-root {}", r.display()), e))
            })?);
        }
        let lock = DataLock::acquire(&config.data)?;
        let (config_uploads, config_reports) =
            (config.max_concurrent_uploads, config.max_concurrent_reports);
        let store = Store::open(&config.data.join("vapo.sqlite")).map_err(internal)?;
        let service = Arc::new(Service {
            config,
            canonical_roots,
            store: Mutex::new(store),
            wake: (Mutex::new(false), Condvar::new()),
            running: Mutex::new(None),
            stopping: AtomicBool::new(false),
            worker_alive: AtomicBool::new(false),
            _lock: lock,
            uploads_running: Slots::new(config_uploads),
            reports_running: Slots::new(config_reports),
            reports: Mutex::new(Default::default()),
        });
        service.migrate_unresolved()?;
        Ok(service)
    }

    /// Whether the worker thread is running its loop.
    pub fn worker_alive(&self) -> bool {
        self.worker_alive.load(Ordering::SeqCst)
    }

    /// Asks the worker to stop: the running job stops at its next image and goes back to the queue (a
    /// graceful shutdown is not an attempt), then the worker returns.
    pub fn shutdown(&self) {
        self.stopping.store(true, Ordering::SeqCst);
        if let Some((_, flag)) = &*self.running.lock().unwrap_or_else(|p| p.into_inner()) {
            flag.store(true, Ordering::SeqCst);
        }
        let (lock, cv) = &self.wake;
        *lock.lock().unwrap_or_else(|p| p.into_inner()) = true;
        cv.notify_all();
    }

    fn store(&self) -> std::sync::MutexGuard<'_, Store> {
        self.store.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Test hook: holds the store's and the reports' locks on the calling thread for `d`, after sending
    /// on `locked` (the server's test that no handler waits for them on an async thread).
    #[cfg(test)]
    pub(crate) fn hold_locks_for(
        &self,
        d: std::time::Duration,
        locked: std::sync::mpsc::Sender<()>,
    ) {
        let _store = self.store();
        let _reports = self.reports.lock().unwrap_or_else(|p| p.into_inner());
        let _ = locked.send(());
        std::thread::sleep(d);
    }

    /// A message for a client: paths relative to the data folder and model roots, not the server's.
    fn client_text(&self, message: &str) -> String {
        let mut m = message.replace(&format!("{}/", self.config.data.display()), "");
        for r in &self.canonical_roots {
            m = m.replace(&format!("{}/", r.display()), "");
        }
        m
    }

    /// Where uploaded objects live.
    pub fn objects_dir(&self) -> PathBuf {
        self.config.data.join("objects")
    }

    /// Where job `id` writes.
    pub fn job_dir(&self, id: &str) -> PathBuf {
        self.config.data.join("jobs").join(id)
    }

    /// The folder relative spec paths resolve against: the first model root.
    fn base(&self) -> PathBuf {
        self.canonical_roots.first().cloned().unwrap_or_default()
    }

    /// Jobs per state, images rendered and render seconds, for `/metrics`.
    pub fn metrics(&self) -> Result<ServiceMetrics, ServiceError> {
        let s = self.store();
        let jobs_by_state = s.counts_by_state().map_err(internal)?;
        let (images_rendered, render_seconds) = s.totals().map_err(internal)?;
        Ok(ServiceMetrics {
            jobs_by_state,
            images_rendered,
            render_seconds,
        })
    }
}
