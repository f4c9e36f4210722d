//! The job service behind `serve` (DESIGN section 10): validates and persists submitted jobs, runs them
//! one at a time on a worker thread (the GPU is one device), records each shard as it completes, and
//! resumes queued and running jobs after a restart (the shards already complete verify and are skipped, so
//! the bytes equal an uninterrupted run). The HTTP layer only translates requests into these calls.

pub mod job_files;
pub mod store;

use crate::dataset::manifest::Manifest;
use crate::pipeline::spec::{
    CameraSpec, JobSpec, ObjectEntry, SpecError, MAX_KEYPOINTS, MIN_KEYPOINTS,
};
use crate::pipeline::{run_valid_job, PipelineError, RunOptions, ValidSpec};
use crate::service::store::{JobRecord, JobState, ShardRecord, StartOutcome, Store};
use crate::util::read_limits::ReadLimits;
use std::path::{Component, Path, PathBuf};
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
    /// Bounds of every reader of uploaded or referenced files (images, meshes).
    pub limits: ReadLimits,
    /// Free bytes the data folder must keep: uploads and new jobs are refused (507) below it.
    pub min_free_bytes: u64,
    /// Most uploads checked at once, and most visibility reports computed at once (429 beyond).
    pub max_concurrent_uploads: usize,
    pub max_concurrent_reports: usize,
}

/// Why a request to the service failed; the HTTP layer maps each kind to a status.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// The spec (or a field of it) is invalid: 422.
    #[error("{field}: {message}")]
    Invalid { field: String, message: String },
    /// Over one of this server's limits that the OpenAPI document states (`--max-images`,
    /// `--max-pixels`): 422 with code `too_large`.
    #[error("{field}: {message}")]
    OverLimit { field: String, message: String },
    /// A path outside the model roots: 403.
    #[error("{field}: {message}")]
    Forbidden { field: String, message: String },
    #[error("{0}")]
    NotFound(String),
    /// A resource a request names (an uploaded object in a spec) does not exist: 404 with the field.
    #[error("{field}: {message}")]
    NotFoundField { field: String, message: String },
    /// The request conflicts with the resource's state (DELETE of a done job without `purge`): 409.
    #[error("{field}: {message}")]
    Conflict { field: String, message: String },
    /// The data folder is below its free-space floor: 507.
    #[error("{0}")]
    InsufficientStorage(String),
    /// Too many uploads or reports at once: 429 with `Retry-After` (seconds).
    #[error("{message}")]
    Busy { message: String, retry_after_s: u64 },
    /// The data folder is held by another server (at start-up only).
    #[error(transparent)]
    DataLock(#[from] DataLockError),
    /// Anything else: logged, answered 500 without details.
    #[error("{0}")]
    Internal(String),
}

fn internal(e: impl std::fmt::Display) -> ServiceError {
    ServiceError::Internal(e.to_string())
}

/// `POST /v1/reports/visibility`: a BOP models folder inside the model roots and the report's parameters.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ReportRequest {
    pub models: PathBuf,
    #[serde(default)]
    pub ids: Option<Vec<u32>>,
    #[serde(default = "default_views")]
    #[schemars(range(min = 1, max = MAX_REPORT_VIEWS))]
    pub views: usize,
    #[serde(default = "default_eps")]
    #[schemars(extend("exclusiveMinimum" = 0.0, "exclusiveMaximum" = 0.1))]
    pub eps: f64,
    #[serde(default = "default_n")]
    #[schemars(range(min = MIN_KEYPOINTS, max = MAX_KEYPOINTS))]
    pub n: usize,
    /// >= 1, capped at n - 1; by default 20, or n - 1 when n is 20 or less.
    #[serde(default)]
    #[schemars(range(min = 1))]
    pub k: Option<usize>,
    #[serde(default = "default_c")]
    #[schemars(extend("exclusiveMinimum" = 0.0, "exclusiveMaximum" = 1.0))]
    pub c: f64,
}

/// Most views of a visibility report.
pub const MAX_REPORT_VIEWS: usize = 64;

