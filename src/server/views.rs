//! The bodies the HTTP API answers, as types: a job, a page of jobs, the shard and file listings, an
//! uploaded object, a report's state and `/healthz` (the error body is [`super::error::ErrorBody`]).
//! Handlers serialise them, clients and tests read them back as the same types, and the OpenAPI
//! document's response schemas are generated from them ([`super::openapi`]).
//!
//! Fields are declared in the alphabetical order of their JSON names, so the bytes are those the API
//! has always answered (its bodies were `serde_json` maps, which sort their keys). A field that is
//! `null` when empty is always present; one that is absent when empty says `skip_serializing_if`.

use crate::service::job_files::JobFile;
use crate::service::store::{JobRecord, JobState as StoredJobState, ShardRecord};
use crate::service::ReportState as ServiceReportState;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// A job: its state, progress and links.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(rename = "Job")]
pub struct JobView {
    /// The GPU adapter the job rendered on; `null` before it runs.
    pub adapter: Option<String>,
    pub created_unix: i64,
    /// Why the job failed; `null` unless it did.
    pub error: Option<String>,
    pub id: String,
    pub images_done: u64,
    pub images_total: u64,
    pub links: JobLinks,
    /// `true` in the answer to `DELETE /v1/jobs/{id}?purge=true` (the job and its files are deleted);
    /// absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(with = "bool")]
    pub purged: Option<bool>,
    pub shards_done: u64,
    pub shards_total: u64,
    pub state: JobState,
    pub updated_unix: i64,
}

/// Where a job's parts are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(inline)]
pub struct JobLinks {
    pub files: String,
    #[serde(rename = "self")]
    pub self_: String,
    pub shards: String,
}

/// A job's state as the API names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
#[schemars(inline)]
pub enum JobState {
    Queued,
    Running,
    Done,
    Failed,
    Cancelled,
}

impl From<StoredJobState> for JobState {
    fn from(s: StoredJobState) -> JobState {
        match s {
            StoredJobState::Queued => JobState::Queued,
            StoredJobState::Running => JobState::Running,
            StoredJobState::Done => JobState::Done,
            StoredJobState::Failed => JobState::Failed,
            StoredJobState::Cancelled => JobState::Cancelled,
        }
    }
}

impl JobView {
    /// The view of a stored job (not purged).
    pub fn new(j: &JobRecord) -> JobView {
        JobView {
            adapter: j.adapter.clone(),
            created_unix: j.created_unix,
            error: j.error.clone(),
            id: j.id.clone(),
            images_done: j.images_done,
            images_total: j.images_total,
            links: JobLinks {
                files: format!("/v1/jobs/{}/files", j.id),
                self_: format!("/v1/jobs/{}", j.id),
                shards: format!("/v1/jobs/{}/shards", j.id),
            },
            purged: None,
            shards_done: j.shards_done,
            shards_total: j.shards_total,
            state: j.state.into(),
            updated_unix: j.updated_unix,
        }
    }
}

/// A page of jobs in submission order (`GET /v1/jobs`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct JobPage {
    pub jobs: Vec<JobView>,
    /// The next page, or `null` after the last.
    pub next: Option<String>,
}

/// One complete shard of a job.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[schemars(rename = "Shard")]
pub struct ShardView {
    pub n: u64,
    pub name: String,
    #[schemars(regex(pattern = r"^[0-9a-f]{64}$"))]
    pub sha256: String,
    pub size: u64,
    pub url: String,
}

impl ShardView {
    /// The view of shard `s` of job `job`.
    pub fn new(job: &str, s: &ShardRecord) -> ShardView {
        ShardView {
            n: s.n,
            name: s.name.clone(),
            sha256: s.sha256.clone(),
            size: s.size,
            url: format!("/v1/jobs/{job}/shards/{}", s.n),
        }
    }
}

/// A job's complete shards (`GET /v1/jobs/{id}/shards`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct ShardList {
    pub shards: Vec<ShardView>,
}

/// One shared file of a job.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[schemars(rename = "JobFile")]
pub struct JobFileView {
    /// Relative to the job's folder.
    #[schemars(
        description = "relative to the job's folder: job.json, camera.json, key_to_shard.json, \
                              models/..., models_kp/..., manifests/..."
    )]
    pub path: String,
    #[schemars(regex(pattern = r"^[0-9a-f]{64}$"))]
    pub sha256: String,
    pub size: u64,
    pub url: String,
}

impl JobFileView {
    /// The view of file `f` of job `job`.
    pub fn new(job: &str, f: &JobFile) -> JobFileView {
        JobFileView {
            path: f.path.clone(),
            sha256: f.sha256.clone(),
            size: f.size,
            url: format!("/v1/jobs/{job}/files/{}", f.path),
        }
    }
}

