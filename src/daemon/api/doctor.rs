//! `/api/doctor*`: the bring-up run from the UI's Robot tab or a script —
//! start the motion test, confirm the hand turn and the measured push, read the findings and the
//! proposed description (applied with `PUT /api/robot`).

use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::Empty;
use super::extract::JsonBody;
use super::state::Shared;
use super::status::loop_status;
use crate::doctor::DoctorConfig;
use crate::doctor::DoctorJob;
use crate::supervisor::Command;

/// `GET /api/doctor`.
#[derive(Debug, Serialize, ToSchema)]
pub struct DoctorState {
    /// `null` when none has run since the daemon started.
    pub job: Option<DoctorJob>,
}

/// `202` of `POST /api/doctor/run`.
#[derive(Debug, Serialize, ToSchema)]
pub struct DoctorStarted {
    /// How long the motion part takes, s; then it waits for the hand turn.
    pub motion_s: f64,
}

/// `POST /api/doctor/hand_turn`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct HandTurn {
    /// `true`: the robot was turned one full turn by hand since the step
    /// began; `false`: skip the step (the mouse spacing is not checked).
    pub done: bool,
}

/// `POST /api/doctor/hand_push`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct HandPushDone {
    /// The robot was pushed straight (no turn) by this length since the
    /// step began, measured with a ruler or tape, mm (100..=5000); left out
    /// or null: skip the step (the mice's scale is not checked).
    #[schema(minimum = 100.0, maximum = 5000.0)]
    pub length_mm: Option<f64>,
}

/// Acknowledged.
#[derive(Debug, Serialize, ToSchema)]
pub struct Ack {
    /// Always true.
    pub ok: bool,
}

/// The bring-up's state and, when done, its findings and proposal.
#[utoipa::path(get, path = "/api/doctor", tag = "doctor", operation_id = "doctor_state",
    responses((status = 200, description = "the bring-up's state", body = DoctorState)))]
pub async fn state(State(state): State<Shared>) -> ApiResult<Json<DoctorState>> {
    Ok(Json(DoctorState { job: loop_status(&state)?.doctor.clone() }))
}

/// Start the bring-up: each wheel alone, forward and back, at a moderate
/// PWM, then a hand turn. The robot moves a few millimetres per test.
#[utoipa::path(post, path = "/api/doctor/run", tag = "doctor", operation_id = "start_doctor",
    request_body(content = DoctorConfig, description = "the test; `{}` is the defaults"),
    responses((status = 202, description = "started", body = DoctorStarted),
              (status = 409, description = "a job is active, the e-stop is latched, or the link is not ready", body = ErrorBody)))]
pub async fn start(
    State(state): State<Shared>,
    JsonBody(cfg): JsonBody<DoctorConfig>,
) -> ApiResult<(StatusCode, Json<DoctorStarted>)> {
    let motion_s = cfg.motion_duration_s();
    state.fleet_free()?;
    state.robot_loop.command(Command::StartDoctor(cfg)).await??;
    Ok((StatusCode::ACCEPTED, Json(DoctorStarted { motion_s })))
}

/// The hand turn is done (or skipped): the bring-up analyses what it saw.
#[utoipa::path(post, path = "/api/doctor/hand_turn", tag = "doctor", operation_id = "doctor_hand_turn",
    request_body = HandTurn,
    responses((status = 200, description = "noted", body = Ack),
              (status = 409, description = "no bring-up is waiting for a hand turn", body = ErrorBody)))]
pub async fn hand_turn(State(state): State<Shared>, JsonBody(h): JsonBody<HandTurn>) -> ApiResult<Json<Ack>> {
    state.robot_loop.command(Command::DoctorHandTurn(h.done)).await??;
    Ok(Json(Ack { ok: true }))
}

/// The measured push is done (or skipped): the bring-up analyses what it saw.
#[utoipa::path(post, path = "/api/doctor/hand_push", tag = "doctor", operation_id = "doctor_hand_push",
    request_body = HandPushDone,
    responses((status = 200, description = "noted", body = Ack),
              (status = 409, description = "no bring-up is waiting for a measured push", body = ErrorBody),
              (status = 422, description = "`length_mm` out of range", body = ErrorBody)))]
pub async fn hand_push(
    State(state): State<Shared>,
    JsonBody(h): JsonBody<HandPushDone>,
) -> ApiResult<Json<Ack>> {
    let length_mm = match h.length_mm {
        Some(l) => Some(crate::doctor::procedure::PUSH_LENGTH.check(l).map_err(ApiError::from)?),
        None => None,
    };
    state.robot_loop.command(Command::DoctorHandPush(length_mm)).await??;
    Ok(Json(Ack { ok: true }))
}

/// Stop the bring-up (motors off).
#[utoipa::path(post, path = "/api/doctor/stop", tag = "doctor", operation_id = "stop_doctor",
    request_body(content = Empty, description = "`{}`"),
    responses((status = 200, description = "stopped", body = Ack)))]
pub async fn stop(State(state): State<Shared>, JsonBody(Empty {}): JsonBody<Empty>) -> ApiResult<Json<Ack>> {
    state.robot_loop.command(Command::StopDoctor).await??;
    Ok(Json(Ack { ok: true }))
}
