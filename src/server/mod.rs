//! `serve`: the HTTP job API (DESIGN section 10), axum on tokio. It holds no business logic: each handler
//! validates the request's shape, calls [`crate::service::Service`], and turns the answer into JSON.
//! Every request gets an `x-request-id`; a middleware checks the bearer token, measures latency for
//! `/metrics`, and logs internal errors with the request id (clients only see "internal error").

pub mod error;
pub mod listen;
pub mod openapi;
pub mod range;

use crate::service::store::{JobRecord, JobState};
use crate::service::{ReportState, Service};
use axum::body::{Body, Bytes};
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, Path, Query, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{delete, get, post};
use axum::{Json, Router};
use error::{ApiError, InternalDetail};
use range::{parse_range, RangeRequest};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Latency histogram buckets (seconds) of `/metrics`.
const BUCKETS: [f64; 8] = [0.001, 0.005, 0.01, 0.05, 0.1, 0.5, 1.0, 5.0];

/// Request counters for `/metrics`.
#[derive(Default)]
pub struct HttpMetrics {
    requests: AtomicU64,
    buckets: [AtomicU64; 8],
    sum_micros: AtomicU64,
}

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
            post(upload_object).layer(DefaultBodyLimit::max(upload_limit)),
        )
        .route("/v1/objects/{id}", delete(delete_object))
        .route("/v1/jobs", get(list_jobs).post(create_job))
        .route("/v1/reports/visibility", post(create_report))
        .route("/v1/reports/{id}", get(get_report))
        .route("/v1/jobs/{id}", get(get_job).delete(cancel_job))
        .route("/v1/jobs/{id}/shards", get(list_shards))
        .route("/v1/jobs/{id}/shards/{n}", get(download_shard))
        .route("/v1/jobs/{id}/files", get(list_job_files))
        .route("/v1/jobs/{id}/files/{*path}", get(download_job_file))
        .route("/healthz", get(healthz))
        .route("/metrics", get(metrics))
        .route("/openapi.json", get(openapi_document))
        .fallback(|| async { ApiError::new(StatusCode::NOT_FOUND, "no such endpoint") })
        .layer(DefaultBodyLimit::max(body_limit))
        .layer(middleware::from_fn_with_state(
            state.clone(),
            around_request,
        ))
        .with_state(state)
}

static REQUEST_SEQ: AtomicU64 = AtomicU64::new(1);

/// Whether a `Host` header names this machine's loopback interface (`localhost`, `127.x.y.z`, `[::1]`,
/// with or without a port).
fn is_loopback_host(host: &str) -> bool {
    let name = if let Some(rest) = host.strip_prefix('[') {
        match rest.split_once(']') {
            Some((inner, tail)) if tail.is_empty() || tail.starts_with(':') => inner,
            _ => return false,
        }
    } else {
        host.rsplit_once(':').map_or(host, |(h, port)| {
            if port.chars().all(|c| c.is_ascii_digit()) {
                h
            } else {
                host
            }
        })
    };
    name.eq_ignore_ascii_case("localhost")
        || name
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// The token of an `Authorization: Bearer <token>` header (the scheme in any case).
fn bearer_token(value: &str) -> Option<&str> {
    let (scheme, token) = value.trim().split_once(' ')?;
    scheme.eq_ignore_ascii_case("bearer").then(|| token.trim())
}

/// Request id, loopback `Host` rule, authentication, latency, the request id in every error body, and
/// logging of internal errors.
async fn around_request(State(state): State<AppState>, req: Request, next: Next) -> Response {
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
    let m = &state.metrics;
    m.requests.fetch_add(1, Ordering::Relaxed);
    m.sum_micros
        .fetch_add((secs * 1e6) as u64, Ordering::Relaxed);
    for (b, le) in m.buckets.iter().zip(BUCKETS) {
        if secs <= le {
            b.fetch_add(1, Ordering::Relaxed);
        }
    }
    response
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
        let body = serde_json::json!({"code": code, "error": text, "request_id": id});
        return Response::from_parts(parts, Body::from(body.to_string()));
    }
    let (mut parts, body) = response.into_parts();
    let Ok(bytes) = axum::body::to_bytes(body, 1 << 16).await else {
        return Response::from_parts(parts, Body::empty());
    };
    let body = match serde_json::from_slice::<serde_json::Value>(&bytes) {
        Ok(serde_json::Value::Object(mut m)) => {
            m.insert(
                "request_id".into(),
                serde_json::Value::String(id.to_string()),
            );
            parts.headers.remove(header::CONTENT_LENGTH);
            Body::from(serde_json::Value::Object(m).to_string())
        }
        _ => Body::from(bytes),
    };
    Response::from_parts(parts, body)
}