fn default_views() -> usize {
    8
}
fn default_eps() -> f64 {
    1e-3
}
fn default_n() -> usize {
    crate::objects::card::CardParams::default().n
}
fn default_c() -> f64 {
    crate::objects::card::CardParams::default().c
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

/// Where a visibility report stands.
#[derive(Debug, Clone, PartialEq)]
pub enum ReportState {
    Running,
    Done,
    /// The computation failed; the message is for the client.
    Failed(String),
}

/// A counter of work in progress with a ceiling; [`Slots::take`] hands out a guard or refuses.
#[derive(Clone)]
struct Slots {
    used: Arc<Mutex<usize>>,
    max: usize,
}

/// A taken slot, given back when dropped (it may move to the thread doing the work).
struct SlotGuard(Slots);

impl Slots {
    fn new(max: usize) -> Slots {
        Slots {
            used: Arc::new(Mutex::new(0)),
            max: max.max(1),
        }
    }

    fn take(&self, what: &str) -> Result<SlotGuard, ServiceError> {
        let mut n = self.used.lock().unwrap_or_else(|p| p.into_inner());
        if *n >= self.max {
            return Err(ServiceError::Busy {
                message: format!("{} {what} are already running; retry shortly", self.max),
                retry_after_s: 2,
            });
        }
        *n += 1;
        Ok(SlotGuard(self.clone()))
    }
}

impl Drop for SlotGuard {
    fn drop(&mut self) {
        let mut n = self.0.used.lock().unwrap_or_else(|p| p.into_inner());
        *n = n.saturating_sub(1);
    }
}

/// Whether `id` has the form of a report id (`r` and 16 hex digits), so it is safe as a folder name.
fn is_report_id(id: &str) -> bool {
    id.len() == 17 && id.starts_with('r') && id[1..].chars().all(|c| c.is_ascii_hexdigit())
}

/// Test hook: a job whose spec has `"seed"` equal to this value panics in the worker (the poison-job
/// test), when the process runs with `VAPO_TEST_PANIC_SEED` set to it.
fn poison_seed() -> Option<u64> {
    std::env::var("VAPO_TEST_PANIC_SEED").ok()?.parse().ok()
}

/// A panic's message.
fn panic_text(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".to_string())
}

impl Service {
    /// Opens `DATA/vapo.sqlite` (creating `DATA`), checking the model roots exist.
    pub fn open(config: ServiceConfig) -> Result<Arc<Service>, ServiceError> {
        std::fs::create_dir_all(config.data.join("jobs"))
            .map_err(|e| internal(format!("{}: {e}", config.data.display())))?;
        let mut canonical_roots = Vec::new();
        for r in &config.model_roots {
            canonical_roots.push(
                r.canonicalize()
                    .map_err(|e| internal(format!("--models-root {}: {e}", r.display())))?,
            );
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

    /// Refuses new work when the data folder has less free space than its floor (507).
    fn check_free_space(&self) -> Result<(), ServiceError> {
        let free = free_bytes(&self.config.data)
            .map_err(|e| internal(format!("{}: statvfs: {e}", self.config.data.display())))?;
        if free < self.config.min_free_bytes {
            return Err(ServiceError::InsufficientStorage(format!(
                "the server's data folder has {} MiB free, below its floor of {} MiB \
                 (--min-free-mb); delete finished jobs (DELETE /v1/jobs/{{id}}?purge=true) or unused \
                 objects",
                free >> 20,
                self.config.min_free_bytes >> 20
            )));
        }
        Ok(())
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

    /// Stores an uploaded object: one file (`name`, bytes) or the members of a tar bundle. Returns the
    /// object's id, its mesh file, and whether it was new.
    pub fn upload_object(
        &self,
        files: Vec<(String, Vec<u8>)>,
    ) -> Result<(String, String, bool), ServiceError> {
        self.check_free_space()?;
        let _slot = self.uploads_running.take("uploads")?;
        let size: u64 = files.iter().map(|f| f.1.len() as u64).sum();
        let n = files.len() as u64;
        let (id, mesh, new) =
            crate::objects::bundle::store_bundle(&self.objects_dir(), &files, &self.config.limits)
                .map_err(|e| ServiceError::Invalid {
                    field: e.file,
                    message: e.message,
                })?;
        self.store()
            .add_object(&id, &mesh, n, size)
            .map_err(internal)?;
        Ok((id, mesh, new))
    }

    /// Starts (or finds) a visibility report (back-face rule vs ray tracing) for a BOP models folder
    /// inside the model roots. The request is validated here (422/403 at once); the computation runs on
    /// its own thread, at most `max_concurrent_reports` at a time (429 beyond). Returns the report's id
    /// (the request's content) and its state.
    pub fn start_visibility_report(
        self: &Arc<Self>,
        body: &[u8],
    ) -> Result<(String, ReportState), ServiceError> {
        let mut req: ReportRequest =
            crate::util::json_request::parse_json_request(body).map_err(|e| {
                ServiceError::Invalid {
                    field: e.path,
                    message: e.message,
                }
            })?;
        let invalid = |field: &str, message: String| ServiceError::Invalid {
            field: field.to_string(),
            message,
        };
        if !(1..=MAX_REPORT_VIEWS).contains(&req.views) {
            return Err(invalid(
                "views",
                format!("must be in [1, {MAX_REPORT_VIEWS}], got {}", req.views),
            ));
        }
        // The canonical request (and so the id) always states k.
        let params = crate::objects::card::CardParams {
            n: req.n,
            k: crate::pipeline::spec::cap_k(req.k, req.n),
            c: req.c,
        };
        req.k = Some(params.k);
        crate::pipeline::spec::check_card_params("", params.n, params.k, params.c).map_err(
            |e| ServiceError::Invalid {
                field: e.path,
                message: e.message,
            },
        )?;
        if !(req.eps > 0.0 && req.eps < 0.1) {
            return Err(invalid(
                "eps",
                format!("must be in (0, 0.1), got {}", req.eps),
            ));
        }
        self.check_path("models", &req.models)?;
        let canonical = serde_json::to_string(&req).map_err(internal)?;
        let id = format!(
            "r{}",
            &crate::objects::source::sha256_hex(canonical.as_bytes())[..16]
        );
        let state = self.report_state(&id);
        if matches!(state, Some(ReportState::Done | ReportState::Running)) {
            return Ok((id, state.expect("matched")));
        }
        self.check_free_space()?;
        // The slot is taken now (saturation is answered at once) and moves to the thread.
        let slot = self.reports_running.take("reports")?;
        self.reports
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .insert(id.clone(), ReportState::Running);
        let me = self.clone();
        let rid = id.clone();
        let spawned = std::thread::Builder::new()
            .name("vapo-report".into())
            .spawn(move || {
                let _slot = slot;
                let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    me.compute_report(&rid, &req, params)
                }));
                let state = match outcome {
                    Ok(Ok(())) => ReportState::Done,
                    Ok(Err(e)) => ReportState::Failed(me.client_text(&e.to_string())),
                    Err(p) => ReportState::Failed(format!("internal error: {}", panic_text(&*p))),
                };
                me.reports
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .insert(rid, state);
            });
        if let Err(e) = spawned {
            self.reports
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .remove(&id);
            return Err(internal(e));
        }
        Ok((id, ReportState::Running))
    }

    /// Computes a validated report into `DATA/reports/{id}` (temporary folder, then rename).
    fn compute_report(
        &self,
        id: &str,
        req: &ReportRequest,
        params: crate::objects::card::CardParams,
    ) -> Result<(), ReportFailure> {
        let dir = self.config.data.join("reports").join(id);
        let tmp = self.config.data.join("reports").join(format!(
            ".{id}.tmp-{}-{:?}",
            std::process::id(),
            std::thread::current().id()
        ));
        let _ = std::fs::remove_dir_all(&tmp);
        let base = self.canonical_roots.first().cloned().unwrap_or_default();
        let opts = crate::report::visibility::VisibilityReportOptions {
            views: req.views,
            eps_fraction: req.eps,
        };
        let result = crate::pipeline::visibility_report::visibility_report(
            &base.join(&req.models),
            req.ids.as_deref(),
            params,
            opts,
            &tmp,
        );
        if let Err(e) = result {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(ReportFailure::Report(e));
        }
        match std::fs::rename(&tmp, &dir) {
            Ok(()) => {
                let _ = crate::util::atomic::sync_dir(&self.config.data.join("reports"));
                Ok(())
            }
            Err(_) if dir.join("report.json").is_file() => {
                let _ = std::fs::remove_dir_all(&tmp);
                Ok(())
            }
            Err(e) => {
                tracing::error!(report_id = %id, path = %dir.display(), error = %e, "storing a report failed");
                Err(ReportFailure::Storing)
            }
        }
    }

    /// The state of report `id`: done (on disk), running or failed (in this process), or unknown.
    pub fn report_state(&self, id: &str) -> Option<ReportState> {
        if !is_report_id(id) {
            return None;
        }
        if self
            .config
            .data
            .join("reports")
            .join(id)
            .join("report.json")
            .is_file()
        {
            return Some(ReportState::Done);
        }
        self.reports
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .get(id)
            .cloned()
    }

    /// A stored report's file: `report.json`, `report.md` or `report.svg`.
    pub fn report_file(&self, id: &str, file: &str) -> Result<Vec<u8>, ServiceError> {
        let path = self.config.data.join("reports").join(id).join(file);
        if !is_report_id(id) || !path.is_file() {
            return Err(ServiceError::NotFound(format!("no report {id}")));
        }
        std::fs::read(&path).map_err(|e| internal(format!("{}: {e}", path.display())))
    }

    /// Where job `id` writes.
    pub fn job_dir(&self, id: &str) -> PathBuf {
        self.config.data.join("jobs").join(id)
    }

    /// Resolves a spec path inside the model roots: no `..`, and after following symlinks still inside.
    fn check_path(&self, field: &str, p: &Path) -> Result<(), ServiceError> {
        let forbidden = |message: String| ServiceError::Forbidden {
            field: field.to_string(),
            message,
        };
        if p.components().any(|c| matches!(c, Component::ParentDir)) {
            return Err(forbidden("'..' is not allowed in paths".into()));
        }
        let Some(base) = self.canonical_roots.first() else {
            return Err(forbidden(
                "this server has no --models-root: only built-in objects are allowed".into(),
            ));
        };
        let full = base.join(p);
        let real = full.canonicalize().map_err(|_| ServiceError::Invalid {
            field: field.to_string(),
            message: format!("{} does not exist in the model roots", p.display()),
        })?;
        if !self.canonical_roots.iter().any(|r| real.starts_with(r)) {
            return Err(forbidden(format!(
                "{} is outside the configured model roots",
                p.display()
            )));
        }
        Ok(())
    }

    /// The mesh paths of a reconstruction set manifest (given relative to the first model root), relative
    /// to that root as well.
    fn recon_set_meshes(&self, set: &Path, field: &str) -> Result<Vec<PathBuf>, ServiceError> {
        let invalid = |message: String| ServiceError::Invalid {
            field: field.to_string(),
            message,
        };
        let base = self
            .canonical_roots
            .first()
            .ok_or_else(|| invalid("no model roots".into()))?;
        let full = base.join(set);
        let bytes = crate::util::bounded_file::read_regular(&full)
            .map_err(|e| invalid(format!("{}: {e}", set.display())))?;
        let raw = crate::objects::recon_set::manifest_meshes(&bytes)
            .map_err(|e| invalid(format!("{}: {}: {}", set.display(), e.path(), e.inner())))?;
        let dir = set.parent().unwrap_or(Path::new(""));
        Ok(raw.iter().map(|m| dir.join(m)).collect())
    }

    fn check_paths(&self, spec: &JobSpec) -> Result<(), ServiceError> {
        for (list, name) in [
            (&spec.objects, "objects"),
            (&spec.distractors, "distractors"),
        ] {
            for (i, o) in list.iter().enumerate() {
                match o {
                    ObjectEntry::Builtin { .. } => {}
                    ObjectEntry::Models { models, .. } => {
                        self.check_path(&format!("{name}[{i}].models"), models)?
                    }
                    ObjectEntry::Mesh { mesh, .. } => {
                        self.check_path(&format!("{name}[{i}].mesh"), mesh)?
                    }
                    ObjectEntry::Recon { recon, .. } => {
                        let field = format!("{name}[{i}].recon");
                        self.check_path(&field, recon)?;
                        // The set's meshes (relative to it, without `..`) must be inside the roots too.
                        for mesh in self.recon_set_meshes(recon, &field)? {
                            self.check_path(&field, &mesh)?;
                        }
                    }
                    ObjectEntry::Uploaded { object, .. } => {
                        if !self.store().has_object(object).map_err(internal)? {
                            return Err(ServiceError::NotFoundField {
                                field: format!("{name}[{i}].object"),
                                message: format!("no uploaded object {object} (POST /v1/objects)"),
                            });
                        }
                    }
                }
            }
        }
        if let CameraSpec::File { file } = &spec.camera {
            self.check_path("camera.file", file)?;
        }
        if let Some(p) = &spec.lights.environment_map {
            if !crate::pipeline::environment_maps::is_bundled(p) {
                self.check_path("lights.environment_map", p)?;
            }
        }
        if let Some(p) = &spec.background.images {
            self.check_path("background.images", p)?;
        }
        if let Some(p) = &spec.materials.textures {
            self.check_path("materials.textures", p)?;
        }
        Ok(())
    }

    /// Deletes an uploaded object that no queued or running job uses, with its files.
    pub fn delete_object(&self, id: &str) -> Result<(), ServiceError> {
        let dir = crate::objects::bundle::stored_mesh_dir(&self.objects_dir(), id)
            .ok_or_else(|| ServiceError::NotFound(format!("no uploaded object {id}")))?;
        let s = self.store();
        if s.object_in_use(id).map_err(internal)? {
            return Err(ServiceError::Conflict {
                field: "id".into(),
                message: format!("object {id} is used by a queued or running job"),
            });
        }
        s.delete_object(id).map_err(internal)?;
        crate::util::atomic::remove_path(&dir)
            .map_err(|e| internal(format!("{}: {e}", dir.display())))?;
        let _ = crate::util::atomic::sync_dir(&self.objects_dir());
        Ok(())
    }

    /// Validates a submitted spec (JSON bytes) once into a [`ValidSpec`] and queues it: the spec's
    /// canonical JSON (what `job.json` and the manifests hash) and what validation resolved.
    pub fn submit(&self, body: &[u8]) -> Result<JobRecord, ServiceError> {
        self.check_free_space()?;
        let spec = JobSpec::parse(body)?;
        let base = self.canonical_roots.first().cloned().unwrap_or_default();
        // Before any file is read: the paths are confined and the server's limits apply (422 with code
        // `too_large`; the OpenAPI document states both).
        let job = ValidSpec::new_checked(spec, &base, |spec| {
            if spec.counts.images > self.config.max_images {
                return Err(ServiceError::OverLimit {
                    field: "counts.images".into(),
                    message: format!(
                        "this server takes at most {} images per job, got {}",
                        self.config.max_images, spec.counts.images
                    ),
                });
            }
            self.check_paths(spec)
        })?;
        let camera = job.camera();
        let pixels = camera.width as u64 * camera.height as u64;
        if pixels > self.config.max_pixels {
            return Err(ServiceError::OverLimit {
                field: "camera".into(),
                message: format!(
                    "images of {}x{} exceed this server's {} pixels",
                    camera.width, camera.height, self.config.max_pixels
                ),
            });
        }
        let plan = job.plan();
        let record = self
            .store()
            .insert_job(
                &job.canonical_json(),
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

    /// Jobs queued or running under schema version 3 have no resolved value: validate them once now
    /// (as submit would), or fail them with the reason.
    fn migrate_unresolved(&self) -> Result<(), ServiceError> {
        let base = self.canonical_roots.first().cloned().unwrap_or_default();
        let store = self.store();
        for job in store.unresolved_jobs().map_err(internal)? {
            let valid =
                JobSpec::parse(job.spec.as_bytes()).and_then(|spec| ValidSpec::new(spec, &base));
            match valid {
                Ok(v) => store.set_resolved(&job.id, &v.resolved_json()),
                Err(e) => {
                    let message = self.client_text(&format!("the job no longer validates: {e}"));
                    tracing::warn!(job_id = %job.id, error = %message, "migrating a queued job");
                    store.fail_active(&job.id, &message)
                }
            }
            .map_err(internal)?;
        }
        Ok(())
    }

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
            .map_err(|e| internal(format!("{}: {e}", dir.display())))?;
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
        job_files::list(&dir).map_err(|e| internal(format!("{}: {e}", dir.display())))
    }

    /// The real path and size of the shared file `path` of job `id`; 404 naming `path` for anything
    /// else.
    pub fn job_file(&self, id: &str, path: &str) -> Result<(PathBuf, u64), ServiceError> {
        self.job(id)?;
        job_files::resolve(&self.job_dir(id), path).map_err(|e| match e {
            job_files::JobFileError::Io(e) => internal(e.to_string()),
            other => ServiceError::NotFoundField {
                field: "path".into(),
                message: other.to_string(),
            },
        })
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

    fn run_one(&self, job: JobRecord) {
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
        let base = self.canonical_roots.first().cloned().unwrap_or_default();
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
            if let Some(name) = m.adapter.get("name").and_then(|v| v.as_str()) {
                let _ = s.set_adapter(id, name);
            }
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
        };
        run_valid_job(&valid, &base, &self.job_dir(id), &opts).map(|s| s.render_seconds)
    }
}

impl From<SpecError> for ServiceError {
    fn from(e: SpecError) -> Self {
        ServiceError::Invalid {
            field: e.path,
            message: e.message,
        }
    }
}

/// Why a report could not be computed (the message a client sees, without server paths).
#[derive(Debug, thiserror::Error)]
enum ReportFailure {
    #[error(transparent)]
    Report(PipelineError),
    #[error("internal error while storing the report")]
    Storing,
}

/// Why `serve` cannot take its data folder.
#[derive(Debug, thiserror::Error)]
pub enum DataLockError {
    #[error("{}: {error}", path.display())]
    Open {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("the data folder {} is in use by another server ({holder}); stop it or give another --data", data.display())]
    InUse { data: PathBuf, holder: String },
    #[error("{}: cannot lock: {error}", path.display())]
    Lock {
        path: PathBuf,
        error: std::io::Error,
    },
}

/// The exclusive lock on a data folder (`DATA/serve.lock`): a second server on the same folder refuses to
/// start and names the holder written in the file.
pub struct DataLock {
    _file: std::fs::File,
}

impl DataLock {
    pub fn acquire(data: &Path) -> Result<DataLock, DataLockError> {
        use std::io::{Read, Seek, Write};
        let path = data.join("serve.lock");
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|error| DataLockError::Open {
                path: path.clone(),
                error,
            })?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = (&file).take(4096).read_to_string(&mut holder);
                return Err(DataLockError::InUse {
                    data: data.to_path_buf(),
                    holder: holder.trim().to_string(),
                });
            }
            Err(std::fs::TryLockError::Error(error)) => {
                return Err(DataLockError::Lock { path, error })
            }
        }
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
        let text = format!("pid {} on {}", std::process::id(), host.trim());
        let _ = file.set_len(0);
        let _ = file.seek(std::io::SeekFrom::Start(0));
        let _ = file.write_all(text.as_bytes());
        let _ = file.sync_data();
        Ok(DataLock { _file: file })
    }
}

/// Free bytes (for unprivileged users) of the file system holding `dir`.
fn free_bytes(dir: &Path) -> std::io::Result<u64> {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(dir.as_os_str().as_bytes())
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: `c` is a NUL-terminated path and `st` a valid out-pointer for the call.
    if unsafe { libc::statvfs(c.as_ptr(), &mut st) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(st.f_bavail as u64 * st.f_frsize as u64)
}
