//! Driving by hand: `POST /api/teleop` (one command), `POST
//! /api/teleop/stop`, and `GET /api/teleop/ws` (a command per message).
//!
//! Every command goes to the supervisor, which holds it for its lease (the
//! deadman) and refuses it while another job drives. The WebSocket is for
//! a client that steers continuously (the web UI's Drive control, a
//! gamepad): each text message is a command, each is answered, and when
//! the socket closes or fails the session is stopped at once rather than
//! at the end of its lease.

use axum::Json;
use axum::extract::State;
use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::{Empty, JsonBody};
use super::state::Shared;
use crate::control::teleop::TeleopCommand;
use crate::supervisor::Command;

/// A command taken.
#[derive(Debug, Serialize, ToSchema)]
pub struct TeleopAccepted {
    /// Always true.
    pub ok: bool,
    /// How long it holds without a fresh one, ms.
    pub lease_ms: f64,
}

/// A command refused on the WebSocket (the socket stays open).
#[derive(Debug, Serialize)]
struct TeleopRefused {
    ok: bool,
    error: String,
}

/// Drive by hand: this body velocity until its lease ends.
#[utoipa::path(post, path = "/api/teleop", tag = "teleop", operation_id = "teleop",
    description = "Drive by hand: a robot-frame velocity (x to the robot's right, y forward, turn counter-clockwise) \
        held for `lease_ms` (default 250); without a fresh command by then the motors stop (the deadman). The \
        first command starts a teleop session; an all-zero command stops it. Limited by the robot's speed and \
        acceleration; refused while a run, calibration or bring-up is active.",
    request_body = TeleopCommand,
    responses((status = 200, description = "driving until the lease ends", body = TeleopAccepted),
              (status = 409, description = "another job is active, the e-stop is latched, the link is not \
                ready, or a fault persists", body = ErrorBody),
              (status = 422, description = "a field out of its bounds", body = ErrorBody)))]
pub async fn command(
    State(state): State<Shared>,
    JsonBody(c): JsonBody<TeleopCommand>,
) -> ApiResult<Json<TeleopAccepted>> {
    state.fleet_free()?;
    state.robot_loop.command(Command::Teleop(c)).await??;
    Ok(Json(TeleopAccepted { ok: true, lease_ms: c.lease_s() * 1e3 }))
}

/// End the teleop session now: the motors stop.
#[utoipa::path(post, path = "/api/teleop/stop", tag = "teleop", operation_id = "teleop_stop",
    request_body(content = Empty, description = "`{}`"),
    responses((status = 200, description = "stopped (or there was no session)", body = TeleopAccepted)))]
pub async fn stop(
    State(state): State<Shared>,
    JsonBody(Empty {}): JsonBody<Empty>,
) -> ApiResult<Json<TeleopAccepted>> {
    state.robot_loop.command(Command::StopTeleop).await??;
    Ok(Json(TeleopAccepted { ok: true, lease_ms: 0.0 }))
}

/// Upgrades to a WebSocket taking teleop commands.
#[utoipa::path(get, path = "/api/teleop/ws", tag = "teleop", operation_id = "teleop_stream",
    description = "A WebSocket: each text message is a `TeleopCommand` JSON, answered with `{\"ok\": true, \
        \"lease_ms\": …}` or `{\"ok\": false, \"error\": \"…\"}`. Closing the socket stops the session at once.",
    responses((status = 101, description = "switching to the WebSocket protocol"),
              (status = 426, description = "not a WebSocket request: upgrade required", body = ErrorBody)))]
pub async fn upgrade(
    State(state): State<Shared>,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Response {
    match ws {
        Ok(ws) => ws.on_upgrade(move |ws| session(ws, state)),
        Err(e) => ApiError(
            StatusCode::UPGRADE_REQUIRED,
            format!("GET /api/teleop/ws is a WebSocket; upgrade the connection ({})", e.body_text()),
        )
        .into_response(),
    }
}

async fn session(mut socket: WebSocket, state: Shared) {
    let mut drove = false;
    while let Some(Ok(msg)) = socket.recv().await {
        let text = match msg {
            Message::Text(t) => t,
            Message::Close(_) => break,
            _ => continue,
        };
        let answer = match serde_json::from_str::<TeleopCommand>(&text) {
            Err(e) => Err(format!("not a teleop command: {e}")),
            Ok(c) => match state.robot_loop.command(Command::Teleop(c)).await {
                Ok(Ok(())) => {
                    drove |= !c.is_stop();
                    Ok(c.lease_s() * 1e3)
                }
                Ok(Err(refused)) => Err(refused.to_string()),
                Err(_) => break,
            },
        };
        let reply = match answer {
            Ok(lease_ms) => serde_json::to_string(&TeleopAccepted { ok: true, lease_ms }),
            Err(error) => serde_json::to_string(&TeleopRefused { ok: false, error }),
        };
        let Ok(reply) = reply else { break };
        if socket.send(Message::Text(reply.into())).await.is_err() {
            break;
        }
    }
    if drove {
        // The client is gone: stop now, not at the end of the lease.
        let _ = state.robot_loop.command(Command::StopTeleop).await;
        tracing::info!("teleop WebSocket closed; session stopped");
    }
}
