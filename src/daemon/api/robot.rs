//! Robot-wide controls: e-stop, run defaults and live tuning, pose reset,
//! and the embedded twin's fault injection and ground truth.

use axum::Json;
use axum::body::Bytes;
use axum::extract::State;
use serde::Deserialize;
use serde_json::{Value, json};

use super::runs::check_tuning;
use super::{ApiError, ApiResult, Shared, check_range, parse_json};
use crate::control::controller::Gains;
use crate::daemon::RunDefaults;
use crate::daemon::control::{Command, Tuning};
use crate::daemon::storage::StorageMsg;
use crate::daemon::telemetry::PoseJson;
use crate::geometry::{Pose, Vec2};
use crate::sim::FaultKind;

/// `POST /api/estop`: motors off now, the run aborted, new runs refused.
pub async fn estop(State(state): State<Shared>) -> ApiResult<Json<Value>> {
    state.control.tell(Command::EStop).await;
    state.db.flush().await;
    Ok(Json(json!({ "estop": true })))
}

/// `POST /api/estop/clear`.
pub async fn estop_clear(State(state): State<Shared>) -> ApiResult<Json<Value>> {
    state.control.tell(Command::EStopClear).await;
    Ok(Json(json!({ "estop": false })))
}

/// `GET /api/config`: defaults for new runs.
pub async fn get_config(State(state): State<Shared>) -> Json<RunDefaults> {
    Json(*state.defaults.read().await)
}

/// `PUT /api/config`: new defaults; also tunes the active run live.
pub async fn put_config(State(state): State<Shared>, body: Bytes) -> ApiResult<Json<RunDefaults>> {
    let d: RunDefaults = parse_json(&body)?;
    let v_max = *state.v_max_mm_s.read().await;
    check_tuning(d.speed_mm_s, d.pos_kp, d.head_kp, v_max)?;
    *state.defaults.write().await = d;
    state.db.send(StorageMsg::SetSetting("defaults".into(), serde_json::to_string(&d).unwrap_or_default()));
    let gains = Gains { pos_kp: d.pos_kp, head_kp: d.head_kp };
    state
        .control
        .tell(Command::Tune(Tuning { controller: d.controller, gains, speed_mm_s: d.speed_mm_s }))
        .await;
    Ok(Json(d))
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PoseBody {
    #[serde(default)]
    x_mm: f64,
    #[serde(default)]
    y_mm: f64,
    #[serde(default)]
    heading_deg: f64,
}

/// `POST /api/pose/reset`: restart dead reckoning (default: the origin, facing +y).
pub async fn reset_pose(State(state): State<Shared>, body: Bytes) -> ApiResult<Json<Value>> {
    let b: PoseBody = if body.is_empty() {
        PoseBody { x_mm: 0.0, y_mm: 0.0, heading_deg: 0.0 }
    } else {
        parse_json(&body)?
    };
    check_range("x_mm", b.x_mm, -1e5, 1e5, true)?;
    check_range("y_mm", b.y_mm, -1e5, 1e5, true)?;
    check_range("heading_deg", b.heading_deg, -360.0, 360.0, true)?;
    let pose = Pose { pos: Vec2::new(b.x_mm, b.y_mm), heading_rad: b.heading_deg.to_radians() };
    match state
        .control
        .ask(|reply| Command::ResetPose(pose, reply))
        .await
        .ok_or_else(ApiError::unavailable)?
    {
        Ok(()) => Ok(Json(json!({ "pose": PoseJson::from(pose) }))),
        Err(r) => Err(ApiError::conflict(r.to_string())),
    }
}

fn twin(state: &Shared) -> ApiResult<&crate::sim::PtyTwin> {
    state
        .twin
        .as_deref()
        .ok_or_else(|| ApiError::not_found("no simulated robot: the daemon drives a real serial port"))
}

/// `GET /api/sim/truth`: the twin's ground truth (never seen by the controller).
pub async fn sim_truth(State(state): State<Shared>) -> ApiResult<Json<Value>> {
    let t = twin(&state)?.truth().ok_or_else(|| ApiError::conflict("the twin has not started yet"))?;
    Ok(Json(json!({
        "t_s": t.t_s,
        "pose": PoseJson::from(t.pose),
        "wheels": { "surface_mm_s": t.wheel_mm_s, "duty": t.duty },
        "mcu_resets": twin(&state)?.resets(),
    })))
}

#[derive(Debug, Deserialize)]
struct FaultBody {
    #[serde(flatten)]
    kind: FaultKind,
    duration_s: f64,
}

/// `POST /api/sim/faults`: `{ "kind": "link_cut" | "mcu_reset" | "mouse_lifted" | "mouse_slip" | "mouse_unplugged", "mouse"?, "factor"?, "duration_s" }`.
pub async fn sim_fault(State(state): State<Shared>, body: Bytes) -> ApiResult<Json<Value>> {
    let f: FaultBody = parse_json(&body)?;
    check_range("duration_s", f.duration_s, 0.0, 3600.0, true)?;
    match f.kind {
        FaultKind::MouseLifted { mouse }
        | FaultKind::MouseSlip { mouse, .. }
        | FaultKind::MouseUnplugged { mouse }
            if mouse > 1 =>
        {
            return Err(ApiError::invalid(format!("field `mouse` must be 0 or 1, got {mouse}")));
        }
        _ => {}
    }
    twin(&state)?.inject(f.kind, f.duration_s);
    Ok(Json(json!({ "injected": f.kind, "duration_s": f.duration_s })))
}

/// `POST /api/sim/faults/clear`.
pub async fn sim_clear(State(state): State<Shared>) -> ApiResult<Json<Value>> {
    twin(&state)?.clear_faults();
    Ok(Json(json!({ "cleared": true })))
}
