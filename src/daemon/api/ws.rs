//! `GET /api/ws`: one JSON message per control tick (`Tick`).
//!
//! Every client reads the loop's broadcast channel through its own cursor,
//! so the loop never waits for anyone. What a client is sent is bounded in
//! count (the channel holds 64 ticks; a client further behind skips ahead)
//! and in age (a message older than [`MAX_AGE`] when its turn comes is
//! dropped). The socket's send buffer is kept small, so the kernel cannot
//! hold minutes of old messages for a client that stopped reading; a client
//! whose send has not completed within [`STALL`] is disconnected (and the
//! web UI reconnects). What a stalled client's own kernel already received
//! is beyond the server's reach.

use std::os::fd::BorrowedFd;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::ws::{Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::extract::{Extension, State};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use tokio::sync::broadcast::error::RecvError;

use super::error::{ApiError, ErrorBody};
use super::state::Shared;
use crate::daemon::http::ConnSocket;
use crate::status::Published;

/// A message older than this is not sent.
pub const MAX_AGE: Duration = Duration::from_secs(1);
/// A client whose send does not complete within this is disconnected.
pub const STALL: Duration = Duration::from_secs(1);
/// The socket's send buffer, bytes (the kernel doubles it): about a second
/// of telemetry.
const SEND_BUFFER: usize = 8 * 1024;

/// Upgrades to a WebSocket streaming telemetry.
#[utoipa::path(get, path = "/api/ws", tag = "status", operation_id = "telemetry_stream",
    responses((status = 101, description = "switching to the WebSocket protocol; then one `TickTelemetry` text message per tick"),
              (status = 426, description = "not a WebSocket request: upgrade required", body = ErrorBody)))]
pub async fn upgrade(
    State(state): State<Shared>,
    socket: Option<Extension<ConnSocket>>,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Response {
    match ws {
        Ok(ws) => {
            let rx = state.robot_loop.telemetry.subscribe();
            let fd = socket.map(|Extension(s)| s);
            let counted = Connected::new(state.ws_clients.clone());
            ws.on_upgrade(move |ws| async move {
                stream(ws, rx, fd).await;
                drop(counted);
            })
        }
        // Whatever is missing, the answer is the same: upgrade (RFC 9110 §15.5.22).
        Err(e) => ApiError(
            StatusCode::UPGRADE_REQUIRED,
            format!("GET /api/ws is a WebSocket; upgrade the connection ({})", e.body_text()),
        )
        .into_response(),
    }
}

/// One `/api/ws` client, counted in `/api/status.ws_clients` while it lives.
struct Connected(Arc<std::sync::atomic::AtomicUsize>);

impl Connected {
    fn new(n: Arc<std::sync::atomic::AtomicUsize>) -> Self {
        n.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        Connected(n)
    }
}

impl Drop for Connected {
    fn drop(&mut self) {
        self.0.fetch_sub(1, std::sync::atomic::Ordering::Relaxed);
    }
}

/// Runs `f` on the connection's socket.
fn with_socket(s: Option<ConnSocket>, f: impl FnOnce(BorrowedFd<'_>)) {
    if let Some(ConnSocket(raw)) = s {
        // SAFETY: the descriptor belongs to the TCP connection this
        // WebSocket was upgraded from; `stream` owns that connection (inside
        // `socket`) until it returns, so the descriptor is open and refers
        // to this socket whenever this runs.
        f(unsafe { BorrowedFd::borrow_raw(raw) });
    }
}

async fn stream(
    mut socket: WebSocket,
    mut rx: tokio::sync::broadcast::Receiver<Arc<Published>>,
    fd: Option<ConnSocket>,
) {
    with_socket(fd, |s| {
        let _ = nix::sys::socket::setsockopt(&s, nix::sys::socket::sockopt::SndBuf, &SEND_BUFFER);
    });
    loop {
        tokio::select! {
            msg = rx.recv() => match msg {
                Ok(p) if p.at.elapsed() > MAX_AGE => continue,
                Ok(p) => {
                    let Ok(text) = Utf8Bytes::try_from(p.json.clone()) else { continue };
                    match tokio::time::timeout(STALL, socket.send(Message::Text(text))).await {
                        Ok(Ok(())) => {}
                        Ok(Err(_)) => return,
                        Err(_) => {
                            tracing::info!("a WebSocket client stopped reading; disconnecting it");
                            // Reset rather than close: nothing more of ours reaches it.
                            with_socket(fd, |s| {
                                let linger = nix::libc::linger { l_onoff: 1, l_linger: 0 };
                                let _ = nix::sys::socket::setsockopt(&s, nix::sys::socket::sockopt::Linger, &linger);
                            });
                            return;
                        }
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
