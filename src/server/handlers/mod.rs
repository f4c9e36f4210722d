//! The handlers, one file per resource: jobs, their shards and shared files, uploaded objects,
//! visibility reports, and the server's own endpoints (`/healthz`, `/metrics`, `/openapi.json`). Each
//! checks the request's shape, calls [`crate::service::Service`] off the async threads ([`blocking`]),
//! and answers a view ([`super::views`]).

pub(super) mod files;
pub(super) mod jobs;
pub(super) mod objects;
pub(super) mod reports;
pub(super) mod shards;
pub(super) mod status;

use super::error::ApiError;
use axum::http::StatusCode;

/// Runs `f` off the async threads, on tokio's blocking pool: every call into the service goes through
/// here (the job store is SQLite behind a mutex; files, mesh loading and reports are blocking I/O).
async fn blocking<T: Send + 'static, E: Send + 'static>(
    f: impl FnOnce() -> Result<T, E> + Send + 'static,
) -> Result<T, ApiError>
where
    ApiError: From<E>,
{
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?
        .map_err(ApiError::from)
}

#[cfg(test)]
mod tests;
