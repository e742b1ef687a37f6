//! Nothing waits in front of the e-stop: big requests are built off the
//! API's async workers and off the control loop's thread, memory comes
//! back after a burst, the Foxglove port judges a message by its header and
//! closes clients that do not read, and the last file and disk-full cases.

use crate::support;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use mwr::bench::resources::rss_kib;
use serde_json::Value;
use support::ticks::Ticks;
use support::{Daemon, request, temp_dir};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

/// A path body of `n` points with realistic decimals (a 100,000-point one
/// is about 4 MB).
fn points_body(n: usize, smooth: bool) -> String {
    let pts: Vec<String> = (0..n)
        .map(|i| {
            let t = i as f64 * 0.01;
            format!("[{:.3},{:.3}]", 40.0 * t.cos() + t, 40.0 * t.sin())
        })
        .collect();
    format!(r#"{{"name":"big","points":[{}],"smooth":{smooth}}}"#, pts.join(","))
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// The daemon's resident memory, MB.
fn rss_mb(d: &Daemon) -> f64 {
    rss_kib(d.child.id()).unwrap() as f64 / 1024.0
}

#[test]
fn the_estop_answers_first_while_three_clients_send_big_previews() {
    let d = Daemon::start(&temp_dir("heavy-estop"), &["--stale-ms", "250"]);
    let body = Arc::new(points_body(100_000, false));
    let path = d.line(0.0, 300.0);
    // Every tick, with its PWM, as /api/ws carries it.
    let ticks = Ticks::start(&d);
    let stop = Arc::new(AtomicBool::new(false));
    let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#));
    assert_eq!(code, 201, "{v}");
    // Three clients sending 100,000-point previews, back to back.
    let (mut previews, mut busy) = (0, 0);
    let loaders: Vec<_> = (0..3)
        .map(|_| {
            let (addr, body, stop) = (d.addr.clone(), body.clone(), stop.clone());
            std::thread::spawn(move || {
                let (mut ok, mut refused) = (0, 0);
                while !stop.load(Ordering::Relaxed) {
                    match request(&addr, "POST", "/api/paths/preview", Some(body.as_bytes()), &[]) {
                        Ok((200, _)) => ok += 1,
                        Ok((503, _)) => refused += 1,
                        other => panic!("a preview: {:?}", other.map(|(c, b)| (c, b.len()))),
                    }
                }
                (ok, refused)
            })
        })
        .collect();
    // Health meanwhile.
    let health = {
        let (addr, stop) = (d.addr.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut lat = Vec::new();
            while !stop.load(Ordering::Relaxed) {
                let t = Instant::now();
                request(&addr, "GET", "/api/health", None, &[]).unwrap();
                lat.push(ms(t));
                std::thread::sleep(Duration::from_millis(20));
            }
            lat
        })
    };
    std::thread::sleep(Duration::from_millis(1500));
    // The e-stop that stops the run, then more of them for the figure.
    let mut estops = Vec::new();
    let t = Instant::now();
    let (code, v) = d.send("POST", "/api/estop", "");
    estops.push(ms(t));
    assert_eq!(code, 200, "{v}");
    let stopped_at = v["stopped_at_s"].as_f64().expect("when it stopped");
    for _ in 0..30 {
        assert_eq!(d.send("POST", "/api/estop/clear", "{}").0, 200);
        std::thread::sleep(Duration::from_millis(30));
        let t = Instant::now();
        assert_eq!(d.send("POST", "/api/estop", "").0, 200);
        estops.push(ms(t));
    }
    std::thread::sleep(Duration::from_millis(300));
    stop.store(true, Ordering::Relaxed);
    for l in loaders {
        let (ok, refused) = l.join().unwrap();
        previews += ok;
        busy += refused;
    }
    let mut health = health.join().unwrap();
    let (estop_p99, health_p99) = (percentile(&mut estops, 0.99), percentile(&mut health, 0.99));
    let ticks = ticks.all();
    let moving_after: Vec<f64> =
        ticks.iter().filter(|s| s.moving && s.t_s > stopped_at).map(|s| s.t_s).collect();
    let last_moving = ticks.iter().filter(|s| s.moving).map(|s| s.t_s).fold(f64::NAN, f64::max);
    eprintln!(
        "{previews} previews answered, {busy} refused busy; e-stop p99 {estop_p99:.1} ms (max {:.1}), \
         /api/health p99 {health_p99:.1} ms over {} requests; last tick with the motors on {:.3} s, the stop at {stopped_at:.3} s",
        estops.last().unwrap(),
        health.len(),
        last_moving
    );
    assert!(previews >= 3, "the previews were answered: {previews}");
    assert!(moving_after.is_empty(), "ticks with the motors on after the e-stop: {moving_after:?}");
    // The figures are the benchmark's (mwr bench perf); the test holds them
    // with a wide margin: 20 ms and 50 ms asked for.
    assert!(estop_p99 < 100.0, "the e-stop's p99 is {estop_p99:.1} ms");
    assert!(health_p99 < 200.0, "/api/health's p99 is {health_p99:.1} ms");
}

#[test]
fn a_run_on_100000_vertices_with_the_profile_misses_no_tick() {
    let d = Daemon::start(&temp_dir("heavy-run"), &["--stale-ms", "250"]);
    // Facing along it: the heading schedule over the whole path is built too.
    let body = points_body(100_000, false)
        .replace(r#""smooth":false"#, r#""smooth":false,"heading":{"mode":"tangent"}"#);
    let (code, v) = d.send("POST", "/api/paths", &body);
    assert_eq!(code, 201, "{v}");
    let path = v["id"].as_i64().unwrap();
    let loop_counters = |d: &Daemon| {
        let (_, s) = d.get("/api/status");
        (
            s["loop"]["missed_ticks"].as_u64().unwrap(),
            s["loop"]["overruns"].as_u64().unwrap(),
            s["loop"]["period_ms"]["max"].as_f64().unwrap(),
        )
    };
    let before = loop_counters(&d);
    let t = Instant::now();
    let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path},"reference":"profile"}}"#));
    let took = ms(t);
    assert_eq!(code, 201, "{v}");
    // The period figures are refreshed about once a second.
    std::thread::sleep(Duration::from_millis(1500));
    let after = loop_counters(&d);
    eprintln!(
        "started in {took:.0} ms; missed ticks {} → {}, overruns {} → {}, longest period {:.1} ms",
        before.0, after.0, before.1, after.1, after.2
    );
    assert_eq!(after.0, before.0, "the loop missed ticks while the run started");
    assert_eq!(after.1, before.1, "the loop overran while the run started");
    assert_eq!(d.send("POST", "/api/estop", "").0, 200);
}

