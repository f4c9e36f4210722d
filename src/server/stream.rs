//! File downloads: a file streamed from disk with tokio's file reader (its reads run on the blocking pool,
//! never on an async thread), whole or the part a `Range` header asks for ([`super::range`]).

use super::error::ApiError;
use super::range::{parse_range, RangeRequest};
use axum::body::Body;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};

/// Streams the file at `path` (`len` bytes, or as long as the opened file is: a job's `job.json` is
/// replaced when a run ends), or the part a `Range` header asks for (206; 416 when it cannot be
/// satisfied).
pub(super) async fn stream_file(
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
