//! `GET /api/ws`: one JSON message per control tick (`TickTelemetry`).
//!
//! Every client reads the loop's broadcast channel through its own cursor. A
//! client that falls behind by more than the channel holds (64 ticks, about
//! a second) skips ahead and loses messages; the loop never waits for it.

use axum::extract::State;
use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::ws::{Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use tokio::sync::broadcast::error::RecvError;

use super::{ApiError, ErrorBody, Shared};

/// Upgrades to a WebSocket streaming telemetry.
#[utoipa::path(get, path = "/api/ws", tag = "status", operation_id = "telemetry_stream",
    responses((status = 101, description = "switching to the WebSocket protocol; then one `TickTelemetry` text message per tick"),
              (status = 426, description = "not a WebSocket request: upgrade required", body = ErrorBody)))]
pub async fn upgrade(
    State(state): State<Shared>,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Response {
    match ws {
        Ok(ws) => {
            let rx = state.control.telemetry.subscribe();
            ws.on_upgrade(move |socket| stream(socket, rx))
        }
        // Whatever is missing, the answer is the same: upgrade (RFC 9110 §15.5.22).
        Err(e) => ApiError(
            StatusCode::UPGRADE_REQUIRED,
            format!("GET /api/ws is a WebSocket; upgrade the connection ({})", e.body_text()),
        )
        .into_response(),
    }
}

async fn stream(mut socket: WebSocket, mut rx: tokio::sync::broadcast::Receiver<bytes::Bytes>) {
    loop {
        tokio::select! {
            msg = rx.recv() => match msg {
                Ok(bytes) => {
                    let Ok(text) = Utf8Bytes::try_from(bytes) else { continue };
                    if socket.send(Message::Text(text)).await.is_err() {
                        return;
                    }
                }
                Err(RecvError::Lagged(_)) => continue,
                Err(RecvError::Closed) => return,
            },
            incoming = socket.recv() => match incoming {
                Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return,
                Some(Ok(_)) => {}
            },
        }
    }
}