#[test]
fn memory_comes_back_after_bursts_of_big_previews() {
    let d = Daemon::start(&temp_dir("heavy-rss"), &["--stale-ms", "250", "--no-foxglove"]);
    let body = Arc::new(points_body(100_000, false));
    // One first, so that what is allocated once (the pools, the page cache
    // of the binary) is in the baseline.
    assert_eq!(request(&d.addr, "POST", "/api/paths/preview", Some(body.as_bytes()), &[]).unwrap().0, 200);
    std::thread::sleep(Duration::from_millis(300));
    let start = rss_mb(&d);
    let mut after = Vec::new();
    for _ in 0..3 {
        let burst: Vec<_> = (0..10)
            .map(|_| {
                let (addr, body) = (d.addr.clone(), body.clone());
                std::thread::spawn(move || {
                    request(&addr, "POST", "/api/paths/preview", Some(body.as_bytes()), &[])
                })
            })
            .collect();
        let codes: Vec<u16> = burst.into_iter().map(|t| t.join().unwrap().unwrap().0).collect();
        assert!(codes.iter().all(|c| *c == 200 || *c == 503), "{codes:?}");
        assert!(codes.contains(&200), "{codes:?}");
        std::thread::sleep(Duration::from_millis(500));
        after.push(rss_mb(&d));
    }
    eprintln!("RSS {start:.1} MB at the start, after each burst of 10 previews: {after:.1?} MB");
    for a in &after {
        assert!(a - start < 40.0, "RSS grew from {start:.1} to {a:.1} MB");
    }
}

/// The Foxglove server's `host:port`, as `/api/status` names it.
fn foxglove(d: &Daemon) -> String {
    let (_, s) = d.get("/api/status");
    s["foxglove_url"].as_str().expect("a Foxglove server").trim_start_matches("ws://").to_string()
}

/// A WebSocket upgrade on a raw socket, its answer read; the socket is then
/// the client's.
fn upgraded(addr: &str) -> TcpStream {
    let mut c = TcpStream::connect(addr).unwrap();
    let req = format!(
        "GET / HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
         Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
    );
    c.write_all(req.as_bytes()).unwrap();
    c
}

