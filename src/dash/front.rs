//! The Foxglove port's front door: it reads each connection's upgrade
//! request and hands the connection to the SDK's server, which listens on a
//! private loopback port behind it.
//!
//! Why a door of our own: the `foxglove` crate's server accepts only the
//! subprotocol names `foxglove.sdk.v1` and `foxglove.sdk.v1.1` and answers
//! anything else with a bare `400` and a log line that says only "handshake
//! failed". The protocol it speaks under `foxglove.sdk.v1` is the one
//! older clients know as `foxglove.websocket.v1` (Lichtblick before 1.21,
//! every tool on `@foxglove/ws-protocol` ≤ 0.8 by default), so the door
//! offers the server the new name and answers the client with the old one;
//! a client that offers neither gets a `400` whose body, and the daemon's
//! log, say which apps and versions work. It also bounds what a connection
//! may cost before it is a WebSocket: a request head of at most
//! [`MAX_HEAD`] bytes, read within [`HANDSHAKE_TIMEOUT`], and at most
//! [`MAX_CONNECTIONS`] connections at once — and after ([`super::frames`]):
//! a client's message judged by its frame header, a client that does not
//! read closed. While every place is taken, a connection that has not
//! shown it reads for [`super::frames::STALE_AFTER`] (a head not yet sent,
//! a ping not answered) is closed to make room for a new one.
//!
//! And it applies the API's guards, which the SDK's server has none of
//! ([`crate::access`]): the `Host` must name this port (421 otherwise: DNS
//! rebinding), a browser page must be served from this machine, be the
//! Foxglove web app or be allowed with `--allow-origin` (403; `Origin: null`
//! too), and with a token set the client must present it (401), as
//! `Authorization: Bearer …` or, from a browser, `?token=…` in the URL.
//! Refusals are logged within a [`LogBudget`], and so are the SDK's own
//! lines ([`super::log_budget::sdk_filter`]), whose suppressed count the
//! door reports every [`super::log_budget::WINDOW_S`] seconds.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::task::JoinSet;

use super::frames::{Liveness, STALE_AFTER};
use super::log_budget::{LogBudget, WINDOW_S, take_sdk_suppressed};
use crate::access::{Access, Allowed, bearer, query_token, token_ok};

/// Who the door lets in, besides clients on this machine.
#[derive(Debug, Clone, Default)]
pub struct DoorPolicy {
    /// Extra hosts and origins (`--allow-host`, `--allow-origin`).
    pub allowed: Allowed,
    /// The daemon's token: required of every client when set.
    pub token: Option<String>,
}

/// The subprotocol names the SDK's server accepts.
pub const SDK_SUBPROTOCOLS: [&str; 2] = ["foxglove.sdk.v1.1", "foxglove.sdk.v1"];
/// The same protocol's name before the SDK renamed it.
pub const OLD_SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// The apps that connect, for the log and the `400`'s body.
pub const WHICH_APPS: &str = "the Foxglove app (app.foxglove.dev or desktop, current), Lichtblick 1.21 or later \
     (foxglove.sdk.v1; earlier Lichtblick releases connect too, under foxglove.websocket.v1), and tools on \
     @foxglove/ws-protocol";

/// Longest request head read before the connection is refused.
pub const MAX_HEAD: usize = 16 * 1024;
/// Time a client has to send its request head.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(5);
/// Connections served at once; more are refused with `503`.
pub const MAX_CONNECTIONS: usize = 32;

/// What the door decided about one request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Offer {
    /// The client offers a name the server takes: passed on as it is.
    Current,
    /// The client offers only the old name: renamed on the way in and back.
    Old,
    /// Neither: refused, with what the client offered (empty: no header).
    Unsupported(Vec<String>),
}

/// The subprotocols a request head offers, in order.
pub fn offered(head: &str) -> Vec<String> {
    head.split("\r\n")
        .skip(1)
        .filter_map(|line| line.split_once(':'))
        .filter(|(name, _)| name.trim().eq_ignore_ascii_case("sec-websocket-protocol"))
        .flat_map(|(_, value)| value.split(','))
        .map(|p| p.trim().to_string())
        .filter(|p| !p.is_empty())
        .collect()
}

/// What to do with a request that offers `protocols`.
pub fn classify(protocols: &[String]) -> Offer {
    if protocols.iter().any(|p| SDK_SUBPROTOCOLS.contains(&p.as_str())) {
        Offer::Current
    } else if protocols.iter().any(|p| p == OLD_SUBPROTOCOL) {
        Offer::Old
    } else {
        Offer::Unsupported(protocols.to_vec())
    }
}

