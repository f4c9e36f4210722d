//! `serve`: the HTTP job API (DESIGN section 10), axum on tokio. It holds no business logic: each handler
//! validates the request's shape, calls [`crate::service::Service`] off the async threads, and answers
//! a typed view ([`views`]). Every request gets an `x-request-id`; a middleware checks the bearer token,
//! measures latency for `/metrics`, and logs internal errors with the request id (clients only see
//! "internal error").

mod auth;
pub(crate) mod error;
mod extract;
mod handlers;
pub(crate) mod listen;
mod metrics;
mod middleware;
pub(crate) mod openapi;
pub(crate) mod range;
mod stream;
pub mod views;

pub use metrics::HttpMetrics;

use crate::service::Service;
use axum::body::Bytes;
use axum::extract::DefaultBodyLimit;
use axum::http::StatusCode;
use axum::routing::{delete, get, post};
use axum::Router;
use error::ApiError;
use handlers::{files, jobs, objects, reports, shards, status};
use std::sync::Arc;

/// What the handlers share.
#[derive(Clone)]
pub struct AppState {
    pub service: Arc<Service>,
    /// Accepted bearer tokens; empty = no authentication (loopback only, checked at start, and then
    /// every request's `Host` must be a loopback name: no DNS rebinding).
    pub tokens: Arc<Vec<String>>,
    pub metrics: Arc<HttpMetrics>,
    /// The OpenAPI document ([`openapi::document`]), generated at start; served without a copy.
    pub openapi: Bytes,
}

/// The API's router; `body_limit` bounds request bodies and `upload_limit` object uploads (413 beyond).
pub fn router(state: AppState, body_limit: usize, upload_limit: usize) -> Router {
    Router::new()
        .route(
            "/v1/objects",
            post(objects::upload_object).layer(DefaultBodyLimit::max(upload_limit)),
        )
        .route("/v1/objects/{id}", delete(objects::delete_object))
        .route("/v1/jobs", get(jobs::list_jobs).post(jobs::create_job))
        .route("/v1/reports/visibility", post(reports::create_report))
        .route("/v1/reports/{id}", get(reports::get_report))
        .route("/v1/jobs/{id}", get(jobs::get_job).delete(jobs::cancel_job))
        .route("/v1/jobs/{id}/shards", get(shards::list_shards))
        .route("/v1/jobs/{id}/shards/{n}", get(shards::download_shard))
        .route("/v1/jobs/{id}/files", get(files::list_job_files))
        .route("/v1/jobs/{id}/files/{*path}", get(files::download_job_file))
        .route("/healthz", get(status::healthz))
        .route("/metrics", get(status::metrics))
        .route("/openapi.json", get(status::openapi_document))
        .fallback(|| async { ApiError::new(StatusCode::NOT_FOUND, "no such endpoint") })
        .layer(DefaultBodyLimit::max(body_limit))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            middleware::around_request,
        ))
        .with_state(state)
}
