//! `GET /api/ws`: one JSON message per control tick.
//!
//! Every client reads the loop's broadcast channel through its own cursor. A
//! client that falls behind by more than the channel holds (64 ticks, about
//! a second) skips ahead and loses messages; the loop never waits for it.

use axum::extract::State;
use axum::extract::ws::{Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::response::Response;
use tokio::sync::broadcast::error::RecvError;

use super::Shared;

/// Upgrades to a WebSocket streaming telemetry.
pub async fn upgrade(State(state): State<Shared>, ws: WebSocketUpgrade) -> Response {
    let rx = state.control.telemetry.subscribe();
    ws.on_upgrade(move |socket| stream(socket, rx))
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
