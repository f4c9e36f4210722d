//! The server's own endpoints: `/healthz` (is the worker running), `/metrics` (Prometheus text) and
//! `/openapi.json` (the document generated at start).

use super::blocking;
use crate::server::error::ApiError;
use crate::server::metrics::exposition;
use crate::server::views::Health;
use crate::server::AppState;
use axum::extract::State;
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;

pub(in crate::server) async fn openapi_document(State(state): State<AppState>) -> Response {
    ([(header::CONTENT_TYPE, "application/json")], state.openapi).into_response()
}

/// 200 while the worker thread runs, else 503 (an atomic flag: no lock, no I/O).
pub(in crate::server) async fn healthz(State(state): State<AppState>) -> Response {
    let alive = state.service.worker_alive();
    let status = if alive {
        StatusCode::OK
    } else {
        StatusCode::SERVICE_UNAVAILABLE
    };
    (status, Json(Health::new(alive))).into_response()
}

pub(in crate::server) async fn metrics(
    State(state): State<AppState>,
) -> Result<Response, ApiError> {
    let service = state.service.clone();
    let m = blocking(move || service.metrics()).await?;
    let s = exposition(m, &state.metrics);
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], s).into_response())
}
