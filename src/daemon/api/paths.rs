//! `/api/paths`: upload, list, fetch, delete.

use axum::Json;
use axum::body::Bytes;
use axum::extract::{Path as UrlPath, State};
use axum::http::StatusCode;
use serde::Deserialize;
use serde_json::{Value, json};

use super::{ApiError, ApiResult, Shared, parse_json};
use crate::control::path::{MAX_POINTS, Path, Preset};
use crate::daemon::storage::{self, StorageMsg};
use crate::geometry::Vec2;

/// Largest coordinate accepted, mm (100 m).
const MAX_COORD_MM: f64 = 100_000.0;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct NewPath {
    name: String,
    #[serde(default)]
    points: Option<Vec<[f64; 2]>>,
    #[serde(default)]
    preset: Option<Preset>,
}

/// Validates an upload into a path and its preset JSON.
pub(super) fn build(body: &[u8]) -> ApiResult<(String, Path, Option<Preset>)> {
    let p: NewPath = parse_json(body)?;
    let name = p.name.trim().to_string();
    if name.is_empty() || name.len() > 200 {
        return Err(ApiError::invalid("field `name` must be 1 to 200 characters"));
    }
    let (path, preset) = match (p.points, p.preset) {
        (Some(_), Some(_)) => return Err(ApiError::invalid("give either `points` or `preset`, not both")),
        (None, None) => return Err(ApiError::invalid("give `points` ([[x_mm, y_mm], …]) or a `preset`")),
        (Some(points), None) => {
            if points.len() > MAX_POINTS {
                return Err(ApiError::invalid(format!(
                    "field `points` has {} points; at most {MAX_POINTS} are accepted",
                    points.len()
                )));
            }
            if let Some(i) =
                points.iter().position(|q| q.iter().any(|c| !c.is_finite() || c.abs() > MAX_COORD_MM))
            {
                return Err(ApiError::invalid(format!(
                    "field `points[{i}]` must hold finite coordinates within ±{MAX_COORD_MM} mm"
                )));
            }
            let pts = points.iter().map(|q| Vec2::new(q[0], q[1])).collect();
            (Path::new(pts).map_err(|e| ApiError::invalid(format!("field `points`: {e}")))?, None)
        }
        (None, Some(preset)) => {
            (preset.build().map_err(|e| ApiError::invalid(format!("field `preset`: {e}")))?, Some(preset))
        }
    };
    Ok((name, path, preset))
}

/// `POST /api/paths` → 201 `{ "id" }`.
pub async fn create(State(state): State<Shared>, body: Bytes) -> ApiResult<(StatusCode, Json<Value>)> {
    let (name, path, preset) = build(&body)?;
    let points: Vec<[f64; 2]> = path.points().iter().map(|p| [p.x, p.y]).collect();
    let preset = preset.map(|p| serde_json::to_string(&p).unwrap_or_default());
    let length_mm = path.length_mm();
    let id = state.db.ask(|reply| StorageMsg::SavePath { name, points, preset, length_mm, reply }).await?;
    Ok((StatusCode::CREATED, Json(json!({ "id": id, "length_mm": length_mm }))))
}

/// `GET /api/paths`.
pub async fn list(State(state): State<Shared>) -> ApiResult<Json<Value>> {
    Ok(Json(json!({ "paths": state.db.read(storage::list_paths).await? })))
}

/// `GET /api/paths/{id}` (with points).
pub async fn get_one(State(state): State<Shared>, UrlPath(id): UrlPath<i64>) -> ApiResult<Json<Value>> {
    match state.db.read(move |c| storage::get_path(c, id)).await? {
        Some(p) => Ok(Json(serde_json::to_value(p).unwrap_or_default())),
        None => Err(ApiError::not_found(format!("no path {id}"))),
    }
}

/// `DELETE /api/paths/{id}` → 204.
pub async fn delete(State(state): State<Shared>, UrlPath(id): UrlPath<i64>) -> ApiResult<StatusCode> {
    if state.db.ask(|reply| StorageMsg::DeletePath(id, reply)).await? {
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(ApiError::not_found(format!("no path {id}")))
    }
}
