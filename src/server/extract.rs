//! Checks of a request's parts that the handlers share: the media type an operation accepts, and the
//! answers to a body or query string that could not be read.

use super::error::ApiError;
use axum::extract::rejection::{BytesRejection, QueryRejection};
use axum::http::{header, HeaderMap, StatusCode};

/// The media type of a request (`type/subtype` in lower case, parameters dropped), or `None`.
fn media_type(headers: &HeaderMap) -> Option<String> {
    let v = headers.get(header::CONTENT_TYPE)?.to_str().ok()?;
    Some(v.split(';').next()?.trim().to_ascii_lowercase())
}

/// Accepts only the documented media types of an operation (415 otherwise, also when none is given).
pub(super) fn require_media_type(
    headers: &HeaderMap,
    allowed: &[&str],
) -> Result<String, ApiError> {
    match media_type(headers) {
        Some(t) if allowed.contains(&t.as_str()) => Ok(t),
        got => Err(ApiError::field(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "Content-Type",
            format!(
                "expected {}, got {}",
                allowed.join(" or "),
                got.as_deref().unwrap_or("no Content-Type")
            ),
        )),
    }
}

/// A body that could not be read: 408 when the client sent it too slowly (`--request-timeout-s`), else
/// the rejection's own status (413 over the size limit, 400 for a broken body).
pub(super) fn body_error(r: BytesRejection) -> ApiError {
    let mut cause: Option<&(dyn std::error::Error + 'static)> = Some(&r);
    while let Some(e) = cause {
        if e.is::<tower_http::timeout::TimeoutError>() {
            return ApiError::field(
                StatusCode::REQUEST_TIMEOUT,
                "(body)",
                "the request body arrived too slowly (--request-timeout-s)",
            );
        }
        cause = e.source();
    }
    ApiError::field(r.status(), "(body)", r.body_text())
}

/// A query string that does not parse: 422 naming `(query)`.
pub(super) fn query_error(r: QueryRejection) -> ApiError {
    ApiError::field(StatusCode::UNPROCESSABLE_ENTITY, "(query)", r.body_text())
}