/// A masked frame header: `opcode`, `fin`, a payload of `len` bytes.
fn frame_head(opcode: u8, fin: bool, len: u64) -> Vec<u8> {
    let mut head = vec![opcode | if fin { 0x80 } else { 0 }, 0x80 | 127];
    head.extend_from_slice(&len.to_be_bytes());
    head.extend_from_slice(&[1, 2, 3, 4]);
    head
}

/// 60 MB messages sent as 1 MB fragments — each frame well under the SDK
/// server's own frame limit (16 MB), the message under its message limit
/// (64 MB), so that it would buffer the whole of each: the door refuses a
/// message once its fragments' headers add up past 1 MiB.
#[test]
fn a_huge_foxglove_message_is_refused_from_its_header() {
    let d = Daemon::start(&temp_dir("heavy-fox-big"), &["--stale-ms", "250"]);
    let addr = foxglove(&d);
    let start = rss_mb(&d);
    let chunk = vec![0u8; 1 << 20];
    let clients: Vec<_> = (0..4)
        .map(|_| {
            let (addr, chunk) = (addr.clone(), chunk.clone());
            std::thread::spawn(move || {
                let mut c = upgraded(&addr);
                c.set_write_timeout(Some(Duration::from_secs(5))).unwrap();
                // It reads what the server sends, as a real client does (a
                // server whose writes block stops reading too).
                let mut reader = c.try_clone().unwrap();
                std::thread::spawn(move || {
                    let mut buf = vec![0u8; 1 << 16];
                    while reader.read(&mut buf).is_ok_and(|n| n > 0) {}
                });
                let mut sent = 0;
                for i in 0..60 {
                    let head = frame_head(if i == 0 { 0x2 } else { 0x0 }, i == 59, chunk.len() as u64);
                    if c.write_all(&head).is_err() || c.write_all(&chunk).is_err() {
                        break;
                    }
                    sent += chunk.len();
                }
                // Held open a while, as a client that sent it would be.
                std::thread::sleep(Duration::from_millis(500));
                sent >> 20
            })
        })
        .collect();
    let mut peak = start;
    while clients.iter().any(|c| !c.is_finished()) {
        peak = peak.max(rss_mb(&d));
        std::thread::sleep(Duration::from_millis(20));
    }
    let written: Vec<usize> = clients.into_iter().map(|c| c.join().unwrap()).collect();
    let grew = peak - start;
    eprintln!(
        "4 clients each sent a 60 MB message in 1 MB fragments; {written:?} MB went in before the door closed them; \
         RSS {start:.1} MB, at most +{grew:.1} MB meanwhile"
    );
    assert!(grew < 20.0, "RSS grew by {grew:.1} MB");
    assert!(written.iter().all(|mb| *mb < 60), "a 60 MB message went through: {written:?}");
}

/// Connects as a Foxglove client does, subscribes to `/mwr/tick`, and
/// returns how long that took and the first tick received.
async fn ticks_client(addr: &str) -> Result<(Duration, Value), String> {
    let t = Instant::now();
    let mut req = format!("ws://{addr}/").into_client_request().map_err(|e| e.to_string())?;
    req.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, _) = tokio_tungstenite::connect_async(req).await.map_err(|e| e.to_string())?;
    let connected = t.elapsed();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    while let Ok(Some(m)) = tokio::time::timeout_at(deadline, ws.next()).await {
        match m.map_err(|e| e.to_string())? {
            Message::Text(t) => {
                let v: Value = serde_json::from_str(&t).map_err(|e| e.to_string())?;
                if v["op"] == "advertise"
                    && let Some(ch) =
                        v["channels"].as_array().and_then(|c| c.iter().find(|c| c["topic"] == "/mwr/tick"))
                {
                    let sub = serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": ch["id"]}]});
                    ws.send(Message::Text(sub.to_string().into())).await.map_err(|e| e.to_string())?;
                }
            }
            Message::Binary(b) if b.first() == Some(&1) && b.len() > 13 => {
                let v: Value = serde_json::from_slice(&b[13..]).map_err(|e| e.to_string())?;
                return Ok((connected, v));
            }
            _ => {}
        }
    }
    Err("no tick within 10 s".into())
}