/// Compares two tokens in time that depends on neither's content nor length: their SHA-256 digests are
/// compared without an early exit.
fn constant_time_eq(a: &str, b: &str) -> bool {
    use sha2::{Digest, Sha256};
    let (x, y) = (Sha256::digest(a.as_bytes()), Sha256::digest(b.as_bytes()));
    x.iter()
        .zip(y.iter())
        .fold(0u8, |acc, (p, q)| acc | (p ^ q))
        == 0
}

/// The media type of a request (`type/subtype` in lower case, parameters dropped), or `None`.
fn media_type(headers: &HeaderMap) -> Option<String> {
    let v = headers.get(header::CONTENT_TYPE)?.to_str().ok()?;
    Some(v.split(';').next()?.trim().to_ascii_lowercase())
}

/// Accepts only the documented media types of an operation (415 otherwise, also when none is given).
fn require_media_type(headers: &HeaderMap, allowed: &[&str]) -> Result<String, ApiError> {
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

async fn openapi_document(State(state): State<AppState>) -> Response {
    ([(header::CONTENT_TYPE, "application/json")], state.openapi).into_response()
}

async fn healthz(State(state): State<AppState>) -> Response {
    if state.service.worker_alive() {
        Json(serde_json::json!({"status": "ok", "worker": "running"})).into_response()
    } else {
        (
            StatusCode::SERVICE_UNAVAILABLE,
            Json(serde_json::json!({"status": "unavailable", "worker": "stopped"})),
        )
            .into_response()
    }
}

/// Runs a service call off the async threads (SQLite, file writes, mesh loading, reports).
async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, crate::service::ServiceError> + Send + 'static,
) -> Result<T, ApiError> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?
        .map_err(ApiError::from)
}

/// 201 for something new, 200 for content that was already stored.
fn created_or_ok(new: bool) -> StatusCode {
    if new {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    }
}

