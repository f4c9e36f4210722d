//! The errors of the service: [`ServiceError`] (one kind per HTTP status the server answers with), and
//! an I/O error that keeps its source for the log.

use super::data_lock::DataLockError;
use crate::pipeline::spec::SpecError;
use crate::pipeline::CheckError;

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
    /// Anything else: logged (with its source), answered 500 without details.
    #[error("{0}")]
    Internal(Box<dyn std::error::Error + Send + Sync>),
}

/// An internal error, kept whole for the log.
pub(super) fn internal(e: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> ServiceError {
    ServiceError::Internal(e.into())
}

/// An I/O error and what it happened to (`DATA/jobs/j1: ...`), for [`ServiceError::Internal`].
#[derive(Debug, thiserror::Error)]
#[error("{what}: {source}")]
pub struct InternalIo {
    pub what: String,
    pub source: std::io::Error,
}

impl InternalIo {
    /// `what` is usually a path.
    pub(super) fn new(what: impl std::fmt::Display, source: std::io::Error) -> InternalIo {
        InternalIo {
            what: what.to_string(),
            source,
        }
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

impl From<CheckError> for ServiceError {
    fn from(e: CheckError) -> Self {
        let (field, message) = match e {
            CheckError::Uploads(e) => return ServiceError::Internal(e),
            CheckError::Invalid(e) => return e.into(),
            CheckError::OverLimit(SpecError { path, message }) => {
                return ServiceError::OverLimit {
                    field: path,
                    message,
                }
            }
            CheckError::Forbidden(SpecError { path, message }) => (path, message),
            CheckError::NotFound(SpecError { path, message }) => {
                return ServiceError::NotFoundField {
                    field: path,
                    message,
                }
            }
        };
        ServiceError::Forbidden { field, message }
    }
}
