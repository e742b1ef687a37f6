//! `/api/runs`: start, list, inspect, stop, telemetry.

use std::sync::Arc;

use axum::Json;
use axum::body::Bytes;
use axum::extract::{Path as UrlPath, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::{Value, json};

use super::{ApiError, ApiResult, Shared, check_range, parse_json, status::snapshot};
use crate::control::controller::{ControllerKind, Gains};
use crate::control::path::Path;
use crate::control::reference::ReferenceKind;
use crate::control::run::RunConfig;
use crate::daemon::control::Command;
use crate::daemon::storage::{self, RunRecord, StorageMsg, TelemetryRow};
use crate::geometry::Vec2;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct NewRun {
    path_id: i64,
    controller: Option<ControllerKind>,
    reference: Option<ReferenceKind>,
    speed_mm_s: Option<f64>,
    pos_kp: Option<f64>,
    head_kp: Option<f64>,
    tolerance_mm: Option<f64>,
    timeout_s: Option<f64>,
}

/// Checks gains and speed (shared with `/api/config`).
pub(super) fn check_tuning(speed: f64, pos_kp: f64, head_kp: f64, v_max: f64) -> ApiResult<()> {
    check_range("speed_mm_s", speed, 0.0, v_max, false)?;
    check_range("pos_kp", pos_kp, 0.0, 20.0, false)?;
    check_range("head_kp", head_kp, 0.0, 20.0, true)?;
    Ok(())
}

/// `POST /api/runs` → 201 `{ "id" }`; 409 while another run (or a calibration) is active.
pub async fn create(State(state): State<Shared>, body: Bytes) -> ApiResult<(StatusCode, Json<Value>)> {
    let req: NewRun = parse_json(&body)?;
    let d = *state.defaults.read().await;
    let v_max = *state.v_max_mm_s.read().await;
    let mut cfg = RunConfig {
        controller: req.controller.unwrap_or(d.controller),
        reference: req.reference.unwrap_or(d.reference),
        speed_mm_s: req.speed_mm_s.unwrap_or(d.speed_mm_s.min(v_max)),
        gains: Gains { pos_kp: req.pos_kp.unwrap_or(d.pos_kp), head_kp: req.head_kp.unwrap_or(d.head_kp) },
        ..RunConfig::default()
    };
    check_tuning(cfg.speed_mm_s, cfg.gains.pos_kp, cfg.gains.head_kp, v_max)?;
    if let Some(t) = req.tolerance_mm {
        cfg.tolerance_mm = check_range("tolerance_mm", t, 0.0, 100.0, false)?;
    }
    if let Some(t) = req.timeout_s {
        cfg.timeout_s = Some(check_range("timeout_s", t, 0.0, 86_400.0, false)?);
    }
    let record = state
        .db
        .read(move |c| storage::get_path(c, req.path_id))
        .await?
        .ok_or_else(|| ApiError::invalid(format!("field `path_id`: no path {}", req.path_id)))?;
    let pts = record.points.unwrap_or_default().into_iter().map(|p| Vec2::new(p[0], p[1])).collect();
    let path =
        Arc::new(Path::new(pts).map_err(|e| ApiError::invalid(format!("stored path {}: {e}", req.path_id)))?);

    let snap = snapshot(&state).await?;
    let calibration = snap.calibration_name.clone();
    let config = serde_json::to_string(&cfg).unwrap_or_default();
    let (controller, reference) = (cfg.controller.name().to_string(), json_name(&cfg.reference));
    let id = state
        .db
        .ask(|reply| StorageMsg::CreateRun {
            path_id: req.path_id,
            controller,
            reference,
            calibration,
            config,
            reply,
        })
        .await?;
    let started = state
        .control
        .ask(|reply| Command::StartRun { id, path_id: req.path_id, path, cfg, reply })
        .await
        .ok_or_else(ApiError::unavailable)?;
    match started {
        Ok(()) => {
            // The run row is committed before anyone can ask for it.
            state.db.flush().await;
            Ok((StatusCode::CREATED, Json(json!({ "id": id }))))
        }
        Err(refused) => {
            state.db.send(StorageMsg::DeleteRun(id));
            Err(ApiError::conflict(refused.to_string()))
        }
    }
}

fn json_name<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_value(v).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default()
}