/// A body that could not be read: 408 when the client sent it too slowly (`--request-timeout-s`), else
/// the rejection's own status (413 over the size limit, 400 for a broken body).
fn body_error(r: BytesRejection) -> ApiError {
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

fn query_error(r: axum::extract::rejection::QueryRejection) -> ApiError {
    ApiError::field(StatusCode::UNPROCESSABLE_ENTITY, "(query)", r.body_text())
}

/// A job as the API shows it.
fn job_view(j: &JobRecord) -> serde_json::Value {
    serde_json::json!({
        "id": j.id,
        "state": j.state,
        "images_done": j.images_done,
        "images_total": j.images_total,
        "shards_done": j.shards_done,
        "shards_total": j.shards_total,
        "adapter": j.adapter,
        "error": j.error,
        "created_unix": j.created_unix,
        "updated_unix": j.updated_unix,
        "links": {
            "self": format!("/v1/jobs/{}", j.id),
            "shards": format!("/v1/jobs/{}/shards", j.id),
            "files": format!("/v1/jobs/{}/files", j.id),
        },
    })
}

async fn create_job(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    require_media_type(&headers, &["application/json"])?;
    let body = body.map_err(body_error)?;
    let service = state.service.clone();
    let job = blocking(move || service.submit(&body)).await?;
    let location = format!("/v1/jobs/{}", job.id);
    let mut r = (StatusCode::CREATED, Json(job_view(&job))).into_response();
    if let Ok(v) = HeaderValue::from_str(&location) {
        r.headers_mut().insert(header::LOCATION, v);
    }
    Ok(r)
}

/// `POST /v1/reports/visibility`: 202 with the report's id and a `Location` (the computation runs off
/// the request path), or 200 when the same report is already done.
async fn create_report(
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
    let mut r = (status, Json(report_view(&id, &report))).into_response();
    if let Ok(v) = HeaderValue::from_str(&format!("/v1/reports/{id}")) {
        r.headers_mut().insert(header::LOCATION, v);
    }
    Ok(r)
}

/// A report's state as the API shows it.
fn report_view(id: &str, state: &ReportState) -> serde_json::Value {
    let (name, error) = match state {
        ReportState::Running => ("running", None),
        ReportState::Done => ("done", None),
        ReportState::Failed(e) => ("failed", Some(e.clone())),
    };
    serde_json::json!({
        "id": id,
        "state": name,
        "error": error,
        "links": {
            "self": format!("/v1/reports/{id}"),
            "json": format!("/v1/reports/{id}?format=json"),
            "markdown": format!("/v1/reports/{id}?format=md"),
            "svg": format!("/v1/reports/{id}?format=svg"),
        },
    })
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ReportQuery {
    #[serde(default)]
    format: Option<String>,
}

async fn get_report(
    State(state): State<AppState>,
    Path(id): Path<String>,
    query: Result<Query<ReportQuery>, axum::extract::rejection::QueryRejection>,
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
    match state.service.report_state(&id) {
        None => {
            return Err(ApiError::new(
                StatusCode::NOT_FOUND,
                format!("no report {id}"),
            ))
        }
        Some(ReportState::Done) => {}
        Some(other @ ReportState::Running) => {
            return Ok((StatusCode::ACCEPTED, Json(report_view(&id, &other))).into_response())
        }
        Some(ReportState::Failed(e)) => {
            return Err(
                ApiError::field(StatusCode::UNPROCESSABLE_ENTITY, "models", e)
                    .with_code("report_failed"),
            )
        }
    }
    let bytes = state.service.report_file(&id, file)?;
    Ok(([(header::CONTENT_TYPE, content_type)], bytes).into_response())
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct UploadQuery {
    #[serde(default)]
    filename: Option<String>,
}

/// `POST /v1/objects`: a tar bundle (`application/x-tar`) or one file named by `?filename=`.
async fn upload_object(
    State(state): State<AppState>,
    headers: HeaderMap,
    query: Result<Query<UploadQuery>, axum::extract::rejection::QueryRejection>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let Query(q) = query.map_err(query_error)?;
    let kind = require_media_type(&headers, &["application/x-tar", "application/octet-stream"])?;
    let body = body.map_err(body_error)?;
    let files = if kind == "application/x-tar" {
        // Folders and `./` prefixes are dropped; links, devices and FIFOs are refused by name.
        crate::util::upload_tar::read_bundle_tar(&body, crate::objects::bundle::MAX_FILES)
            .map_err(|e| ApiError::field(StatusCode::UNPROCESSABLE_ENTITY, &e.member, e.message))?
    } else {
        let name = q.filename.ok_or_else(|| {
            ApiError::field(
                StatusCode::UNPROCESSABLE_ENTITY,
                "filename",
                "name the file (?filename=mesh.ply) or send a tar bundle as application/x-tar",
            )
        })?;
        vec![(name, body.to_vec())]
    };
    let service = state.service.clone();
    let (id, mesh, new) = blocking(move || service.upload_object(files)).await?;
    Ok((
        created_or_ok(new),
        Json(serde_json::json!({
            "id": id,
            "mesh": mesh,
            "use": {"object": id, "obj_id": 1},
        })),
    )
        .into_response())
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Page {
    #[serde(default)]
    after: Option<String>,
    #[serde(default)]
    limit: Option<u32>,
}

async fn list_jobs(
    State(state): State<AppState>,
    page: Result<Query<Page>, axum::extract::rejection::QueryRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let Query(page) = page.map_err(query_error)?;
    let limit = page.limit.unwrap_or(50);
    if !(1..=500).contains(&limit) {
        return Err(ApiError::field(
            StatusCode::UNPROCESSABLE_ENTITY,
            "limit",
            format!("must be in [1, 500], got {limit}"),
        ));
    }
    let after = match &page.after {
        None => 0,
        Some(id) => state.service.job(id)?.seq,
    };
    let jobs = state.service.jobs(after, limit)?;
    let next = (jobs.len() == limit as usize)
        .then(|| {
            jobs.last()
                .map(|j| format!("/v1/jobs?after={}&limit={limit}", j.id))
        })
        .flatten();
    Ok(Json(serde_json::json!({
        "jobs": jobs.iter().map(job_view).collect::<Vec<_>>(),
        "next": next,
    })))
}

async fn get_job(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<serde_json::Value>, ApiError> {
    Ok(Json(job_view(&state.service.job(&id)?)))
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct DeleteQuery {
    #[serde(default)]
    purge: Option<bool>,
}

/// `DELETE /v1/jobs/{id}`: cancels an active job; `?purge=true` deletes a finished one with its files.
async fn cancel_job(
    State(state): State<AppState>,
    Path(id): Path<String>,
    query: Result<Query<DeleteQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let Query(q) = query.map_err(query_error)?;
    let service = state.service.clone();
    if q.purge == Some(true) {
        let job = blocking(move || service.purge(&id)).await?;
        let mut v = job_view(&job);
        v["purged"] = serde_json::Value::Bool(true);
        return Ok(Json(v));
    }
    Ok(Json(job_view(
        &blocking(move || service.cancel(&id)).await?,
    )))
}

/// `DELETE /v1/objects/{id}`: deletes an uploaded object no queued or running job uses.
async fn delete_object(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let service = state.service.clone();
    let rid = id.clone();
    blocking(move || service.delete_object(&rid)).await?;
    Ok(Json(serde_json::json!({"id": id, "deleted": true})))
}

async fn list_shards(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let shards = state.service.shards(&id)?;
    Ok(Json(serde_json::json!({
        "shards": shards.iter().map(|s| serde_json::json!({
            "n": s.n,
            "name": s.name,
            "size": s.size,
            "sha256": s.sha256,
            "url": format!("/v1/jobs/{id}/shards/{}", s.n),
        })).collect::<Vec<_>>(),
    })))
}

async fn download_shard(
    State(state): State<AppState>,
    Path((id, n)): Path<(String, String)>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let n: u64 = n.parse().map_err(|_| {
        ApiError::field(
            StatusCode::UNPROCESSABLE_ENTITY,
            "n",
            "must be a shard index",
        )
    })?;
    let (shard, path) = state.service.shard_file(&id, n)?;
    let etag = format!("\"{}\"", shard.sha256);
    stream_file(
        &path,
        Some(shard.size),
        "application/x-tar",
        Some(&etag),
        &headers,
    )
    .await
}

/// `GET /v1/jobs/{id}/files`: the job's shared files (`service::job_files`), with sizes and sha256.
async fn list_job_files(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<serde_json::Value>, ApiError> {
    let service = state.service.clone();
    let rid = id.clone();
    let files = blocking(move || service.job_files(&rid)).await?;
    Ok(Json(serde_json::json!({
        "files": files.iter().map(|f| serde_json::json!({
            "path": f.path,
            "size": f.size,
            "sha256": f.sha256,
            "url": format!("/v1/jobs/{id}/files/{}", f.path),
        })).collect::<Vec<_>>(),
    })))
}

/// `GET /v1/jobs/{id}/files/{path}`: one shared file, streamed, with `Range`.
async fn download_job_file(
    State(state): State<AppState>,
    Path((id, rel)): Path<(String, String)>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    let (path, _) = state.service.job_file(&id, &rel)?;
    // One media type for every file (JSON ones included): a download, byte for byte.
    stream_file(&path, None, "application/octet-stream", None, &headers).await
}

/// Streams the file at `path` (`len` bytes, or as long as the opened file is: a job's `job.json` is
/// replaced when a run ends), or the part a `Range` header asks for (206; 416 when it cannot be
/// satisfied).
async fn stream_file(
    path: &std::path::Path,
    len: Option<u64>,
    content_type: &'static str,
    etag: Option<&str>,
    headers: &HeaderMap,
) -> Result<Response, ApiError> {
    let internal = |e: std::io::Error| {
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("{}: {e}", path.display()),
        )
    };
    let mut file = tokio::fs::File::open(path).await.map_err(internal)?;
    let len = match len {
        Some(len) => len,
        None => file.metadata().await.map_err(internal)?.len(),
    };
    let range = parse_range(
        headers.get(header::RANGE).and_then(|v| v.to_str().ok()),
        len,
    );
    use tokio::io::{AsyncReadExt, AsyncSeekExt};
    let (status, start, count) = match range {
        RangeRequest::Whole => (StatusCode::OK, 0, len),
        RangeRequest::Part { start, end } => (StatusCode::PARTIAL_CONTENT, start, end - start + 1),
        RangeRequest::Unsatisfiable => {
            let mut r = ApiError::field(
                StatusCode::RANGE_NOT_SATISFIABLE,
                "Range",
                format!("the file has {len} bytes"),
            )
            .into_response();
            if let Ok(v) = HeaderValue::from_str(&format!("bytes */{len}")) {
                r.headers_mut().insert(header::CONTENT_RANGE, v);
            }
            return Ok(r);
        }
    };
    file.seek(std::io::SeekFrom::Start(start))
        .await
        .map_err(internal)?;
    let body = Body::from_stream(tokio_util::io::ReaderStream::new(file.take(count)));
    let mut r = Response::new(body);
    *r.status_mut() = status;
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    h.insert(header::ACCEPT_RANGES, HeaderValue::from_static("bytes"));
    h.insert(header::CONTENT_LENGTH, HeaderValue::from(count));
    if let Some(v) = etag.and_then(|e| HeaderValue::from_str(e).ok()) {
        h.insert(header::ETAG, v);
    }
    if status == StatusCode::PARTIAL_CONTENT {
        if let Ok(v) = HeaderValue::from_str(&format!("bytes {start}-{}/{len}", start + count - 1))
        {
            h.insert(header::CONTENT_RANGE, v);
        }
    }
    Ok(r)
}

async fn metrics(State(state): State<AppState>) -> Result<Response, ApiError> {
    let m = state.service.metrics()?;
    let (counts, images, seconds) = (m.jobs_by_state, m.images_rendered, m.render_seconds);
    let mut s = String::new();
    s.push_str("# HELP vapo_jobs Jobs by state.\n# TYPE vapo_jobs gauge\n");
    for (st, n) in &counts {
        s.push_str(&format!("vapo_jobs{{state=\"{}\"}} {n}\n", st.name()));
    }
    let queued = counts
        .iter()
        .find(|(st, _)| *st == JobState::Queued)
        .map_or(0, |c| c.1);
    s.push_str("# HELP vapo_queue_depth Jobs waiting to run.\n# TYPE vapo_queue_depth gauge\n");
    s.push_str(&format!("vapo_queue_depth {queued}\n"));
    s.push_str("# HELP vapo_images_rendered_total Images in complete shards.\n# TYPE vapo_images_rendered_total counter\n");
    s.push_str(&format!("vapo_images_rendered_total {images}\n"));
    s.push_str("# HELP vapo_render_seconds_total Seconds spent rendering finished jobs.\n# TYPE vapo_render_seconds_total counter\n");
    s.push_str(&format!("vapo_render_seconds_total {seconds}\n"));
    let m = &state.metrics;
    s.push_str("# HELP vapo_http_request_duration_seconds HTTP request latency.\n# TYPE vapo_http_request_duration_seconds histogram\n");
    for (b, le) in m.buckets.iter().zip(BUCKETS) {
        s.push_str(&format!(
            "vapo_http_request_duration_seconds_bucket{{le=\"{le}\"}} {}\n",
            b.load(Ordering::Relaxed)
        ));
    }
    let total = m.requests.load(Ordering::Relaxed);
    s.push_str(&format!(
        "vapo_http_request_duration_seconds_bucket{{le=\"+Inf\"}} {total}\n"
    ));
    s.push_str(&format!(
        "vapo_http_request_duration_seconds_sum {}\n",
        m.sum_micros.load(Ordering::Relaxed) as f64 / 1e6
    ));
    s.push_str(&format!(
        "vapo_http_request_duration_seconds_count {total}\n"
    ));
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], s).into_response())
}
