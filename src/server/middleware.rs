//! What happens around every request: its `x-request-id`, the loopback `Host` rule and the bearer token
//! ([`super::auth`]), the request id in every error body (a JSON one for the framework's own errors),
//! the log line and latency for `/metrics`, and the log of internal errors with the request id.

use super::auth::{bearer_token, constant_time_eq, is_loopback_host};
use super::error::{ApiError, ErrorBody, InternalDetail};
use super::AppState;
use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::sync::atomic::{AtomicU64, Ordering};

static REQUEST_SEQ: AtomicU64 = AtomicU64::new(1);

/// Request id, loopback `Host` rule, authentication, latency, the request id in every error body, and
/// logging of internal errors.
pub(super) async fn around_request(
    State(state): State<AppState>,
    req: Request,
    next: Next,
) -> Response {
    let t0 = std::time::Instant::now();
    let id = format!("req-{}", REQUEST_SEQ.fetch_add(1, Ordering::Relaxed));
    let path = req.uri().path().to_string();
    let method = req.method().clone();
    let open = path == "/healthz";
    let host = req
        .headers()
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .or_else(|| req.uri().authority().map(|a| a.as_str()))
        .unwrap_or("");
    let host_ok = !state.tokens.is_empty() || is_loopback_host(host);
    let authorised = open
        || state.tokens.is_empty()
        || req
            .headers()
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(bearer_token)
            .is_some_and(|t| state.tokens.iter().any(|k| constant_time_eq(k, t)));
    let mut response = if !host_ok {
        ApiError::field(
            StatusCode::FORBIDDEN,
            "Host",
            "this server has no tokens and answers only requests addressed to a loopback name \
             (localhost, 127.0.0.1, [::1]); give it --tokens to serve other names",
        )
        .with_code("host_not_allowed")
        .into_response()
    } else if authorised {
        next.run(req).await
    } else {
        let mut r = ApiError::new(
            StatusCode::UNAUTHORIZED,
            "missing or wrong bearer token (Authorization: Bearer <token>)",
        )
        .into_response();
        r.headers_mut()
            .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        r
    };
    if let Some(InternalDetail(detail)) = response.extensions_mut().remove::<InternalDetail>() {
        tracing::error!(request_id = %id, %method, %path, %detail, "internal error");
    }
    if response.status().is_client_error() || response.status().is_server_error() {
        response = with_request_id(response, &id).await;
    }
    if let Ok(v) = HeaderValue::from_str(&id) {
        response.headers_mut().insert("x-request-id", v);
    }
    let secs = t0.elapsed().as_secs_f64();
    let job_id = path
        .strip_prefix("/v1/jobs/")
        .and_then(|rest| rest.split('/').next())
        .unwrap_or("");
    tracing::info!(
        request_id = %id,
        job_id,
        %method,
        %path,
        status = response.status().as_u16(),
        latency_ms = secs * 1e3,
        "request"
    );
    state.metrics.record(secs);
    response
}

/// The bytes of an error body.
fn error_bytes(body: &ErrorBody) -> Vec<u8> {
    serde_json::to_vec(body).expect("an error body (strings only) serialises")
}

/// Adds `request_id` to a JSON error body (error bodies are small). An error answered by the framework
/// itself (a 405, a malformed path) gets the JSON body every error has: `code`, `error`, `request_id`.
async fn with_request_id(response: Response, id: &str) -> Response {
    let is_json = response
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(b"application/json"));
    if !is_json {
        let status = response.status();
        let (mut parts, body) = response.into_parts();
        let text = axum::body::to_bytes(body, 1 << 16)
            .await
            .ok()
            .map(|b| String::from_utf8_lossy(&b).trim().to_string())
            .filter(|t| !t.is_empty())
            .unwrap_or_else(|| status.canonical_reason().unwrap_or("error").to_string());
        let code = ApiError::new(status, "").code();
        parts.headers.remove(header::CONTENT_LENGTH);
        parts.headers.insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/json"),
        );
        let body = ErrorBody {
            code: code.to_string(),
            error: text,
            field: None,
            request_id: Some(id.to_string()),
        };
        return Response::from_parts(parts, Body::from(error_bytes(&body)));
    }
    let (mut parts, body) = response.into_parts();
    let Ok(bytes) = axum::body::to_bytes(body, 1 << 16).await else {
        return Response::from_parts(parts, Body::empty());
    };
    let body = match serde_json::from_slice::<ErrorBody>(&bytes) {
        Ok(mut e) => {
            e.request_id = Some(id.to_string());
            parts.headers.remove(header::CONTENT_LENGTH);
            Body::from(error_bytes(&e))
        }
        _ => Body::from(bytes),
    };
    Response::from_parts(parts, body)
}