/// A job's shared files (`GET /v1/jobs/{id}/files`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct JobFileList {
    pub files: Vec<JobFileView>,
}

/// An uploaded object (`POST /v1/objects`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[schemars(rename = "Object")]
pub struct ObjectView {
    #[schemars(regex(pattern = r"^o[0-9a-f]{16}$"))]
    pub id: String,
    /// The mesh file of the object's folder.
    pub mesh: String,
    /// how a job spec names it: {"object": id, "obj_id": N}
    #[serde(rename = "use")]
    pub usage: ObjectUse,
}

/// The object entry of a job spec that names an uploaded object.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[schemars(inline)]
pub struct ObjectUse {
    pub obj_id: u32,
    pub object: String,
}

impl ObjectView {
    /// The view of object `id` whose mesh is `mesh`; a spec names it with `obj_id` 1.
    pub fn new(id: String, mesh: String) -> ObjectView {
        ObjectView {
            usage: ObjectUse {
                obj_id: 1,
                object: id.clone(),
            },
            id,
            mesh,
        }
    }
}

/// The answer to `DELETE /v1/objects/{id}`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct ObjectDeleted {
    pub deleted: bool,
    pub id: String,
}

/// Where a visibility report stands, and where its renderings are.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[schemars(rename = "ReportState")]
pub struct ReportView {
    /// Why the report failed; `null` unless it did.
    pub error: Option<String>,
    pub id: String,
    pub links: ReportLinks,
    pub state: ReportStateName,
}

/// Where a report and its renderings are.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[schemars(inline)]
pub struct ReportLinks {
    pub json: String,
    pub markdown: String,
    #[serde(rename = "self")]
    pub self_: String,
    pub svg: String,
}

/// A report's state as the API names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
#[schemars(inline)]
pub enum ReportStateName {
    Running,
    Done,
    Failed,
}

impl ReportView {
    /// The view of report `id` in `state`.
    pub fn new(id: &str, state: &ServiceReportState) -> ReportView {
        let (state, error) = match state {
            ServiceReportState::Running => (ReportStateName::Running, None),
            ServiceReportState::Done => (ReportStateName::Done, None),
            ServiceReportState::Failed(e) => (ReportStateName::Failed, Some(e.clone())),
        };
        ReportView {
            error,
            id: id.to_string(),
            links: ReportLinks {
                json: format!("/v1/reports/{id}?format=json"),
                markdown: format!("/v1/reports/{id}?format=md"),
                self_: format!("/v1/reports/{id}"),
                svg: format!("/v1/reports/{id}?format=svg"),
            },
            state,
        }
    }
}

/// `/healthz`: 200 while the worker thread runs, 503 with `unavailable` and `stopped` when it does not.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct Health {
    pub status: HealthStatus,
    pub worker: WorkerState,
}

/// Whether the service can run jobs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
#[schemars(inline)]
pub enum HealthStatus {
    Ok,
    Unavailable,
}

/// Whether the worker thread is in its loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
#[schemars(inline)]
pub enum WorkerState {
    Running,
    Stopped,
}

