//! What the store records: jobs ([`JobRecord`], [`JobState`]), complete shards ([`ShardRecord`]), and
//! what [`super::Store::start`] decides for a job the worker picks up ([`StartOutcome`]).

/// Consecutive runs that ended the process without completing a shard after which a job is failed.
pub const MAX_CRASHED_ATTEMPTS: i64 = 2;

/// What [`super::Store::start`] decided for a job picked up by the worker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StartOutcome {
    /// The job is now running.
    Started,
    /// The job was cancelled meanwhile (or is no longer runnable): do not run it.
    NotRunnable,
    /// Its last runs ended the process without progress [`MAX_CRASHED_ATTEMPTS`] times: now failed.
    FailedAfterCrashes,
}

/// A job's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum JobState {
    Queued,
    Running,
    Done,
    Failed,
    Cancelled,
}

impl JobState {
    pub const ALL: [JobState; 5] = [
        JobState::Queued,
        JobState::Running,
        JobState::Done,
        JobState::Failed,
        JobState::Cancelled,
    ];

    pub fn name(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Done => "done",
            JobState::Failed => "failed",
            JobState::Cancelled => "cancelled",
        }
    }

    pub(super) fn parse(s: &str) -> JobState {
        JobState::ALL
            .into_iter()
            .find(|x| x.name() == s)
            .unwrap_or(JobState::Failed)
    }

    /// Whether the job can still change.
    pub fn is_active(self) -> bool {
        matches!(self, JobState::Queued | JobState::Running)
    }
}

/// One job as stored.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct JobRecord {
    pub id: String,
    #[serde(skip)]
    pub seq: i64,
    #[serde(skip)]
    pub spec: String,
    /// What validation resolved ([`crate::pipeline::ValidSpec::resolved_json`]); `None` for a job queued
    /// by an earlier schema and not yet migrated.
    #[serde(skip)]
    pub resolved: Option<String>,
    pub state: JobState,
    pub images_total: u64,
    pub images_done: u64,
    pub shards_total: u64,
    pub shards_done: u64,
    pub adapter: Option<String>,
    pub error: Option<String>,
    pub render_seconds: f64,
    pub created_unix: i64,
    pub updated_unix: i64,
}

/// One complete shard as stored.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct ShardRecord {
    pub n: u64,
    pub name: String,
    pub size: u64,
    pub sha256: String,
}