/// `head` with every `Sec-WebSocket-Protocol` header replaced by one that
/// offers `to`.
pub fn rename_offer(head: &str, to: &str) -> String {
    let mut out = String::with_capacity(head.len());
    let mut renamed = false;
    for (i, line) in head.split("\r\n").enumerate() {
        let is_protocol = i > 0
            && line
                .split_once(':')
                .is_some_and(|(n, _)| n.trim().eq_ignore_ascii_case("sec-websocket-protocol"));
        if is_protocol {
            if !renamed {
                out.push_str("Sec-WebSocket-Protocol: ");
                out.push_str(to);
                out.push_str("\r\n");
                renamed = true;
            }
            continue;
        }
        out.push_str(line);
        out.push_str("\r\n");
    }
    // `split` yields an empty piece after each CRLF; the head keeps its end.
    out.truncate(out.len() - 2);
    out
}

/// The value of header `name` in a request head (the first one).
pub fn header<'h>(head: &'h str, name: &str) -> Option<&'h str> {
    head.split("\r\n")
        .skip(1)
        .filter_map(|line| line.split_once(':'))
        .find(|(n, _)| n.trim().eq_ignore_ascii_case(name))
        .map(|(_, v)| v.trim())
}

/// Why the guards refuse a request: the status line and the reason.
pub fn refused_by(head: &str, access: &Access, token: Option<&str>) -> Option<(&'static str, String)> {
    let host = header(head, "host").unwrap_or("");
    if !access.host_ok(host) {
        return Some((
            "421 Misdirected Request",
            format!(
                "Host `{host}` is not this Foxglove server ({}); connect to its address or localhost, or start \
                 mwr with --allow-host",
                access.bind()
            ),
        ));
    }
    if let Some(origin) = header(head, "origin")
        && !access.dashboard_origin(origin)
    {
        return Some((
            "403 Forbidden",
            format!(
                "pages of origin `{origin}` may not read the robot; pages served from this machine and the \
                 Foxglove app may, and --allow-origin adds others"
            ),
        ));
    }
    if let Some(token) = token {
        let target = head.split(' ').nth(1).unwrap_or("");
        let presented = header(head, "authorization")
            .and_then(bearer)
            .map(str::to_string)
            .or_else(|| target.split_once('?').and_then(|(_, q)| query_token(q)));
        if !presented.is_some_and(|p| token_ok(&p, token)) {
            return Some((
                "401 Unauthorized",
                "this daemon has a token: send `Authorization: Bearer <token>`, or add `?token=<token>` to the \
                 WebSocket URL"
                    .to_string(),
            ));
        }
    }
    None
}

/// Where the request head ends (just past its blank line), if it has.
fn head_end(buf: &[u8]) -> Option<usize> {
    buf.windows(4).position(|w| w == b"\r\n\r\n").map(|i| i + 4)
}

/// The plain-text reply that refuses a connection.
fn refusal(status: &str, body: &str) -> String {
    format!(
        "HTTP/1.1 {status}\r\nContent-Type: text/plain; charset=utf-8\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
}

/// Why a connection did not become a WebSocket.
#[derive(Debug, thiserror::Error)]
enum DoorError {
    #[error("no request head within {0:?}")]
    Timeout(Duration),
    #[error("the request head is over {MAX_HEAD} bytes")]
    TooLarge,
    #[error("the connection closed before its request head ended")]
    Closed,
    #[error("the request head is not UTF-8")]
    NotText,
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

/// Reads up to and including the blank line; returns the head and any
/// bytes read past it.
async fn read_head<S: AsyncRead + Unpin>(s: &mut S) -> Result<(String, Vec<u8>), DoorError> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 2048];
    loop {
        let n = s.read(&mut chunk).await?;
        if n == 0 {
            return Err(DoorError::Closed);
        }
        buf.extend_from_slice(&chunk[..n]);
        if let Some(end) = head_end(&buf) {
            let rest = buf.split_off(end);
            let head = String::from_utf8(buf).map_err(|_| DoorError::NotText)?;
            return Ok((head, rest));
        }
        if buf.len() > MAX_HEAD {
            return Err(DoorError::TooLarge);
        }
    }
}

