//! `/api/calibration*`: the active linearizer, stored calibrations, and the
//! calibration procedure run from the web UI.

use axum::Json;
use axum::body::Bytes;
use axum::extract::{Path as UrlPath, State};
use axum::http::{StatusCode, header};
use axum::response::IntoResponse;
use serde_json::{Value, json};

use super::{ApiError, ApiResult, Shared, parse_json, status::snapshot};
use crate::calibrate::file::CalibrationFile;
use crate::calibrate::plots;
use crate::calibrate::procedure::CalibrationConfig;
use crate::daemon::control::Command;
use crate::daemon::storage::{self, StorageMsg};

/// `GET /api/calibration`: the active calibration.
pub async fn get_active(State(state): State<Shared>) -> ApiResult<Json<Value>> {
    let name = snapshot(&state).await?.calibration_name.clone();
    let stored = state.db.read(|c| storage::calibration_json(c, None)).await?;
    let (id, file) = match stored {
        Some((id, json)) => (Some(id), serde_json::from_str::<Value>(&json).unwrap_or(Value::Null)),
        None => (None, serde_json::to_value(CalibrationFile::paper()).unwrap_or_default()),
    };
    Ok(Json(json!({ "name": name, "id": id, "file": file })))
}

async fn activate_file(state: &Shared, file: CalibrationFile, id: i64) -> ApiResult<()> {
    let lin = file.linearizer().map_err(|e| ApiError::invalid(e.to_string()))?;
    *state.v_max_mm_s.write().await = lin.v_max_mm_s();
    let name = if file.name.is_empty() { format!("calibration {id}") } else { file.name };
    state.control.tell(Command::SetLinearizer(name, lin)).await;
    Ok(())
}

/// `PUT /api/calibration`: a calibration file (JSON) becomes active.
pub async fn put_active(State(state): State<Shared>, body: Bytes) -> ApiResult<Json<Value>> {
    let file: CalibrationFile = parse_json(&body)?;
    file.linearizer().map_err(|e| ApiError::invalid(e.to_string()))?;
    let json = serde_json::to_string(&file).unwrap_or_default();
    let name = file.name.clone();
    let id = state.db.ask(|reply| StorageMsg::SaveCalibration { name, json, activate: true, reply }).await?;
    activate_file(&state, file, id).await?;
    Ok(Json(json!({ "id": id, "active": true })))
}

/// `GET /api/calibrations`.
pub async fn list(State(state): State<Shared>) -> ApiResult<Json<Value>> {
    Ok(Json(json!({ "calibrations": state.db.read(storage::list_calibrations).await? })))
}

async fn load(state: &Shared, id: i64) -> ApiResult<CalibrationFile> {
    let (_, json) = state
        .db
        .read(move |c| storage::calibration_json(c, Some(id)))
        .await?
        .ok_or_else(|| ApiError::not_found(format!("no calibration {id}")))?;
    serde_json::from_str(&json).map_err(|e| ApiError(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))
}

/// `GET /api/calibrations/{id}`: the file, with a summary per actuation.
pub async fn get_one(State(state): State<Shared>, UrlPath(id): UrlPath<i64>) -> ApiResult<Json<Value>> {
    let f = load(&state, id).await?;
    Ok(Json(serde_json::to_value(f).unwrap_or_default()))
}

/// `POST /api/calibrations/{id}/activate`.
pub async fn activate(State(state): State<Shared>, UrlPath(id): UrlPath<i64>) -> ApiResult<Json<Value>> {
    let f = load(&state, id).await?;
    if !state.db.ask(|reply| StorageMsg::ActivateCalibration(id, reply)).await? {
        return Err(ApiError::not_found(format!("no calibration {id}")));
    }
    activate_file(&state, f, id).await?;
    Ok(Json(json!({ "id": id, "active": true })))
}

/// `GET /api/calibrations/{id}/plots/{name}`: `step_responses.svg`, `velocity_vs_pwm.svg`, `fits.svg`.
pub async fn plot(
    State(state): State<Shared>,
    UrlPath((id, name)): UrlPath<(i64, String)>,
) -> ApiResult<impl IntoResponse> {
    let f = load(&state, id).await?;
    let svg = plots::render(&f).into_iter().find(|(n, _)| *n == name).map(|(_, s)| s).ok_or_else(|| {
        ApiError::not_found(format!("no plot {name}: try step_responses.svg, velocity_vs_pwm.svg, fits.svg"))
    })?;
    Ok(([(header::CONTENT_TYPE, "image/svg+xml")], svg))
}

/// `POST /api/calibration/run`: start the procedure (body: optional `CalibrationConfig`).
pub async fn start(State(state): State<Shared>, body: Bytes) -> ApiResult<(StatusCode, Json<Value>)> {
    let cfg: CalibrationConfig =
        if body.is_empty() { CalibrationConfig::default() } else { parse_json(&body)? };
    cfg.validate().map_err(ApiError::invalid)?;
    let est = cfg.estimated_duration_s();
    let area = 2.0 * cfg.area_half_side_mm(40.0);
    match state
        .control
        .ask(|reply| Command::StartCalibration(cfg, reply))
        .await
        .ok_or_else(ApiError::unavailable)?
    {
        Ok(()) => Ok((StatusCode::ACCEPTED, Json(json!({ "estimated_s": est, "area_mm": [area, area] })))),
        Err(r) => Err(ApiError::conflict(r.to_string())),
    }
}

/// `GET /api/calibration/run`: the procedure's state.
pub async fn job(State(state): State<Shared>) -> ApiResult<Json<Value>> {
    Ok(Json(json!({ "job": snapshot(&state).await?.calibration_job })))
}

/// `POST /api/calibration/stop`: stop, keep and fit what was measured.
pub async fn stop(State(state): State<Shared>) -> ApiResult<Json<Value>> {
    state.control.tell(Command::StopCalibration).await;
    Ok(Json(json!({ "stopping": true })))
}
