//! The Foxglove port has the API's guards: pages of other origins,
//! `Origin: null` and foreign `Host`s are refused, a token is required when
//! one is set, half-open connections are closed and capped, and a client
//! that floods the server with bad subscriptions cannot flood the log.

use crate::support;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use support::{Daemon, temp_dir};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

/// The Foxglove server's `host:port`, as `/api/status` names it.
fn foxglove(d: &Daemon) -> String {
    let (_, s) = d.get("/api/status");
    s["foxglove_url"].as_str().expect("a Foxglove server").trim_start_matches("ws://").to_string()
}

/// The status line the port answers an upgrade request with.
fn answer(addr: &str, extra: &str) -> String {
    let mut c = TcpStream::connect(addr).unwrap();
    c.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let req = format!(
        "GET / HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
         Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n{extra}\r\n"
    );
    c.write_all(req.as_bytes()).unwrap();
    let mut buf = [0u8; 512];
    let n = c.read(&mut buf).unwrap_or(0);
    String::from_utf8_lossy(&buf[..n]).lines().next().unwrap_or("").to_string()
}

/// A real client: the upgrade, and the server's first message.
async fn real_client(addr: &str, query: &str) -> Result<String, String> {
    let mut req = format!("ws://{addr}/{query}").into_client_request().map_err(|e| e.to_string())?;
    req.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, _) = tokio_tungstenite::connect_async(req).await.map_err(|e| e.to_string())?;
    match tokio::time::timeout(Duration::from_secs(10), ws.next()).await {
        Ok(Some(Ok(Message::Text(t)))) => Ok(t.to_string()),
        other => Err(format!("{other:?}")),
    }
}

#[test]
fn other_origins_hosts_and_missing_tokens_are_refused() {
    let d = Daemon::start(&temp_dir("fox-guards"), &["--stale-ms", "250"]);
    let addr = foxglove(&d);
    assert!(answer(&addr, "").contains("101"), "a local tool");
    assert!(answer(&addr, "Origin: http://localhost:8080\r\n").contains("101"), "the web UI");
    for (extra, status) in [
        ("Origin: http://evil.example\r\n", "403"),
        ("Origin: null\r\n", "403"),
        ("Host: rebind.evil.example\r\n", "421"),
    ] {
        // A second Host header would be ambiguous: replace the first.
        let got = if extra.starts_with("Host") {
            let mut c = TcpStream::connect(&addr).unwrap();
            let req = format!(
                "GET / HTTP/1.1\r\n{extra}Upgrade: websocket\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
            );
            c.write_all(req.as_bytes()).unwrap();
            let mut s = String::new();
            c.read_to_string(&mut s).ok();
            s.lines().next().unwrap_or("").to_string()
        } else {
            answer(&addr, extra)
        };
        assert!(got.contains(status), "{extra:?}: {got}");
    }
    drop(d);

    let d = Daemon::start(&temp_dir("fox-token"), &["--token", "s3cret", "--stale-ms", "250"]);
    let addr = foxglove(&d);
    assert!(answer(&addr, "").contains("401"));
    assert!(answer(&addr, "Authorization: Bearer s3cret\r\n").contains("101"));
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let info = rt.block_on(real_client(&addr, "?token=s3cret")).expect("a browser-style token in the URL");
    assert!(info.contains("serverInfo"), "{info}");
    assert!(!d.logged().contains("s3cret"), "the token was logged");
}