/// The door: accepts on `listener`, serves each connection through
/// `upstream` (the SDK's server), until the task is aborted (which drops
/// every connection with it).
pub async fn serve(listener: TcpListener, upstream: SocketAddr, policy: DoorPolicy) {
    let bind = listener.local_addr().unwrap_or(upstream);
    let door = Arc::new(Door {
        access: Access::new(bind, policy.allowed),
        token: policy.token,
        budget: std::sync::Mutex::new((std::time::Instant::now(), LogBudget::default())),
    });
    let open = Arc::new(AtomicUsize::new(0));
    let mut places: Vec<std::sync::Weak<Liveness>> = Vec::new();
    let mut connections = JoinSet::new();
    let mut summary = tokio::time::interval(Duration::from_secs_f64(WINDOW_S));
    loop {
        let accepted = tokio::select! {
            a = listener.accept() => a,
            _ = summary.tick() => {
                door.report_suppressed();
                continue;
            }
        };
        let (mut client, peer) = match accepted {
            Ok(c) => c,
            Err(e) => {
                tracing::warn!(error = %e, "foxglove: accept failed");
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        while connections.try_join_next().is_some() {}
        places.retain(|w| w.strong_count() > 0);
        if open.load(Ordering::Relaxed) >= MAX_CONNECTIONS && make_room(&places) {
            if door.may_log() {
                tracing::info!(%peer, "foxglove: every place was taken: closed one that does not read to make room");
            }
        } else if open.load(Ordering::Relaxed) >= MAX_CONNECTIONS {
            if door.may_log() {
                tracing::warn!(%peer, limit = MAX_CONNECTIONS, "foxglove: refused a connection: the limit is reached");
            }
            let reply = refusal("503 Service Unavailable", "mwr: too many Foxglove connections at once\n");
            connections.spawn(async move {
                let _ = client.write_all(reply.as_bytes()).await;
            });
            continue;
        }
        open.fetch_add(1, Ordering::Relaxed);
        let open = open.clone();
        let door = door.clone();
        let live = Arc::new(Liveness::default());
        // Until its head is in, a connection has not shown it reads.
        live.pinged();
        places.push(Arc::downgrade(&live));
        connections.spawn(async move {
            match connection(client, peer, upstream, &door, live).await {
                Err(e) if door.may_log() => {
                    tracing::info!(%peer, error = %e, "foxglove: a connection ended before it was a WebSocket");
                }
                Ok(Some(why)) if door.may_log() => tracing::info!(%peer, "foxglove: closed a client: {why}"),
                _ => {}
            }
            open.fetch_sub(1, Ordering::Relaxed);
        });
    }
}

/// Closes the connection that has gone longest without showing it reads,
/// if that is at least [`STALE_AFTER`]; whether one was.
fn make_room(places: &[std::sync::Weak<Liveness>]) -> bool {
    let stalest = places
        .iter()
        .filter_map(std::sync::Weak::upgrade)
        .filter(|l| !l.closing())
        .max_by_key(|l| l.unanswered());
    match stalest {
        Some(l) if l.unanswered() >= STALE_AFTER => {
            l.close();
            true
        }
        _ => false,
    }
}

/// What every connection shares: the guards and the log's budget.
struct Door {
    access: Access,
    token: Option<String>,
    budget: std::sync::Mutex<(std::time::Instant, LogBudget)>,
}

impl Door {
    /// Whether a line about a connection may be logged now.
    fn may_log(&self) -> bool {
        self.budget.lock().is_ok_and(|mut b| {
            let now = b.0.elapsed().as_secs_f64();
            b.1.allow(now)
        })
    }

    /// One line for what the budgets held back since the last report.
    fn report_suppressed(&self) {
        let door = self.budget.lock().map(|mut b| b.1.take_suppressed()).unwrap_or(0);
        let sdk = take_sdk_suppressed();
        if door + sdk > 0 {
            tracing::warn!(
                door_lines = door,
                sdk_lines = sdk,
                "foxglove: log lines suppressed in the last {WINDOW_S} s (a client sends what is refused)"
            );
        }
    }
}

/// One connection: its head read and judged, then frames both ways; why
/// the door closed it, if it did.
async fn connection(
    mut client: TcpStream,
    peer: SocketAddr,
    upstream: SocketAddr,
    door: &Door,
    live: Arc<Liveness>,
) -> Result<Option<super::frames::Closed>, DoorError> {
    let head = tokio::time::timeout(HANDSHAKE_TIMEOUT, read_head(&mut client));
    let (head, rest) = tokio::select! {
        h = head => h.map_err(|_| DoorError::Timeout(HANDSHAKE_TIMEOUT))??,
        _ = live.closed() => return Ok(Some(super::frames::Closed::MadeRoom)),
    };
    if let Some((status, why)) = refused_by(&head, &door.access, door.token.as_deref()) {
        if door.may_log() {
            tracing::warn!(%peer, status, "foxglove: refused a connection: {why}");
        }
        client.write_all(refusal(status, &format!("mwr: {why}\n")).as_bytes()).await?;
        return Ok(None);
    }
    let offer = classify(&offered(&head));
    let rename = offer == Offer::Old;
    let head = match offer {
        Offer::Current => head,
        Offer::Old => {
            tracing::debug!(
                %peer,
                "foxglove: a client offered only {OLD_SUBPROTOCOL} (Lichtblick before 1.21, @foxglove/ws-protocol \
                 0.8 by default): serving it the same protocol, which the SDK calls foxglove.sdk.v1"
            );
            rename_offer(&head, SDK_SUBPROTOCOLS[1])
        }
        Offer::Unsupported(p) => {
            let offered = if p.is_empty() { "none".to_string() } else { p.join(", ") };
            if door.may_log() {
                tracing::warn!(
                    %peer,
                    %offered,
                    "foxglove: refused a client that offers no Foxglove subprotocol; {WHICH_APPS} connect"
                );
            }
            let body = format!(
                "mwr's Foxglove server speaks the Foxglove WebSocket protocol ({}, or {OLD_SUBPROTOCOL}); this \
                 request offered {offered}. Connect with {WHICH_APPS}.\n",
                SDK_SUBPROTOCOLS[1]
            );
            client.write_all(refusal("400 Bad Request", &body).as_bytes()).await?;
            return Ok(None);
        }
    };
    let mut server = TcpStream::connect(upstream).await?;
    server.write_all(head.as_bytes()).await?;
    server.write_all(&rest).await?;
    // The server's answer; renamed when the client offered the old name (it
    // must hear the name it offered). Bytes after it are the first frames,
    // passed on by the pipe, which counts frames from them.
    let (answer, after) = read_head(&mut server).await?;
    let answer = if rename { rename_offer(&answer, OLD_SUBPROTOCOL) } else { answer };
    client.write_all(answer.as_bytes()).await?;
    live.ponged();
    match super::frames::pipe(client, server, after, live).await {
        super::frames::Closed::Ended => Ok(None),
        why => Ok(Some(why)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OLD: &str = "GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n\
                       Upgrade: websocket\r\n\r\n";

    #[test]
    fn reads_every_offered_name() {
        let head = "GET / HTTP/1.1\r\nsec-websocket-protocol: a, foxglove.sdk.v1\r\nSEC-WEBSOCKET-PROTOCOL: b\r\n\r\n";
        assert_eq!(offered(head), ["a", "foxglove.sdk.v1", "b"]);
        assert_eq!(classify(&offered(head)), Offer::Current);
        assert_eq!(classify(&offered(OLD)), Offer::Old);
        assert_eq!(classify(&offered("GET / HTTP/1.1\r\nHost: x\r\n\r\n")), Offer::Unsupported(vec![]));
        assert_eq!(classify(&["foxglove.sdk.v2".into()]), Offer::Unsupported(vec!["foxglove.sdk.v2".into()]));
    }

    #[test]
    fn renames_the_offer_and_keeps_the_rest() {
        let renamed = rename_offer(OLD, "foxglove.sdk.v1");
        assert_eq!(
            renamed,
            "GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\nUpgrade: websocket\r\n\r\n"
        );
        assert_eq!(head_end(renamed.as_bytes()), Some(renamed.len()));
        assert_eq!(offered(&renamed), ["foxglove.sdk.v1"]);
    }

    #[test]
    fn the_guards_refuse_other_hosts_origins_and_missing_tokens() {
        let access = Access::new("127.0.0.1:8765".parse().unwrap(), Allowed::default());
        let head = |extra: &str| format!("GET /?token=s%3D HTTP/1.1\r\nHost: 127.0.0.1:8765\r\n{extra}\r\n");
        assert_eq!(refused_by(&head(""), &access, None), None);
        assert_eq!(refused_by(&head("Origin: http://localhost:8080\r\n"), &access, None), None);
        assert_eq!(refused_by(&head("Origin: https://app.foxglove.dev\r\n"), &access, None), None);
        for (extra, status) in
            [("Origin: http://evil.example\r\n", "403 Forbidden"), ("Origin: null\r\n", "403 Forbidden")]
        {
            assert_eq!(refused_by(&head(extra), &access, None).map(|r| r.0), Some(status), "{extra}");
        }
        let rebound = "GET / HTTP/1.1\r\nHost: rebind.evil.example:8765\r\n\r\n";
        assert_eq!(refused_by(rebound, &access, None).map(|r| r.0), Some("421 Misdirected Request"));
        assert_eq!(refused_by(&head(""), &access, Some("s=")), None, "the query's token");
        let bare = "GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\n\r\n";
        assert_eq!(refused_by(bare, &access, Some("s=")).map(|r| r.0), Some("401 Unauthorized"));
        let bearer = "GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\nAuthorization: Bearer s=\r\n\r\n";
        assert_eq!(refused_by(bearer, &access, Some("s=")), None);
    }

    #[tokio::test]
    async fn refuses_an_endless_head() {
        let (mut a, mut b) = tokio::io::duplex(64 * 1024);
        let writer = tokio::spawn(async move {
            let _ = a.write_all(b"GET / HTTP/1.1\r\n").await;
            let _ = a.write_all(&vec![b'x'; MAX_HEAD + 10]).await;
        });
        assert!(matches!(read_head(&mut b).await, Err(DoorError::TooLarge)));
        writer.abort();
    }
}
