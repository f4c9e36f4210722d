//! `/v1/reports`: visibility reports, started off the request path and read as JSON, Markdown or SVG.

use super::blocking;
use crate::server::error::ApiError;
use crate::server::extract::{body_error, query_error, require_media_type};
use crate::server::views::ReportView;
use crate::server::AppState;
use crate::service::{ReportState, ServiceError};
use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;

/// `POST /v1/reports/visibility`: 202 with the report's id and a `Location` (the computation runs off
/// the request path), or 200 when the same report is already done.
pub(in crate::server) async fn create_report(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    require_media_type(&headers, &["application/json"])?;
    let body = body.map_err(body_error)?;
    let service = state.service.clone();
    let (id, report) = blocking(move || service.start_visibility_report(&body)).await?;
    let status = match report {
        ReportState::Done => StatusCode::OK,
        _ => StatusCode::ACCEPTED,
    };
    let mut r = (status, Json(ReportView::new(&id, &report))).into_response();
    if let Ok(v) = HeaderValue::from_str(&format!("/v1/reports/{id}")) {
        r.headers_mut().insert(header::LOCATION, v);
    }
    Ok(r)
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(in crate::server) struct ReportQuery {
    #[serde(default)]
    format: Option<String>,
}

pub(in crate::server) async fn get_report(
    State(state): State<AppState>,
    Path(id): Path<String>,
    query: Result<Query<ReportQuery>, QueryRejection>,
) -> Result<Response, ApiError> {
    let Query(q) = query.map_err(query_error)?;
    let (file, content_type) = match q.format.as_deref().unwrap_or("json") {
        "json" => ("report.json", "application/json"),
        "md" | "markdown" => ("report.md", "text/markdown; charset=utf-8"),
        "svg" => ("report.svg", "image/svg+xml"),
        other => {
            return Err(ApiError::field(
                StatusCode::UNPROCESSABLE_ENTITY,
                "format",
                format!("must be json, md or svg, got {other}"),
            ))
        }
    };
    let service = state.service.clone();
    let rid = id.clone();
    let report = blocking(move || Ok::<_, ServiceError>(service.report_state(&rid))).await?;
    match report {
        None => {
            return Err(ApiError::new(
                StatusCode::NOT_FOUND,
                format!("no report {id}"),
            ))
        }
        Some(ReportState::Done) => {}
        Some(other @ ReportState::Running) => {
            return Ok((StatusCode::ACCEPTED, Json(ReportView::new(&id, &other))).into_response())
        }
        Some(ReportState::Failed(e)) => {
            return Err(
                ApiError::field(StatusCode::UNPROCESSABLE_ENTITY, "models", e)
                    .with_code("report_failed"),
            )
        }
    }
    let service = state.service.clone();
    let bytes = blocking(move || service.report_file(&id, file)).await?;
    Ok(([(header::CONTENT_TYPE, content_type)], bytes).into_response())
}