fn run_json(r: &RunRecord) -> Value {
    json!({
        "id": r.id,
        "path_id": r.path_id,
        "controller": r.controller,
        "reference": r.reference,
        "state": r.state,
        "reason": r.reason,
        "started_at_unix_s": r.started_at_unix_s,
        "ended_at_unix_s": r.ended_at_unix_s,
        "calibration": r.calibration,
        "config": r.config,
        "metrics": r.metrics,
    })
}

/// `GET /api/runs` (newest first; `?limit=`, default 100).
pub async fn list(State(state): State<Shared>, Query(q): Query<ListQuery>) -> ApiResult<Json<Value>> {
    let limit = q.limit.unwrap_or(100).clamp(1, 10_000);
    let live = snapshot(&state).await?.run.clone();
    let mut runs = state.db.read(move |c| storage::list_runs(c, limit)).await?;
    if let Some(l) = live
        && let Some(r) = runs.iter_mut().find(|r| r.id == l.id)
    {
        r.metrics = l.metrics;
    }
    Ok(Json(json!({ "runs": runs.iter().map(run_json).collect::<Vec<_>>() })))
}

/// Query of `GET /api/runs`.
#[derive(Debug, Deserialize)]
pub struct ListQuery {
    limit: Option<i64>,
}

/// `GET /api/runs/{id}` (live metrics while it runs).
pub async fn get_one(State(state): State<Shared>, UrlPath(id): UrlPath<i64>) -> ApiResult<Json<Value>> {
    let live = snapshot(&state).await?.run.clone().filter(|r| r.id == id);
    if live.is_none() {
        // A run that just ended may still be on its way to disk.
        state.db.flush().await;
    }
    let mut r = state
        .db
        .read(move |c| storage::get_run(c, id))
        .await?
        .ok_or_else(|| ApiError::not_found(format!("no run {id}")))?;
    if let Some(l) = live {
        r.metrics = l.metrics;
        r.state = "running".into();
    }
    Ok(Json(run_json(&r)))
}

/// `POST /api/runs/{id}/stop`.
pub async fn stop(State(state): State<Shared>, UrlPath(id): UrlPath<i64>) -> ApiResult<Json<Value>> {
    let active =
        state.control.ask(|reply| Command::StopRun(id, reply)).await.ok_or_else(ApiError::unavailable)?;
    if active {
        state.db.flush().await;
        return Ok(Json(json!({ "id": id, "stopped": true })));
    }
    match state.db.read(move |c| storage::get_run(c, id)).await? {
        Some(r) => Err(ApiError::conflict(format!("run {id} is not running (it is {})", r.state))),
        None => Err(ApiError::not_found(format!("no run {id}"))),
    }
}

/// Query of the telemetry download.
#[derive(Debug, Deserialize)]
pub struct TelemetryQuery {
    format: Option<String>,
}

/// `GET /api/runs/{id}/telemetry?format=csv|ndjson`.
pub async fn telemetry(
    State(state): State<Shared>,
    UrlPath(id): UrlPath<i64>,
    Query(q): Query<TelemetryQuery>,
) -> ApiResult<Response> {
    let format = q.format.unwrap_or_else(|| "ndjson".into());
    if format != "csv" && format != "ndjson" {
        return Err(ApiError::invalid(format!("query `format` must be csv or ndjson, got {format}")));
    }
    state.db.flush().await;
    let (run, rows) =
        state.db.read(move |c| Ok((storage::get_run(c, id)?, storage::telemetry(c, id)?))).await?;
    if run.is_none() {
        return Err(ApiError::not_found(format!("no run {id}")));
    }
    let mut out = String::with_capacity(rows.len() * 120);
    if format == "csv" {
        out.push_str(TelemetryRow::CSV_HEADER);
        for r in &rows {
            r.write_csv(&mut out);
        }
        let name = format!("attachment; filename=\"run-{id}.csv\"");
        Ok(([(header::CONTENT_TYPE, "text/csv".to_string()), (header::CONTENT_DISPOSITION, name)], out)
            .into_response())
    } else {
        for r in &rows {
            out += &serde_json::to_string(r).unwrap_or_default();
            out.push('\n');
        }
        Ok(([(header::CONTENT_TYPE, "application/x-ndjson")], out).into_response())
    }
}
