//! The HTTP server: hyper's HTTP/1.1 under the axum router, with what
//! `axum::serve` does not offer a daemon that must always be able to stop:
//!
//! - a **header-read timeout** (a client that sends half a request is cut
//!   off) and an **idle timeout** (a connection with no bytes either way is
//!   closed), so idle or half-open connections cannot pile up;
//! - a **bounded drain** on shutdown: connections get `drain` to finish,
//!   then they are closed, so a half-sent request cannot hold the process;
//! - each connection's socket, handed to handlers as [`ConnSocket`], so the
//!   WebSocket stream can bound its send buffer and reset a stalled client.

use std::future::Future;
use std::os::fd::{AsRawFd, RawFd};
use std::pin::{Pin, pin};
use std::task::{Context, Poll};
use std::time::Duration;

use axum::Router;
use axum::body::Body;
use hyper::body::Incoming;
use hyper::server::conn::http1;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;
use tokio::task::JoinSet;
use tokio::time::{Instant, Sleep};
use tower::ServiceExt;

/// Timeouts of the server.
#[derive(Debug, Clone, Copy)]
pub struct HttpLimits {
    /// A request's head must arrive within this.
    pub header_read: Duration,
    /// A connection with no traffic either way for this long is closed.
    pub idle: Duration,
    /// On shutdown, connections get this long to finish.
    pub drain: Duration,
}

impl Default for HttpLimits {
    fn default() -> Self {
        Self {
            header_read: Duration::from_secs(5),
            idle: Duration::from_secs(30),
            drain: Duration::from_secs(2),
        }
    }
}

/// The raw descriptor of the request's TCP connection. It stays open for as
/// long as the request (or the WebSocket it was upgraded to) is being served.
#[derive(Debug, Clone, Copy)]
pub struct ConnSocket(pub RawFd);

/// Serves `app` on `listener` until `shutdown` resolves, then drains (see
/// the module docs) and returns.
pub async fn serve(
    listener: TcpListener,
    app: Router,
    shutdown: impl Future<Output = ()>,
    limits: HttpLimits,
) -> std::io::Result<()> {
    let (close_tx, close_rx) = watch::channel(false);
    let mut conns = JoinSet::new();
    let mut shutdown = pin!(shutdown);
    loop {
        tokio::select! {
            biased;
            _ = &mut shutdown => break,
            r = listener.accept() => match r {
                Ok((stream, _)) => {
                    conns.spawn(connection(stream, app.clone(), close_rx.clone(), limits));
                }
                Err(e) => {
                    // Out of descriptors, or a connection reset before it was
                    // accepted: not fatal; breathe and go on.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(20)).await;
                }
            },
            Some(_) = conns.join_next(), if !conns.is_empty() => {}
        }
    }
    drop(listener);
    let _ = close_tx.send(true);
    let open = conns.len();
    let drained =
        tokio::time::timeout(limits.drain, async { while conns.join_next().await.is_some() {} }).await;
    if drained.is_err() {
        tracing::info!(open, left = conns.len(), "closing connections that did not finish in time");
    }
    conns.shutdown().await;
    Ok(())
}

/// The most a connection buffers on its way out, bytes (hyper's default is
/// ~400 kB; thirty slow downloads held 12 MB with it). Also the longest
/// request head hyper reads.
const MAX_BUF_BYTES: usize = 32 * 1024;

/// The size of the chunks a streamed response is read in, bytes.
pub const CHUNK_BYTES: usize = 32 * 1024;

async fn connection(stream: TcpStream, app: Router, mut close: watch::Receiver<bool>, limits: HttpLimits) {
    let _ = stream.set_nodelay(true);
    let socket = ConnSocket(stream.as_raw_fd());
    let io = TokioIo::new(Idle::new(stream, limits.idle));
    let service = hyper::service::service_fn(move |mut req: hyper::Request<Incoming>| {
        req.extensions_mut().insert(socket);
        app.clone().oneshot(req.map(Body::new))
    });
    let conn = http1::Builder::new()
        .timer(TokioTimer::new())
        .header_read_timeout(limits.header_read)
        .keep_alive(true)
        .max_buf_size(MAX_BUF_BYTES)
        .serve_connection(io, service)
        .with_upgrades();
    let mut conn = pin!(conn);
    tokio::select! {
        _ = conn.as_mut() => {}
        _ = async { close.wait_for(|c| *c).await.is_ok() } => {
            conn.as_mut().graceful_shutdown();
            let _ = conn.await;
        }
    }
}

/// A stream that fails with `TimedOut` after `timeout` without a byte read
/// or written.
struct Idle<S> {
    inner: S,
    timeout: Duration,
    deadline: Pin<Box<Sleep>>,
}

impl<S> Idle<S> {
    fn new(inner: S, timeout: Duration) -> Self {
        Self { inner, timeout, deadline: Box::pin(tokio::time::sleep(timeout)) }
    }

    fn touch(&mut self) {
        self.deadline.as_mut().reset(Instant::now() + self.timeout);
    }

    fn expired(&mut self, cx: &mut Context<'_>) -> bool {
        self.deadline.as_mut().poll(cx).is_ready()
    }
}

fn idle_error() -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::TimedOut, "connection idle")
}

impl<S: AsyncRead + Unpin> AsyncRead for Idle<S> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let before = buf.filled().len();
        match Pin::new(&mut self.inner).poll_read(cx, buf) {
            Poll::Ready(Ok(())) => {
                if buf.filled().len() > before {
                    self.touch();
                }
                Poll::Ready(Ok(()))
            }
            Poll::Pending if self.expired(cx) => Poll::Ready(Err(idle_error())),
            other => other,
        }
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for Idle<S> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        match Pin::new(&mut self.inner).poll_write(cx, buf) {
            Poll::Ready(Ok(n)) => {
                if n > 0 {
                    self.touch();
                }
                Poll::Ready(Ok(n))
            }
            Poll::Pending if self.expired(cx) => Poll::Ready(Err(idle_error())),
            other => other,
        }
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}
