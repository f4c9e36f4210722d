//! Visibility reports (`POST /v1/reports/visibility`): the request, its check, the computation on its
//! own thread (at most `max_concurrent_reports` at once) and the stored reports.

use super::error::{internal, InternalIo};
use super::worker::panic_text;
use super::{Service, ServiceError};
use crate::pipeline::spec::{MAX_KEYPOINTS, MIN_KEYPOINTS};
use crate::pipeline::PipelineError;
use std::path::PathBuf;
use std::sync::Arc;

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

/// Where a visibility report stands.
#[derive(Debug, Clone, PartialEq)]
pub enum ReportState {
    Running,
    Done,
    /// The computation failed; the message is for the client.
    Failed(String),
}

/// Whether `id` has the form of a report id (`r` and 16 hex digits), so it is safe as a folder name.
fn is_report_id(id: &str) -> bool {
    id.len() == 17 && id.starts_with('r') && id[1..].chars().all(|c| c.is_ascii_hexdigit())
}

/// Why a report could not be computed (the message a client sees, without server paths).
#[derive(Debug, thiserror::Error)]
enum ReportFailure {
    #[error(transparent)]
    Report(PipelineError),
    #[error("internal error while storing the report")]
    Storing,
}

impl Service {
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
        let base = self.base();
        self.rules(&base).confine("models", &req.models)?;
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
        let base = self.base();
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
        std::fs::read(&path).map_err(|e| internal(InternalIo::new(path.display(), e)))
    }
}