#[test]
fn half_open_connections_are_closed_and_a_real_client_still_connects() {
    let d = Daemon::start(&temp_dir("fox-halfopen"), &["--stale-ms", "250"]);
    let addr = foxglove(&d);
    let t = Instant::now();
    let mut held: Vec<TcpStream> = (0..300).map(|_| TcpStream::connect(&addr).unwrap()).collect();
    for c in &mut held {
        c.write_all(b"GET / HTTP/1.1\r\n").unwrap();
        c.set_read_timeout(Some(Duration::from_secs(8))).unwrap();
    }
    // While they are held, a real client gets a place: one that has not
    // finished its head for a second is closed to make room.
    std::thread::sleep(Duration::from_millis(1200));
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let during = Instant::now();
    let info = rt.block_on(real_client(&addr, "")).expect("a real client among the half-open ones");
    assert!(info.contains("serverInfo"), "{info}");
    let waited = during.elapsed();
    // Every one is closed (refused at the cap, made room for, or timed
    // out): read sees EOF.
    let mut buf = [0u8; 256];
    for c in &mut held {
        while c.read(&mut buf).is_ok_and(|n| n > 0) {}
    }
    let closed_after = t.elapsed();
    assert!(closed_after < Duration::from_secs(6), "closed after {closed_after:?}");
    let info = rt.block_on(real_client(&addr, "")).expect("a real client after the flood");
    assert!(info.contains("serverInfo"), "{info}");
    eprintln!(
        "300 half-open connections: a real client among them connected in {waited:.2?}; all closed after \
         {closed_after:.2?}; a real client then connected"
    );
}

#[test]
fn a_flood_of_unknown_channels_does_not_flood_the_log() {
    // The log as a user has it: the SDK's lines at WARN and above.
    let d = Daemon::start_default_log(&temp_dir("fox-flood"), &["--stale-ms", "250"]);
    let addr = foxglove(&d);
    let before = d.logged().len();
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    // The SDK lets a client go whose answers back up (it answers each
    // unknown channel with an error status): on a busy host that happens
    // mid-flood, and the flood goes on on a new connection, as an attacker's
    // would.
    let (connections, errors) = rt.block_on(async {
        const N: u32 = 200_000;
        let (mut connections, mut errors, mut batch) = (0u32, 0u32, 0u32);
        while batch < N / 1000 && connections < 50 {
            let mut req = format!("ws://{addr}/").into_client_request().unwrap();
            req.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
            let (ws, _) = tokio_tungstenite::connect_async(req).await.unwrap();
            connections += 1;
            let (mut tx, mut rx) = ws.split();
            let reader = tokio::spawn(async move {
                let mut errors = 0u32;
                while let Ok(Some(Ok(m))) = tokio::time::timeout(Duration::from_secs(5), rx.next()).await {
                    if matches!(&m, Message::Text(t) if t.contains("Unknown channel")) {
                        errors += 1;
                    }
                }
                errors
            });
            while batch < N / 1000 {
                let subs: Vec<_> = (0..1000)
                    .map(|i| {
                        let id = batch * 1000 + i;
                        serde_json::json!({"id": id, "channelId": 1_000_000 + id})
                    })
                    .collect();
                let msg = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                if tx.send(Message::Text(msg.to_string().into())).await.is_err() {
                    break;
                }
                batch += 1;
            }
            let _ = tx.close().await;
            errors += reader.await.unwrap();
        }
        (connections, errors)
    });
    // The door reports what the budget held back once per window.
    let t = Instant::now();
    let suppressed = loop {
        let log = d.logged();
        let n: u64 = log[before..]
            .lines()
            .filter_map(|l| l.split("sdk_lines=").nth(1))
            .filter_map(|n| n.split_whitespace().next()?.parse::<u64>().ok())
            .sum();
        if n >= 100_000 || t.elapsed() > Duration::from_secs(25) {
            break n;
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    let grown = d.logged().len() - before;
    eprintln!(
        "{connections} connection(s); {errors} unknown-channel errors answered; {suppressed} SDK log lines \
         suppressed; the log grew by {grown} bytes"
    );
    // (Batches in flight when the SDK lets a connection go are never read:
    // most of the 200,000 must have been.)
    assert!(suppressed >= 100_000, "the flood did not reach the SDK's server: {suppressed} lines suppressed");
    assert!(grown < 100_000, "the log grew by {grown} bytes");
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    assert!(rt.block_on(real_client(&addr, "")).is_ok(), "a real client after the flood");
}
