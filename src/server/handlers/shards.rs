//! `/v1/jobs/{id}/shards`: a job's complete shards, listed and downloaded (with `Range`).

use super::blocking;
use crate::server::error::ApiError;
use crate::server::stream::stream_file;
use crate::server::views::{ShardList, ShardView};
use crate::server::AppState;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::Response;
use axum::Json;

pub(in crate::server) async fn list_shards(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<ShardList>, ApiError> {
    let service = state.service.clone();
    let rid = id.clone();
    let shards = blocking(move || service.shards(&rid)).await?;
    Ok(Json(ShardList {
        shards: shards.iter().map(|s| ShardView::new(&id, s)).collect(),
    }))
}

pub(in crate::server) async fn download_shard(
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
    let service = state.service.clone();
    let (shard, path) = blocking(move || service.shard_file(&id, n)).await?;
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
