//! The Foxglove WebSocket server: the live robot in Foxglove or Lichtblick.
//!
//! It publishes what the control loop already publishes — each tick's
//! telemetry from the broadcast `/api/ws` reads, and the loop's state from
//! the `watch` `/api/status` reads — so it can never hold the loop up: a
//! slow Foxglove client loses messages in the server's own queue, and if
//! this task falls behind the broadcast it skips ahead.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use foxglove::websocket::{Capability, Client, ClientChannel};
use foxglove::{AppUrl, Context, WebSocketServerHandle};
use tokio::sync::broadcast::error::RecvError;
use tokio::sync::{broadcast, watch};

use super::channels::{Channels, StatusView};
use super::control::{ControlDoor, Parameters};
use crate::status::{LoopStatus, Published};

/// Messages queued per Foxglove client before the oldest are dropped: about
/// ten seconds of every topic, so a client on a stalled host loses nothing.
const CLIENT_BACKLOG: usize = 4096;

/// Status topics are published at most this often.
const STATUS_EVERY: Duration = Duration::from_millis(100);

/// Why the Foxglove server could not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// A non-loopback address: the protocol has no way to carry a token.
    #[error(
        "refusing to serve Foxglove on {0}: the Foxglove WebSocket protocol cannot carry mwr's token, so \
         anyone who can reach it would see the robot. Keep --foxglove on 127.0.0.1 and reach it through an \
         SSH tunnel (ssh -L 8765:127.0.0.1:8765 <robot-host>), or pass --no-foxglove"
    )]
    NotLoopback(SocketAddr),
    /// The server did not start (port taken, …).
    #[error(
        "the Foxglove server on {0} did not start: {1}; pass --foxglove 127.0.0.1:0 to let it take a free \
         port (shown in /api/status as foxglove_url), or --no-foxglove to run without it"
    )]
    Start(SocketAddr, String),
}

/// Checks the address before anything starts.
pub fn check(addr: SocketAddr) -> Result<(), LiveError> {
    if !addr.ip().is_loopback() {
        return Err(LiveError::NotLoopback(addr));
    }
    Ok(())
}

/// Unix nanoseconds now.
pub fn now_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

/// A started server and the context its channels live on.
pub struct LiveServer {
    /// The context: channels built on it reach the server's clients.
    pub ctx: Arc<Context>,
    handle: WebSocketServerHandle,
    /// The address clients connect to: the front door's (see [`super::front`]).
    addr: SocketAddr,
    door: tokio::task::JoinHandle<()>,
    /// Clients connected now.
    pub clients: Arc<AtomicUsize>,
}

/// Counts the server's clients as they come and go, and hands what they
/// publish to the control door, if there is one.
struct Listener {
    clients: Arc<AtomicUsize>,
    control: Option<Arc<ControlDoor>>,
}

impl foxglove::websocket::ServerListener for Listener {
    fn on_client_connect(&self) {
        self.clients.fetch_add(1, Ordering::Relaxed);
    }

    fn on_client_disconnect(&self) {
        self.clients.fetch_sub(1, Ordering::Relaxed);
    }

    fn on_client_advertise(&self, client: Client, channel: &ClientChannel) {
        if let Some(c) = &self.control {
            c.advertised(&client, channel);
        }
    }

    fn on_message_data(&self, client: Client, channel: &ClientChannel, payload: &[u8]) {
        if let Some(c) = &self.control {
            c.message(&client, channel, payload);
        }
    }

    fn on_client_unadvertise(&self, client: Client, _channel: &ClientChannel) {
        if let Some(c) = &self.control {
            c.left(&client);
        }
    }
}

impl LiveServer {
    /// Starts the server on `addr` (loopback only; see [`check`]): the
    /// front door there, the SDK's server behind it on a free loopback port;
    /// with a `control` door, offering client publishing, parameters and
    /// services through it ([`super::control`]).
    pub async fn start(
        addr: SocketAddr,
        name: &str,
        policy: super::front::DoorPolicy,
        control: Option<Arc<ControlDoor>>,
    ) -> Result<Self, LiveError> {
        check(addr)?;
        let listener =
            tokio::net::TcpListener::bind(addr).await.map_err(|e| LiveError::Start(addr, e.to_string()))?;
        let bound = listener.local_addr().map_err(|e| LiveError::Start(addr, e.to_string()))?;
        let ctx = Context::new();
        let clients = Arc::new(AtomicUsize::new(0));
        let mut server = ctx
            .websocket_server()
            .name(name)
            .listener(Arc::new(Listener { clients: clients.clone(), control: control.clone() }))
            .message_backlog_size(CLIENT_BACKLOG);
        if let Some(door) = &control {
            server = server
                .capabilities([Capability::ClientPublish, Capability::Parameters, Capability::Services])
                .supported_encodings(["json"])
                .parameter_handler(Arc::new(Parameters(door.clone())))
                .services(door.services());
        }
        let handle = server
            .bind(std::net::Ipv4Addr::LOCALHOST.to_string(), 0)
            .start()
            .await
            .map_err(|e| LiveError::Start(addr, e.to_string()))?;
        let upstream = SocketAddr::from((std::net::Ipv4Addr::LOCALHOST, handle.port()));
        let door = tokio::spawn(super::front::serve(listener, upstream, policy));
        Ok(Self { ctx, handle, addr: bound, door, clients })
    }

    /// The address it listens on.
    pub fn ip(&self) -> std::net::IpAddr {
        self.addr.ip()
    }

    /// The port it listens on.
    pub fn port(&self) -> u16 {
        self.addr.port()
    }

    /// A link that opens Foxglove connected to this server.
    pub fn app_url(&self) -> String {
        AppUrl::new().with_websocket(format!("ws://{}", self.addr)).to_string()
    }

    /// Stops it, closing every client.
    pub fn stop(self) {
        self.door.abort();
        let _ = self.handle.stop();
    }
}

/// Publishes the loop's telemetry and status until `shutdown` resolves:
/// every tick from `telemetry` (the broadcast `/api/ws` reads), the status
/// from `status` (the `watch` `/api/status` reads) at most ten times a
/// second.
pub async fn publish(
    server: LiveServer,
    mut telemetry: broadcast::Receiver<Arc<Published>>,
    mut status: watch::Receiver<Arc<LoopStatus>>,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<(), foxglove::FoxgloveError> {
    let mut channels = Channels::new(&server.ctx)?;
    let mut status_at = tokio::time::Instant::now() - STATUS_EVERY;
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            t = telemetry.recv() => match t {
                Ok(p) => channels.tick(&p.tick, now_ns()),
                Err(RecvError::Lagged(_)) => continue,
                Err(RecvError::Closed) => break,
            },
            changed = status.changed() => {
                if changed.is_err() {
                    break;
                }
                if status_at.elapsed() >= STATUS_EVERY {
                    status_at = tokio::time::Instant::now();
                    let s = status.borrow_and_update().clone();
                    let view = StatusView { status: &s.status, robot: &s.robot, path: s.run_path.as_ref() };
                    channels.status(&view, now_ns());
                }
            }
        }
    }
    server.stop();
    Ok(())
}
