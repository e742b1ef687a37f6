//! The Foxglove door's pipe, WebSocket-frame aware: what a connection may
//! cost once it is a WebSocket.
//!
//! The door used to copy bytes both ways. Two things need the frames:
//!
//! - **A client's message is judged by its header.** A frame (or the
//!   fragments of one message) longer than [`MAX_CLIENT_MESSAGE`] ends the
//!   connection when its header arrives, before any of its payload is read:
//!   the SDK's server would buffer a 60 MB message whole before refusing it.
//! - **A client that does not read gives up its place.** Every
//!   [`PING_EVERY`] the door puts a ping between the server's frames, and a
//!   WebSocket client answers it as soon as it reads. A connection whose
//!   ping goes unanswered for [`PONG_WITHIN`], or whose socket takes in
//!   nothing for [`WRITE_STALL`], is closed; while every place is taken,
//!   one whose ping has gone unanswered for [`STALE_AFTER`] is closed to
//!   make room (`front::serve`). So silent clients cannot hold the port.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use tokio::io::{AsyncBufReadExt, AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};

/// Largest message a client may send, bytes (subscriptions, advertisements,
/// a teleop command: all far smaller).
pub const MAX_CLIENT_MESSAGE: u64 = 1 << 20;
/// A ping goes to each client this often.
pub const PING_EVERY: Duration = Duration::from_secs(1);
/// A client whose ping has gone unanswered this long is closed.
pub const PONG_WITHIN: Duration = Duration::from_secs(10);
/// While every place is taken, a client whose ping has gone unanswered
/// this long is closed to make room for a new one.
pub const STALE_AFTER: Duration = Duration::from_secs(1);
/// A write to a client that does not complete within this is a client
/// that does not read: closed.
pub const WRITE_STALL: Duration = Duration::from_secs(5);

/// What the door knows of one open connection's liveness.
#[derive(Debug)]
pub struct Liveness {
    epoch: Instant,
    /// When the oldest unanswered ping went out, ms since `epoch` + 1 (0: none).
    unanswered_since_ms: AtomicU64,
    /// Set to close the connection (it makes room for another).
    closing: AtomicBool,
    closed: tokio::sync::Notify,
}

impl Default for Liveness {
    fn default() -> Self {
        Self {
            epoch: Instant::now(),
            unanswered_since_ms: AtomicU64::new(0),
            closing: AtomicBool::new(false),
            closed: tokio::sync::Notify::new(),
        }
    }
}

impl Liveness {
    fn now_ms(&self) -> u64 {
        self.epoch.elapsed().as_millis() as u64 + 1
    }

    /// A connection that has not yet shown it reads (its handshake, a ping).
    pub fn pinged(&self) {
        let now = self.now_ms();
        let _ = self.unanswered_since_ms.compare_exchange(0, now, Ordering::Relaxed, Ordering::Relaxed);
    }

    /// It answered: it reads.
    pub fn ponged(&self) {
        self.unanswered_since_ms.store(0, Ordering::Relaxed);
    }

    /// How long its oldest ping has gone unanswered.
    pub fn unanswered(&self) -> Duration {
        match self.unanswered_since_ms.load(Ordering::Relaxed) {
            0 => Duration::ZERO,
            t => Duration::from_millis(self.now_ms().saturating_sub(t)),
        }
    }

    /// Asks the connection to close.
    pub fn close(&self) {
        self.closing.store(true, Ordering::Relaxed);
        self.closed.notify_waiters();
    }

    /// Whether it was asked to close.
    pub fn closing(&self) -> bool {
        self.closing.load(Ordering::Relaxed)
    }

    /// Resolves once it is asked to close.
    pub async fn closed(&self) {
        let notified = self.closed.notified();
        if !self.closing() {
            notified.await;
        }
    }
}

/// Why a WebSocket connection was closed by the door.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum Closed {
    /// A client message over the limit, refused from its header.
    #[error("a client message of {0} bytes is over the limit of {MAX_CLIENT_MESSAGE}")]
    TooLarge(u64),
    /// Its ping went unanswered.
    #[error("no answer to a ping for {0:?}: the client does not read")]
    Silent(Duration),
    /// A write to it did not complete.
    #[error("its socket took nothing in for {WRITE_STALL:?}: the client does not read")]
    Stalled,
    /// Closed to make room for a new client.
    #[error("closed to make room: every place was taken and it did not answer a ping")]
    MadeRoom,
    /// Either side closed, or an I/O error.
    #[error("closed")]
    Ended,
}

