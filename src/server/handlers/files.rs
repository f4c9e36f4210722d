//! `/v1/jobs/{id}/files`: a job's shared files (`service::job_files`), listed with sizes and sha256,
//! and downloaded (with `Range`).

use super::blocking;
use crate::server::error::ApiError;
use crate::server::stream::stream_file;
use crate::server::views::{JobFileList, JobFileView};
use crate::server::AppState;
use axum::extract::{Path, State};
use axum::http::HeaderMap;
use axum::response::Response;
use axum::Json;

/// `GET /v1/jobs/{id}/files`: the job's shared files (`service::job_files`), with sizes and sha256.
pub(in crate::server) async fn list_job_files(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<JobFileList>, ApiError> {
    let service = state.service.clone();
    let rid = id.clone();
    let files = blocking(move || service.job_files(&rid)).await?;
    Ok(Json(JobFileList {
        files: files.iter().map(|f| JobFileView::new(&id, f)).collect(),
    }))
}

/// `GET /v1/jobs/{id}/files/{path}`: one shared file, streamed, with `Range`.
pub(in crate::server) async fn download_job_file(
    State(state): State<AppState>,
    Path((id, rel)): Path<(String, String)>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let service = state.service.clone();
    let (path, _) = blocking(move || service.job_file(&id, &rel)).await?;
    // One media type for every file (JSON ones included): a download, byte for byte.
    stream_file(&path, None, "application/octet-stream", None, &headers).await
}