#[test]
fn silent_foxglove_clients_cannot_hold_the_port() {
    let d = Daemon::start(&temp_dir("heavy-fox-silent"), &["--stale-ms", "250"]);
    let addr = foxglove(&d);
    let t0 = Instant::now();
    let mut silent: Vec<TcpStream> = (0..32).map(|_| upgraded(&addr)).collect();
    std::thread::sleep(Duration::from_millis(2500));
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let (connected, tick) = rt
        .block_on(ticks_client(&addr))
        .unwrap_or_else(|e| panic!("a real client, all places taken by silent ones: {e}\n{}", d.logged()));
    assert!(connected < Duration::from_secs(3), "connected after {connected:?}");
    assert!(tick["t_s"].is_number(), "{tick}");
    // Every silent one is closed within the stated bound: a ping unanswered
    // for 10 s (frames::PONG_WITHIN), or sooner to make room.
    let mut buf = vec![0u8; 1 << 16];
    for c in &mut silent {
        c.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
        while c.read(&mut buf).is_ok_and(|n| n > 0) {}
    }
    let all_closed = t0.elapsed();
    eprintln!(
        "32 silent clients; a real client connected in {connected:.2?} and got a tick; all silent ones closed {all_closed:.1?} after they connected"
    );
    assert!(all_closed < Duration::from_secs(15), "{all_closed:?}");
}

/// With a real calibration active, a tune's twin is fitted off the API's
/// workers after the one tune is claimed: five of six concurrent starts are
/// refused at once. A tune asked to apply its gains does not apply them
/// when another calibration was made active while it ran.
#[test]
fn tunes_on_a_real_calibration_are_refused_at_once_and_never_apply_to_another() {
    use mwr::calibrate::procedure::CalibrationConfig;
    use mwr::control::linearizer::Linearizer;
    use mwr::harness::calibrate_twin;
    use mwr::sim::TwinConfig;
    let d = Daemon::start(&temp_dir("heavy-tunes"), &["--stale-ms", "250"]);
    let truth = TwinConfig { seed: 4, unit_seed: Some(4), ..TwinConfig::default() };
    let mut file = calibrate_twin(truth, CalibrationConfig::default(), Linearizer::paper(), |_| {}).unwrap();
    file.name = "A".into();
    let (code, v) = d.send("PUT", "/api/calibration", &serde_json::to_string(&file).unwrap());
    assert_eq!(code, 200, "{v}");
    let a = v["id"].as_i64().unwrap();
    let (_, before) = d.get("/api/config");
    // Long enough (a few seconds) that B is made active while it runs.
    let body = r#"{"controller":"lag","paths":["eight","infinity","line_0"],"seeds":8,"evaluations":60,"apply":true}"#;
    let answers: Vec<(u16, f64)> = (0..6)
        .map(|_| {
            let addr = d.addr.clone();
            std::thread::spawn(move || {
                let t = Instant::now();
                let (code, _) = request(&addr, "POST", "/api/tune", Some(body.as_bytes()), &[]).unwrap();
                (code, ms(t))
            })
        })
        .collect::<Vec<_>>()
        .into_iter()
        .map(|t| t.join().unwrap())
        .collect();
    let mut refused: Vec<f64> = answers.iter().filter(|(c, _)| *c == 409).map(|(_, t)| *t).collect();
    let accepted = answers.iter().filter(|(c, _)| *c == 202).count();
    eprintln!("six tunes at once: {answers:?}");
    assert_eq!((accepted, refused.len()), (1, 5), "{answers:?}");
    let slowest = percentile(&mut refused, 1.0);
    assert!(slowest < 150.0, "the 409s took up to {slowest:.1} ms (50 ms asked for)");
    // Calibration B made active while A's tune runs.
    file.name = "B".into();
    let (code, v) = d.send("PUT", "/api/calibration", &serde_json::to_string(&file).unwrap());
    assert_eq!(code, 200, "{v}");
    let j =
        d.wait_for("/api/tune", Duration::from_secs(120), |v| v["job"]["state"] != "running")["job"].clone();
    assert_eq!((j["calibration_id"].as_i64(), j["applied"].as_bool()), (Some(a), Some(false)), "{j}");
    eprintln!("the tune ended after {} s: {}", j["wall_s"], j["error"]);
    assert!(j["error"].as_str().is_some_and(|e| e.contains("not applied")), "said why: {j}");
    let (_, after) = d.get("/api/config");
    assert_eq!(after, before, "the defaults are as they were");
}