/// A frame header: its opcode, whether it ends a message, whether it is
/// masked, and the payload length.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Header {
    fin: bool,
    opcode: u8,
    masked: bool,
    len: u64,
}

/// Reads one frame header; returns it with its raw bytes.
async fn header<R: AsyncRead + Unpin>(r: &mut R) -> std::io::Result<(Header, Vec<u8>)> {
    let mut raw = vec![0u8; 2];
    r.read_exact(&mut raw).await?;
    let (fin, opcode, masked, len7) = (raw[0] & 0x80 != 0, raw[0] & 0x0f, raw[1] & 0x80 != 0, raw[1] & 0x7f);
    let extra = match len7 {
        126 => 2,
        127 => 8,
        _ => 0,
    };
    let mut ext = vec![0u8; extra];
    r.read_exact(&mut ext).await?;
    raw.extend_from_slice(&ext);
    let len = match extra {
        2 => u16::from_be_bytes([ext[0], ext[1]]) as u64,
        8 => u64::from_be_bytes(ext.try_into().unwrap_or([0xff; 8])),
        _ => len7 as u64,
    };
    if masked {
        let mut key = [0u8; 4];
        r.read_exact(&mut key).await?;
        raw.extend_from_slice(&key);
    }
    Ok((Header { fin, opcode, masked, len }, raw))
}

/// Copies `len` payload bytes from `r` to `w`.
async fn payload<R: AsyncRead + Unpin, W: AsyncWrite + Unpin>(
    r: &mut R,
    w: &mut W,
    len: u64,
) -> std::io::Result<()> {
    let copied = tokio::io::copy(&mut r.take(len), w).await?;
    if copied < len {
        return Err(std::io::ErrorKind::UnexpectedEof.into());
    }
    Ok(())
}

/// Client → server: every frame judged by its header, pongs noted.
async fn from_client<R, W>(mut client: R, mut server: W, live: &Liveness) -> Closed
where
    R: AsyncRead + Unpin,
    W: AsyncWrite + Unpin,
{
    let mut message: u64 = 0;
    loop {
        let Ok((h, raw)) = header(&mut client).await else { return Closed::Ended };
        let control = h.opcode & 0x8 != 0;
        if !control {
            message = if h.opcode == 0 { message.saturating_add(h.len) } else { h.len };
        }
        let size = if control { h.len } else { message };
        if size > MAX_CLIENT_MESSAGE {
            return Closed::TooLarge(size);
        }
        if h.opcode == 0xA {
            live.ponged();
        }
        if server.write_all(&raw).await.is_err() || payload(&mut client, &mut server, h.len).await.is_err() {
            return Closed::Ended;
        }
        if h.fin && !control {
            message = 0;
        }
    }
}

/// A ping the door sends (server → client frames are not masked).
const PING: [u8; 5] = [0x89, 0x03, b'm', b'w', b'r'];

/// Server → client: frames passed on, a ping put between them when one is
/// due, every write bounded by [`WRITE_STALL`].
async fn to_client<R, W>(server: R, mut client: W, live: &Liveness) -> Closed
where
    R: AsyncRead + Unpin,
    W: AsyncWrite + Unpin,
{
    let mut server = tokio::io::BufReader::new(server);
    let mut next_ping = tokio::time::Instant::now() + PING_EVERY;
    loop {
        // Between frames: a ping when due; the next frame otherwise. The
        // wait is on the buffer's filling, which is cancel-safe (what it
        // read stays in the buffer), so no byte is lost and a socket's
        // stale readiness cannot hold the ping back.
        tokio::select! {
            r = server.fill_buf() => if !r.is_ok_and(|b| !b.is_empty()) { return Closed::Ended },
            _ = tokio::time::sleep_until(next_ping) => {
                if live.closing() {
                    return Closed::MadeRoom;
                }
                let silent = live.unanswered();
                if silent >= PONG_WITHIN {
                    return Closed::Silent(silent);
                }
                live.pinged();
                next_ping = tokio::time::Instant::now() + PING_EVERY;
                match tokio::time::timeout(WRITE_STALL, client.write_all(&PING)).await {
                    Ok(Ok(())) => continue,
                    Ok(Err(_)) => return Closed::Ended,
                    Err(_) => return Closed::Stalled,
                }
            }
        }
        let Ok((h, raw)) = header(&mut server).await else { return Closed::Ended };
        let write = async {
            client.write_all(&raw).await?;
            payload(&mut server, &mut client, h.len).await
        };
        match tokio::time::timeout(WRITE_STALL, write).await {
            Ok(Ok(())) => {}
            Ok(Err(_)) => return Closed::Ended,
            Err(_) => return Closed::Stalled,
        }
    }
}

