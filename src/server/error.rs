//! The one error type of the HTTP layer: a status and a JSON body `{"code": ..., "error": ..., "field":
//! ...}`; `code` is stable and machine-readable (see [`ApiError::code`]), `error` is for people.
//! Internal errors are answered `{"error": "internal error", "request_id": ...}`; their details travel in
//! a response extension to the request middleware, which logs them with the request id.

use crate::service::ServiceError;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};

/// An error answered to a client.
#[derive(Debug)]
pub struct ApiError {
    pub status: StatusCode,
    pub message: String,
    pub field: Option<String>,
    /// Overrides the code derived from the status.
    pub code: Option<&'static str>,
    /// `Retry-After` seconds (429).
    pub retry_after_s: Option<u64>,
}

/// The details of an internal error, for the log only.
#[derive(Debug, Clone)]
pub struct InternalDetail(pub String);

impl ApiError {
    pub fn new(status: StatusCode, message: impl Into<String>) -> ApiError {
        ApiError {
            status,
            message: message.into(),
            field: None,
            code: None,
            retry_after_s: None,
        }
    }

    pub fn field(status: StatusCode, field: &str, message: impl Into<String>) -> ApiError {
        ApiError {
            status,
            message: message.into(),
            field: Some(field.to_string()),
            code: None,
            retry_after_s: None,
        }
    }

    pub fn with_code(mut self, code: &'static str) -> ApiError {
        self.code = Some(code);
        self
    }

    /// The stable code: the override, else one per status.
    pub fn code(&self) -> &'static str {
        if let Some(c) = self.code {
            return c;
        }
        match self.status {
            StatusCode::BAD_REQUEST => "bad_request",
            StatusCode::UNAUTHORIZED => "unauthorized",
            StatusCode::FORBIDDEN => "forbidden",
            StatusCode::NOT_FOUND => "not_found",
            StatusCode::METHOD_NOT_ALLOWED => "method_not_allowed",
            StatusCode::CONFLICT => "conflict",
            StatusCode::PAYLOAD_TOO_LARGE => "too_large",
            StatusCode::UNSUPPORTED_MEDIA_TYPE => "unsupported_media_type",
            StatusCode::RANGE_NOT_SATISFIABLE => "range_not_satisfiable",
            StatusCode::UNPROCESSABLE_ENTITY => "invalid",
            StatusCode::TOO_MANY_REQUESTS => "busy",
            StatusCode::REQUEST_TIMEOUT => "timeout",
            StatusCode::INSUFFICIENT_STORAGE => "insufficient_storage",
            StatusCode::SERVICE_UNAVAILABLE => "unavailable",
            s if s.is_server_error() => "internal",
            _ => "error",
        }
    }
}

impl From<ServiceError> for ApiError {
    fn from(e: ServiceError) -> ApiError {
        match e {
            ServiceError::Invalid { field, message } => {
                ApiError::field(StatusCode::UNPROCESSABLE_ENTITY, &field, message)
            }
            ServiceError::OverLimit { field, message } => {
                ApiError::field(StatusCode::UNPROCESSABLE_ENTITY, &field, message)
                    .with_code("too_large")
            }
            ServiceError::Forbidden { field, message } => {
                ApiError::field(StatusCode::FORBIDDEN, &field, message)
            }
            ServiceError::NotFound(m) => ApiError::new(StatusCode::NOT_FOUND, m),
            ServiceError::NotFoundField { field, message } => {
                ApiError::field(StatusCode::NOT_FOUND, &field, message)
            }
            ServiceError::Conflict { field, message } => {
                ApiError::field(StatusCode::CONFLICT, &field, message)
            }
            ServiceError::InsufficientStorage(m) => {
                ApiError::new(StatusCode::INSUFFICIENT_STORAGE, m)
            }
            ServiceError::Busy {
                message,
                retry_after_s,
            } => {
                let mut e = ApiError::new(StatusCode::TOO_MANY_REQUESTS, message);
                e.retry_after_s = Some(retry_after_s);
                e
            }
            ServiceError::Internal(m) => {
                ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, m.to_string())
            }
            e @ ServiceError::DataLock(_) => {
                ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string())
            }
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let code = self.code();
        if self.status.is_server_error()
            && self.status != StatusCode::INSUFFICIENT_STORAGE
            && self.status != StatusCode::SERVICE_UNAVAILABLE
        {
            let mut r = (
                self.status,
                axum::Json(serde_json::json!({ "code": code, "error": "internal error" })),
            )
                .into_response();
            r.extensions_mut().insert(InternalDetail(self.message));
            return r;
        }
        let mut body = serde_json::json!({ "code": code, "error": self.message });
        if let Some(f) = self.field {
            body["field"] = serde_json::Value::String(f);
        }
        let mut r = (self.status, axum::Json(body)).into_response();
        if let Some(s) = self.retry_after_s {
            r.headers_mut().insert(
                axum::http::header::RETRY_AFTER,
                axum::http::HeaderValue::from(s),
            );
        }
        r
    }
}