impl Health {
    /// The answer for a worker that is (`true`) or is not running.
    pub fn new(worker_alive: bool) -> Health {
        if worker_alive {
            Health {
                status: HealthStatus::Ok,
                worker: WorkerState::Running,
            }
        } else {
            Health {
                status: HealthStatus::Unavailable,
                worker: WorkerState::Stopped,
            }
        }
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// A job as the store holds it.
    pub(in crate::server) fn job_record() -> JobRecord {
        JobRecord {
            id: "j1".into(),
            seq: 1,
            spec: String::new(),
            resolved: None,
            state: StoredJobState::Running,
            images_total: 10,
            images_done: 3,
            shards_total: 2,
            shards_done: 1,
            adapter: None,
            error: None,
            render_seconds: 0.5,
            created_unix: 100,
            updated_unix: 200,
        }
    }

    /// Views of each type, as their schema's name, their bytes (checked to read back as the same view),
    /// and the bytes the API answered before the views.
    pub(in crate::server) fn examples() -> Vec<(&'static str, String, &'static str)> {
        let j = job_record();
        let mut purged = JobView::new(&JobRecord {
            adapter: Some("llvmpipe".into()),
            error: Some("boom".into()),
            state: StoredJobState::Failed,
            ..j.clone()
        });
        purged.purged = Some(true);
        let shard = ShardRecord {
            n: 0,
            name: "shard-000000.tar".into(),
            size: 10240,
            sha256: "ab".repeat(32),
        };
        let file = JobFile {
            path: "models_kp/obj_000001.npz".into(),
            size: 7,
            sha256: "cd".repeat(32),
        };
        vec![
            (
                "Job",
                text(&JobView::new(&j)),
                r#"{"adapter":null,"created_unix":100,"error":null,"id":"j1","images_done":3,"images_total":10,"links":{"files":"/v1/jobs/j1/files","self":"/v1/jobs/j1","shards":"/v1/jobs/j1/shards"},"shards_done":1,"shards_total":2,"state":"running","updated_unix":200}"#,
            ),
            (
                "Job",
                text(&purged),
                r#"{"adapter":"llvmpipe","created_unix":100,"error":"boom","id":"j1","images_done":3,"images_total":10,"links":{"files":"/v1/jobs/j1/files","self":"/v1/jobs/j1","shards":"/v1/jobs/j1/shards"},"purged":true,"shards_done":1,"shards_total":2,"state":"failed","updated_unix":200}"#,
            ),
            (
                "JobPage",
                text(&JobPage {
                    jobs: vec![],
                    next: None,
                }),
                r#"{"jobs":[],"next":null}"#,
            ),
            (
                "JobPage",
                text(&JobPage {
                    jobs: vec![JobView::new(&j)],
                    next: Some("/v1/jobs?after=j1&limit=1".into()),
                }),
                r#"{"jobs":[{"adapter":null,"created_unix":100,"error":null,"id":"j1","images_done":3,"images_total":10,"links":{"files":"/v1/jobs/j1/files","self":"/v1/jobs/j1","shards":"/v1/jobs/j1/shards"},"shards_done":1,"shards_total":2,"state":"running","updated_unix":200}],"next":"/v1/jobs?after=j1&limit=1"}"#,
            ),
            (
                "ShardList",
                text(&ShardList {
                    shards: vec![ShardView::new("j1", &shard)],
                }),
                concat!(
                    r#"{"shards":[{"n":0,"name":"shard-000000.tar","sha256":"#,
                    r#""abababababababababababababababababababababababababababababababab","#,
                    r#""size":10240,"url":"/v1/jobs/j1/shards/0"}]}"#
                ),
            ),
            (
                "JobFileList",
                text(&JobFileList {
                    files: vec![JobFileView::new("j1", &file)],
                }),
                concat!(
                    r#"{"files":[{"path":"models_kp/obj_000001.npz","sha256":"#,
                    r#""cdcdcdcdcdcdcdcdcdcdcdcdcdcdcdcdcdcdcdcdcdcdcdcdcdcdcdcdcdcdcdcd","#,
                    r#""size":7,"url":"/v1/jobs/j1/files/models_kp/obj_000001.npz"}]}"#
                ),
            ),
            (
                "Object",
                text(&ObjectView::new(
                    "o0123456789abcdef".into(),
                    "mesh.ply".into(),
                )),
                r#"{"id":"o0123456789abcdef","mesh":"mesh.ply","use":{"obj_id":1,"object":"o0123456789abcdef"}}"#,
            ),
            (
                "ObjectDeleted",
                text(&ObjectDeleted {
                    deleted: true,
                    id: "o0123456789abcdef".into(),
                }),
                r#"{"deleted":true,"id":"o0123456789abcdef"}"#,
            ),
            (
                "ReportState",
                text(&ReportView::new(
                    "r0123456789abcdef",
                    &ServiceReportState::Running,
                )),
                r#"{"error":null,"id":"r0123456789abcdef","links":{"json":"/v1/reports/r0123456789abcdef?format=json","markdown":"/v1/reports/r0123456789abcdef?format=md","self":"/v1/reports/r0123456789abcdef","svg":"/v1/reports/r0123456789abcdef?format=svg"},"state":"running"}"#,
            ),
            (
                "ReportState",
                text(&ReportView::new(
                    "r0123456789abcdef",
                    &ServiceReportState::Failed("bad".into()),
                )),
                r#"{"error":"bad","id":"r0123456789abcdef","links":{"json":"/v1/reports/r0123456789abcdef?format=json","markdown":"/v1/reports/r0123456789abcdef?format=md","self":"/v1/reports/r0123456789abcdef","svg":"/v1/reports/r0123456789abcdef?format=svg"},"state":"failed"}"#,
            ),
            (
                "Health",
                text(&Health::new(true)),
                r#"{"status":"ok","worker":"running"}"#,
            ),
            (
                "Health",
                text(&Health::new(false)),
                r#"{"status":"unavailable","worker":"stopped"}"#,
            ),
        ]
    }

    /// `view` serialised, checked to read back as the same view.
    fn text<T>(view: &T) -> String
    where
        T: Serialize + serde::de::DeserializeOwned + PartialEq + std::fmt::Debug,
    {
        let text = serde_json::to_string(view).unwrap();
        assert_eq!(&serde_json::from_str::<T>(&text).unwrap(), view, "{text}");
        text
    }

    #[test]
    fn views_write_the_bytes_the_api_always_answered_and_read_back_as_themselves() {
        for (name, text, want) in examples() {
            assert_eq!(text, want, "{name}");
        }
    }
}