/// Pipes an open WebSocket connection both ways until either side ends it
/// or the door closes it; says why. `server_first` is what the server sent
/// right after its handshake answer, read with it: the start of its first
/// frame, so the frames are counted from there.
pub async fn pipe(
    client: tokio::net::TcpStream,
    server: tokio::net::TcpStream,
    server_first: Vec<u8>,
    live: Arc<Liveness>,
) -> Closed {
    let (client_r, client_w) = client.into_split();
    let (server_r, server_w) = server.into_split();
    let server_r = std::io::Cursor::new(server_first).chain(server_r);
    tokio::select! {
        c = from_client(client_r, server_w, &live) => c,
        c = to_client(server_r, client_w, &live) => c,
        _ = live.closed() => Closed::MadeRoom,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::net::{TcpListener, TcpStream};

    /// A connected pair of loopback sockets.
    async fn pair() -> (TcpStream, TcpStream) {
        let l = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let a = TcpStream::connect(l.local_addr().unwrap()).await.unwrap();
        (a, l.accept().await.unwrap().0)
    }

    /// An unmasked text frame of `len` bytes of `fill`.
    fn text(len: u8, fill: u8) -> Vec<u8> {
        let mut f = vec![0x81, len];
        f.extend(std::iter::repeat_n(fill, len as usize));
        f
    }

    #[tokio::test]
    async fn frames_are_counted_from_the_bytes_read_with_the_handshake_and_pings_fall_between_them() {
        let (client_far, client_near) = pair().await;
        let (mut server_far, server_near) = pair().await;
        let first = text(120, b'a');
        // The handshake's read took the first frame's first three bytes.
        let live = Arc::new(Liveness::default());
        let piped = tokio::spawn(pipe(client_near, server_near, first[..3].to_vec(), live.clone()));
        server_far.write_all(&first[3..]).await.unwrap();
        tokio::time::sleep(PING_EVERY + Duration::from_millis(300)).await;
        let second = text(100, b'b');
        server_far.write_all(&second).await.unwrap();
        let mut got = vec![0u8; first.len() + PING.len() + second.len()];
        let mut client_far = client_far;
        client_far.read_exact(&mut got).await.unwrap();
        assert_eq!(&got[..first.len()], &first[..], "the first frame, whole");
        assert_eq!(&got[first.len()..first.len() + PING.len()], &PING, "then the ping");
        assert_eq!(&got[first.len() + PING.len()..], &second[..], "then the next frame");
        assert!(live.unanswered() > Duration::ZERO, "the ping is not answered yet");
        live.close();
        assert_eq!(piped.await.unwrap(), Closed::MadeRoom);
    }

    #[tokio::test]
    async fn a_client_message_over_the_limit_ends_the_connection_at_its_header() {
        let (mut client_far, client_near) = pair().await;
        let (server_far, server_near) = pair().await;
        let piped = tokio::spawn(pipe(client_near, server_near, Vec::new(), Arc::new(Liveness::default())));
        let mut head = vec![0x82u8, 0x80 | 127];
        head.extend_from_slice(&(60u64 << 20).to_be_bytes());
        head.extend_from_slice(&[1, 2, 3, 4]);
        client_far.write_all(&head).await.unwrap();
        assert_eq!(piped.await.unwrap(), Closed::TooLarge(60 << 20));
        drop(server_far);
    }
}
