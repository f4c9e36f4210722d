//! `/v1/jobs` and `/v1/jobs/{id}`: submit, list, look up, cancel and purge jobs.

use super::blocking;
use crate::server::error::ApiError;
use crate::server::extract::{body_error, query_error, require_media_type};
use crate::server::views::{JobPage, JobView};
use crate::server::AppState;
use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;

pub(in crate::server) async fn create_job(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    require_media_type(&headers, &["application/json"])?;
    let body = body.map_err(body_error)?;
    let service = state.service.clone();
    let job = blocking(move || service.submit(&body)).await?;
    let location = format!("/v1/jobs/{}", job.id);
    let mut r = (StatusCode::CREATED, Json(JobView::new(&job))).into_response();
    if let Ok(v) = HeaderValue::from_str(&location) {
        r.headers_mut().insert(header::LOCATION, v);
    }
    Ok(r)
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(in crate::server) struct Page {
    #[serde(default)]
    after: Option<String>,
    #[serde(default)]
    limit: Option<u32>,
}

pub(in crate::server) async fn list_jobs(
    State(state): State<AppState>,
    page: Result<Query<Page>, QueryRejection>,
) -> Result<Json<JobPage>, ApiError> {
    let Query(page) = page.map_err(query_error)?;
    let limit = page.limit.unwrap_or(50);
    if !(1..=500).contains(&limit) {
        return Err(ApiError::field(
            StatusCode::UNPROCESSABLE_ENTITY,
            "limit",
            format!("must be in [1, 500], got {limit}"),
        ));
    }
    let service = state.service.clone();
    let jobs = blocking(move || {
        let after = match &page.after {
            None => 0,
            Some(id) => service.job(id)?.seq,
        };
        service.jobs(after, limit)
    })
    .await?;
    let next = (jobs.len() == limit as usize)
        .then(|| {
            jobs.last()
                .map(|j| format!("/v1/jobs?after={}&limit={limit}", j.id))
        })
        .flatten();
    Ok(Json(JobPage {
        jobs: jobs.iter().map(JobView::new).collect(),
        next,
    }))
}

pub(in crate::server) async fn get_job(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<JobView>, ApiError> {
    let service = state.service.clone();
    let job = blocking(move || service.job(&id)).await?;
    Ok(Json(JobView::new(&job)))
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(in crate::server) struct DeleteQuery {
    #[serde(default)]
    purge: Option<bool>,
}

/// `DELETE /v1/jobs/{id}`: cancels an active job; `?purge=true` deletes a finished one with its files.
pub(in crate::server) async fn cancel_job(
    State(state): State<AppState>,
    Path(id): Path<String>,
    query: Result<Query<DeleteQuery>, QueryRejection>,
) -> Result<Json<JobView>, ApiError> {
    let Query(q) = query.map_err(query_error)?;
    let service = state.service.clone();
    if q.purge == Some(true) {
        let job = blocking(move || service.purge(&id)).await?;
        let mut v = JobView::new(&job);
        v.purged = Some(true);
        return Ok(Json(v));
    }
    Ok(Json(JobView::new(
        &blocking(move || service.cancel(&id)).await?,
    )))
}
