//! The one error type of the HTTP layer: a status and a JSON body `{"error": ..., "field": ...}`.
//! Internal errors are answered `{"error": "internal error", "request_id": ...}`; their details travel in
//! a response extension to the request middleware, which logs them with the request id.

use crate::jobs::service::ServiceError;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};

/// An error answered to a client.
#[derive(Debug)]
pub struct ApiError {
    pub status: StatusCode,
    pub message: String,
    pub field: Option<String>,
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
        }
    }

    pub fn field(status: StatusCode, field: &str, message: impl Into<String>) -> ApiError {
        ApiError {
            status,
            message: message.into(),
            field: Some(field.to_string()),
        }
    }
}

impl From<ServiceError> for ApiError {
    fn from(e: ServiceError) -> ApiError {
        match e {
            ServiceError::Invalid { field, message } => {
                ApiError::field(StatusCode::UNPROCESSABLE_ENTITY, &field, message)
            }
            ServiceError::TooLarge { field, message } => {
                ApiError::field(StatusCode::PAYLOAD_TOO_LARGE, &field, message)
            }
            ServiceError::Forbidden { field, message } => {
                ApiError::field(StatusCode::FORBIDDEN, &field, message)
            }
            ServiceError::NotFound(m) => ApiError::new(StatusCode::NOT_FOUND, m),
            ServiceError::Internal(m) => ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, m),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if self.status.is_server_error() {
            let mut r = (
                self.status,
                axum::Json(serde_json::json!({ "error": "internal error" })),
            )
                .into_response();
            r.extensions_mut().insert(InternalDetail(self.message));
            return r;
        }
        let mut body = serde_json::json!({ "error": self.message });
        if let Some(f) = self.field {
            body["field"] = serde_json::Value::String(f);
        }
        (self.status, axum::Json(body)).into_response()
    }
}
