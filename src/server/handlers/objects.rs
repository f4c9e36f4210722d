//! `/v1/objects`: uploads of meshes (one file or a tar bundle, content-addressed) and their deletion.

use super::blocking;
use crate::objects::bundle::MAX_FILES;
use crate::server::error::ApiError;
use crate::server::extract::{body_error, query_error, require_media_type};
use crate::server::views::{ObjectDeleted, ObjectView};
use crate::server::AppState;
use crate::util::upload_tar::read_bundle_tar;
use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;

/// 201 for something new, 200 for content that was already stored.
fn created_or_ok(new: bool) -> StatusCode {
    if new {
        StatusCode::CREATED
    } else {
        StatusCode::OK
    }
}

/// The files of an upload: the members of a tar bundle (`name` is `None`), or the one file `name`.
fn upload_files(name: Option<String>, body: &[u8]) -> Result<Vec<(String, Vec<u8>)>, ApiError> {
    let Some(name) = name else {
        // Folders and `./` prefixes are dropped; links, devices and FIFOs are refused by name.
        return read_bundle_tar(body, MAX_FILES)
            .map_err(|e| ApiError::field(StatusCode::UNPROCESSABLE_ENTITY, &e.member, e.message));
    };
    Ok(vec![(name, body.to_vec())])
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(in crate::server) struct UploadQuery {
    #[serde(default)]
    filename: Option<String>,
}

/// `POST /v1/objects`: a tar bundle (`application/x-tar`) or one file named by `?filename=`.
pub(in crate::server) async fn upload_object(
    State(state): State<AppState>,
    headers: HeaderMap,
    query: Result<Query<UploadQuery>, QueryRejection>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let Query(q) = query.map_err(query_error)?;
    let kind = require_media_type(&headers, &["application/x-tar", "application/octet-stream"])?;
    let body = body.map_err(body_error)?;
    let name = if kind == "application/x-tar" {
        None
    } else {
        Some(q.filename.ok_or_else(|| {
            ApiError::field(
                StatusCode::UNPROCESSABLE_ENTITY,
                "filename",
                "name the file (?filename=mesh.ply) or send a tar bundle as application/x-tar",
            )
        })?)
    };
    let service = state.service.clone();
    let (id, mesh, new) = blocking(move || {
        let files = upload_files(name, &body)?;
        service.upload_object(files).map_err(ApiError::from)
    })
    .await?;
    Ok((created_or_ok(new), Json(ObjectView::new(id, mesh))).into_response())
}

/// `DELETE /v1/objects/{id}`: deletes an uploaded object no queued or running job uses.
pub(in crate::server) async fn delete_object(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<ObjectDeleted>, ApiError> {
    let service = state.service.clone();
    let rid = id.clone();
    blocking(move || service.delete_object(&rid)).await?;
    Ok(Json(ObjectDeleted { deleted: true, id }))
}
