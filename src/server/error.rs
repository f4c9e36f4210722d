//! The one error type of the HTTP layer: a status and a JSON body ([`ErrorBody`]: `{"code": ..., "error":
//! ..., "field": ...}`); `code` is stable and machine-readable (see [`ApiError::code`]), `error` is for
//! people.
//! Internal errors are answered `{"error": "internal error", "request_id": ...}`; their details travel in
//! a response extension to the request middleware, which logs them with the request id.

use crate::service::ServiceError;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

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

/// The body of every error answer.
// Fields in the alphabetical order of their names: the bytes the API has always answered.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[schemars(rename = "Error")]
pub struct ErrorBody {
    /// stable, machine-readable
    pub code: String,
    pub error: String,
    /// the JSON path or parameter at fault
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(with = "String")]
    pub field: Option<String>,
    /// Added by the request middleware to every error answer.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(with = "String")]
    pub request_id: Option<String>,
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
            let body = ErrorBody {
                code: code.to_string(),
                error: "internal error".to_string(),
                field: None,
                request_id: None,
            };
            let mut r = (self.status, axum::Json(body)).into_response();
            r.extensions_mut().insert(InternalDetail(self.message));
            return r;
        }
        let body = ErrorBody {
            code: code.to_string(),
            error: self.message,
            field: self.field,
            request_id: None,
        };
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

#[cfg(test)]
mod tests {
    use super::*;

    fn body(e: ApiError) -> (Response, String) {
        let (parts, body) = e.into_response().into_parts();
        let rt = tokio::runtime::Builder::new_current_thread()
            .build()
            .unwrap();
        let bytes = rt.block_on(axum::body::to_bytes(body, 1 << 16)).unwrap();
        let text = String::from_utf8(bytes.to_vec()).unwrap();
        (Response::from_parts(parts, axum::body::Body::empty()), text)
    }

    #[test]
    fn error_bodies_keep_their_bytes_and_internal_details_stay_in_the_log() {
        let (_, text) = body(ApiError::field(
            StatusCode::UNPROCESSABLE_ENTITY,
            "limit",
            "too big",
        ));
        assert_eq!(
            text,
            r#"{"code":"invalid","error":"too big","field":"limit"}"#
        );
        let (_, text) = body(ApiError::new(StatusCode::NOT_FOUND, "no job j1"));
        assert_eq!(text, r#"{"code":"not_found","error":"no job j1"}"#);
        let (mut r, text) = body(ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "/data/x: EIO",
        ));
        assert_eq!(text, r#"{"code":"internal","error":"internal error"}"#);
        let detail = r.extensions_mut().remove::<InternalDetail>().unwrap();
        assert_eq!(detail.0, "/data/x: EIO");
        let read: ErrorBody = serde_json::from_str(&text).unwrap();
        assert_eq!((read.field, read.request_id), (None, None));
    }
}
