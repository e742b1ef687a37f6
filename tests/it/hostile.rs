//! The daemon against a hostile tester: every observation of the safety
//! and security review, reproduced against `mwr serve` on the twin. Raw
//! requests go over plain TCP, so nothing a client library fixes for us
//! hides a problem.

use crate::support;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use serde_json::Value;
use support::{Daemon, temp_dir};

const STALE: [&str; 2] = ["--stale-ms", "250"];

/// Sends `head` (request line and headers, without the blank line) and
/// `body` over a fresh connection; returns the status and the JSON body.
fn raw(addr: &str, head: &str, body: &str) -> (u16, Value) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let req = format!("{head}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}", body.len());
    s.write_all(req.as_bytes()).unwrap();
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    let text = String::from_utf8_lossy(&out);
    let code = text.split_whitespace().nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    let json =
        text.split("\r\n\r\n").nth(1).and_then(|b| serde_json::from_str(b).ok()).unwrap_or(Value::Null);
    (code, json)
}

fn truth_moved(d: &Daemon) -> f64 {
    let (_, t) = d.get("/api/sim/truth");
    t["pose"]["x_mm"].as_f64().unwrap().hypot(t["pose"]["y_mm"].as_f64().unwrap())
}

#[test]
fn a_web_page_of_another_origin_cannot_drive_the_robot() {
    let d = Daemon::start(&temp_dir("csrf"), &STALE);
    let path = d.line(270.0, 300.0);
    let host = format!("Host: {}", d.addr);
    let run = format!(r#"{{"path_id":{path}}}"#);
    // A CORS "simple request": text/plain, no preflight.
    let (code, v) = raw(
        &d.addr,
        &format!(
            "POST /api/runs HTTP/1.1\r\n{host}\r\nOrigin: http://evil.example\r\nContent-Type: text/plain"
        ),
        &run,
    );
    assert!(code == 403 || code == 415, "{code} {v}");
    // The same with JSON from the foreign origin (a browser would preflight it; refused anyway).
    let (code, v) = raw(
        &d.addr,
        &format!(
            "POST /api/runs HTTP/1.1\r\n{host}\r\nOrigin: http://evil.example\r\nContent-Type: application/json"
        ),
        &run,
    );
    assert_eq!(code, 403, "{v}");
    assert!(v["error"].as_str().unwrap().contains("evil.example"), "{v}");
    // No Content-Type at all; an empty-body calibration start.
    let (code, v) = raw(&d.addr, &format!("POST /api/runs HTTP/1.1\r\n{host}"), &run);
    assert_eq!(code, 415, "{v}");
    let (code, v) = raw(&d.addr, &format!("POST /api/calibration/run HTTP/1.1\r\n{host}"), "");
    assert_eq!(code, 415, "{v}");
    // DNS rebinding: the page's own name, resolved to 127.0.0.1.
    let port = d.addr.rsplit(':').next().unwrap();
    let (code, v) = raw(
        &d.addr,
        &format!(
            "POST /api/runs HTTP/1.1\r\nHost: rebind.evil.example:{port}\r\nContent-Type: application/json"
        ),
        &run,
    );
    assert_eq!(code, 421, "{v}");
    let (code, _) =
        raw(&d.addr, &format!("GET /api/status HTTP/1.1\r\nHost: rebind.evil.example:{port}"), "");
    assert_eq!(code, 421, "foreign hosts cannot read either");
    // Nothing was started, nothing moved.
    let (_, runs) = d.get("/api/runs");
    assert_eq!(runs["runs"].as_array().unwrap().len(), 0, "{runs}");
    std::thread::sleep(Duration::from_millis(500));
    assert!(truth_moved(&d) < 0.5, "the robot moved");
    // The daemon's own page (same origin) and scripts (no Origin) still work.
    let (code, v) = raw(
        &d.addr,
        &format!(
            "POST /api/runs HTTP/1.1\r\n{host}\r\nOrigin: http://{}\r\nContent-Type: application/json",
            d.addr
        ),
        &run,
    );
    assert_eq!(code, 201, "{v}");
    let (code, _) =
        raw(&d.addr, &format!("POST /api/estop HTTP/1.1\r\n{host}\r\nContent-Type: application/json"), "{}");
    assert_eq!(code, 200);
    // Named origins and hosts can be allowed.
    let d2 = Daemon::start(
        &temp_dir("csrf-allow"),
        &["--allow-origin", "http://dash.lan:3000", "--allow-host", "robot.local", "--stale-ms", "250"],
    );
    let port = d2.addr.rsplit(':').next().unwrap();
    let (code, v) = raw(
        &d2.addr,
        &format!("GET /api/status HTTP/1.1\r\nHost: robot.local:{port}\r\nOrigin: http://dash.lan:3000"),
        "",
    );
    assert_eq!(code, 200, "{v}");
}

#[test]
fn absurd_calibrations_are_refused_naming_the_actuation() {
    let d = Daemon::start(&temp_dir("cal"), &STALE);
    let (_, active) = d.get("/api/calibration");
    let mut file = active["file"].clone();
    for (coeffs, want) in [
        (serde_json::json!([1e308, 1e308, 1e308, 1e308]), "0..255"),
        (serde_json::json!([0, 0, 0, 0]), "dead zone"),
    ] {
        for a in ["W1W4_F", "W2W3_B"] {
            let mut f = file.clone();
            f["actuations"][a]["coeffs"] = coeffs.clone();
            f["name"] = "bad".into();
            let (code, v) = d.send("PUT", "/api/calibration", &f.to_string());
            assert_eq!(code, 422, "{v}");
            let e = v["error"].as_str().unwrap();
            assert!(e.contains(a) && e.contains(want), "{e}");
        }
    }
    // Nothing was made active, nothing was stored.
    assert_eq!(d.get("/api/calibration").1["name"], active["name"]);
    assert_eq!(d.get("/api/calibrations").1["calibrations"].as_array().unwrap().len(), 0);
    // Names: characters counted (not bytes), at most 200, no control characters.
    file["name"] = "é".repeat(200).into();
    assert_eq!(d.send("PUT", "/api/calibration", &file.to_string()).0, 200);
    file["name"] = "x".repeat(900_000).into();
    let (code, v) = d.send("PUT", "/api/calibration", &file.to_string());
    assert_eq!(code, 422, "{v}");
    assert!(v["error"].as_str().unwrap().contains("200 characters"), "{v}");
    assert!(!d.logged().contains(&"x".repeat(1000)), "a huge name must not be logged in full");
    // The same file cannot be smuggled in at start either.
    let mut bad = file.clone();
    bad["name"] = "bad".into();
    bad["actuations"]["W1W4_B"]["coeffs"] = serde_json::json!([1e308, 1e308, 1e308, 1e308]);
    let path = temp_dir("calfile").join("bad.json");
    std::fs::write(&path, bad.to_string()).unwrap();
    let err =
        Daemon::try_start(&temp_dir("calstart"), &["--calibration", path.to_str().unwrap()]).err().unwrap();
    assert!(err.contains("W1W4_B"), "{err}");
}

#[test]
fn bodies_are_strict_json_and_every_error_names_the_field() {
    let d = Daemon::start(&temp_dir("strict"), &STALE);
    let before = d.get("/api/config").1;
    let cases: &[(&str, &str, &str, u16, &str)] = &[
        ("POST", "/api/paths", r#"{"name":"x","points":[[0,0],[1,1]]} xyz"#, 400, "JSON"),
        ("PUT", "/api/config", r#"["ik","step",5,2,1]"#, 422, "object"),
        ("POST", "/api/calibration/run", "[1,2]", 422, "object"),
        ("POST", "/api/sim/faults", r#"{"kind":"link_cut","duration_s":1,"x":1}"#, 422, "x"),
        (
            "POST",
            "/api/sim/faults",
            r#"{"kind":"mouse_slip","mouse":0,"factor":1e308,"duration_s":1}"#,
            422,
            "factor",
        ),
        (
            "POST",
            "/api/sim/faults",
            r#"{"kind":"mouse_slip","mouse":0,"factor":-5,"duration_s":1}"#,
            422,
            "factor",
        ),
        (
            "POST",
            "/api/sim/faults",
            r#"{"kind":"mouse_slip","mouse":0,"factor":"x","duration_s":1}"#,
            422,
            "factor",
        ),
        ("POST", "/api/paths", r#"{"name":"x","points":[[0,0,0],[1,1]]}"#, 422, "points"),
        ("POST", "/api/runs", r#"{"path_id":1,"controller":3}"#, 422, "controller"),
        (
            "POST",
            "/api/paths",
            r#"{"name":"x","preset":{"kind":"circle","radius_mm":"big"}}"#,
            422,
            "radius_mm",
        ),
        ("POST", "/api/paths", r#"{"name":"x","preset":{"kind":"circle","radius":5}}"#, 422, "radius"),
    ];
    let mut file = d.get("/api/calibration").1["file"].clone();
    file["extra"] = 1.into();
    let (code, v) = d.send("PUT", "/api/calibration", &file.to_string());
    assert_eq!(code, 422, "{v}");
    assert!(v["error"].as_str().unwrap().contains("unknown field `extra`"), "{v}");
    d.line(0.0, 50.0);
    for (method, path, body, code, word) in cases {
        let (got, v) = d.send(method, path, body);
        assert_eq!(got, *code, "{method} {path} {body}: {v}");
        let msg = v["error"].as_str().unwrap_or_default();
        assert!(msg.contains(word), "{method} {path} {body}: `{msg}` should name {word}");
    }
    assert_eq!(d.get("/api/config").1, before, "a refused config changed nothing");
    assert!(d.get("/api/calibration/run").1["job"].is_null(), "a refused start started nothing");
}

#[test]
fn sigterm_exits_promptly_with_idle_and_half_sent_connections() {
    let mut d = Daemon::start(&temp_dir("term"), &STALE);
    // The robot is driving when the signal comes.
    let path = d.line(270.0, 300.0);
    assert_eq!(d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#)).0, 201);
    d.wait_for("/api/sim/truth", Duration::from_secs(5), |t| {
        t["wheels"]["surface_mm_s"]
            .as_array()
            .is_some_and(|w| w.iter().any(|x| x.as_f64().unwrap().abs() > 5.0))
    });
    let mut idle = Vec::new();
    for _ in 0..1000 {
        idle.push(TcpStream::connect(&d.addr).unwrap());
    }
    let mut half = TcpStream::connect(&d.addr).unwrap();
    half.write_all(
        format!("POST /api/paths HTTP/1.1\r\nHost: {}\r\nContent-Length: 100\r\n\r\n{{\"na", d.addr)
            .as_bytes(),
    )
    .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(d.get("/api/health").0, 200, "still serving with 1001 open connections");
    let t = Instant::now();
    support::unsafe_kill(d.child.id(), 15);
    let status = loop {
        if let Some(s) = d.child.try_wait().unwrap() {
            break s;
        }
        assert!(t.elapsed() < Duration::from_secs(10), "SIGTERM: still running after 10 s");
        std::thread::sleep(Duration::from_millis(5));
    };
    let took = t.elapsed();
    eprintln!(
        "SIGTERM with 1000 idle + 1 half-sent connection: exited {status} after {:.0} ms",
        took.as_secs_f64() * 1e3
    );
    assert!(status.success(), "{status}");
    assert!(took < Duration::from_secs(3), "took {took:?}");
    std::thread::sleep(Duration::from_millis(100));
    assert!(d.logged().contains("robot confirmed motors idle"), "{}", d.logged());
    drop(idle);
}

#[test]
fn idle_and_half_sent_connections_are_closed() {
    let d = Daemon::start(&temp_dir("idle"), &STALE);
    let mut half = TcpStream::connect(&d.addr).unwrap();
    half.write_all(b"GET /api/status HTTP/1.1\r\nHost: x").unwrap();
    half.set_read_timeout(Some(Duration::from_secs(15))).unwrap();
    let t = Instant::now();
    let mut buf = [0u8; 512];
    let n = half.read(&mut buf).unwrap_or(0);
    eprintln!("a half-sent request head was answered/closed after {:.1} s", t.elapsed().as_secs_f64());
    assert!(t.elapsed() < Duration::from_secs(10), "held for {:?}", t.elapsed());
    let _ = n;
}

#[test]
fn a_second_daemon_on_the_same_data_refuses_and_leaves_the_first_alone() {
    let data = temp_dir("lock");
    let d = Daemon::start(&data, &STALE);
    let path = d.line(0.0, 300.0);
    let (_, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#));
    let id = v["id"].as_i64().unwrap();
    let err = Daemon::try_start(&data, &STALE).err().expect("the second daemon must refuse");
    assert!(err.contains(&format!("pid {}", d.child.id())) && err.contains("data directory"), "{err}");
    let r = d.get(&format!("/api/runs/{id}")).1;
    assert_eq!(r["state"], "running", "the first daemon's run is untouched: {r}");
}

#[test]
fn faults_gate_starts_and_recovery_is_automatic() {
    let d = Daemon::start(&temp_dir("gate"), &STALE);
    let path = d.line(0.0, 40.0);
    let (code, _) =
        d.send("POST", "/api/sim/faults", r#"{"kind":"mouse_unplugged","mouse":1,"duration_s":1.5}"#);
    assert_eq!(code, 200);
    let s =
        d.wait_for("/api/status", Duration::from_secs(3), |s| !s["faults"].as_array().unwrap().is_empty());
    assert!(s["faults"].to_string().contains("mouse 2 is not reporting"), "{s}");
    assert_eq!(s["mice"]["mouse2"]["timeout"], true);
    let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#));
    assert_eq!(code, 409, "{v}");
    assert!(v["error"].as_str().unwrap().contains("mouse 2"), "{v}");
    // Replugged: the fault clears by itself and the next run drives to the end.
    d.wait_for("/api/status", Duration::from_secs(5), |s| s["faults"].as_array().unwrap().is_empty());
    let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#));
    assert_eq!(code, 201, "{v}");
    let id = v["id"].as_i64().unwrap();
    let r = d.wait_for(&format!("/api/runs/{id}"), Duration::from_secs(30), |r| r["state"] != "running");
    assert_eq!(r["state"], "completed", "{r}");
}

#[test]
fn tokens_with_reserved_characters_and_any_scheme_case_work() {
    let token = "a/b@c+d=e";
    let d = Daemon::start(&temp_dir("tok"), &["--token", token, "--stale-ms", "250"]);
    let (code, _) = support::request(
        &d.addr,
        "GET",
        "/api/status",
        None,
        &[("Authorization", &format!("bEaReR {token}"))],
    )
    .unwrap();
    assert_eq!(code, 200);
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    rt.block_on(async {
        let enc = "a%2Fb%40c%2Bd%3De";
        let url = format!("ws://{}/api/ws?token={enc}", d.addr);
        assert!(tokio_tungstenite::connect_async(&url).await.is_ok(), "percent-encoded token refused");
        let url = format!("ws://{}/api/ws?token=wrong", d.addr);
        assert!(tokio_tungstenite::connect_async(&url).await.is_err());
    });
    assert!(!d.logged().contains(token), "the token was logged");
}

/// A WebSocket client that stops reading is not fed an ever older backlog:
/// the server holds about a second for it and then lets it go; a client
/// that reconnects gets the newest state.
#[test]
fn a_stalled_websocket_client_is_cut_off_and_reconnects_to_fresh_state() {
    use futures_util::StreamExt;
    let d = Daemon::start(&temp_dir("ws"), &STALE);
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    rt.block_on(async {
        let addr: std::net::SocketAddr = d.addr.parse().unwrap();
        let sock = tokio::net::TcpSocket::new_v4().unwrap();
        // A small receive buffer, like a slow embedded dashboard's.
        sock.set_recv_buffer_size(4096).unwrap();
        let stream = sock.connect(addr).await.unwrap();
        let (mut ws, _) = tokio_tungstenite::client_async(format!("ws://{}/api/ws", d.addr), stream).await.unwrap();
        let t_of = |m: tokio_tungstenite::tungstenite::Message| -> Option<f64> {
            serde_json::from_str::<Value>(m.to_text().ok()?).ok()?["t_s"].as_f64()
        };
        let first = t_of(ws.next().await.unwrap().unwrap()).unwrap();
        // Stop reading for 8 s.
        tokio::time::sleep(Duration::from_secs(8)).await;
        let mut backlog = Vec::new();
        while let Ok(Some(Ok(m))) = tokio::time::timeout(Duration::from_millis(500), ws.next()).await {
            if let Some(t) = t_of(m) {
                backlog.push(t);
            }
            if backlog.len() > 2000 {
                break; // a server that never lets go
            }
        }
        // A new connection sees the present.
        let (mut fresh, _) = tokio_tungstenite::connect_async(format!("ws://{}/api/ws", d.addr)).await.unwrap();
        let now = t_of(fresh.next().await.unwrap().unwrap()).unwrap();
        let stale = backlog.iter().filter(|t| now - **t > 1.0).count();
        eprintln!(
            "stalled for 8 s: then read {} buffered messages ({} older than 1 s, the oldest {:.1} s); fresh connection at {:.1} s",
            backlog.len(),
            stale,
            backlog.first().map_or(0.0, |t| now - t),
            now - first
        );
        // At 67 messages a second, 8 s would be 530 messages: the server kept
        // no more than about a second's worth on top of the client's own buffer.
        assert!(backlog.len() < 140, "{} messages were queued for a client that did not read", backlog.len());
        assert!(now - first > 7.5);
    });
}

/// What a person types in a hurry — `curl -X POST …/api/estop`, no body,
/// no Content-Type — stops a moving robot.
#[test]
fn a_bare_estop_stops_a_moving_twin() {
    let d = Daemon::start(&temp_dir("bare-estop"), &STALE);
    let path = d.line(0.0, 300.0);
    let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path},"speed_mm_s":30}}"#));
    assert_eq!(code, 201, "{v}");
    let id = v["id"].as_i64().unwrap();
    let t = Instant::now();
    while truth_moved(&d) < 5.0 {
        assert!(t.elapsed() < Duration::from_secs(20), "the twin did not move");
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut s = TcpStream::connect(&d.addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    s.write_all(
        format!("POST /api/estop HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n\r\n", d.addr).as_bytes(),
    )
    .unwrap();
    let mut out = String::new();
    let _ = s.read_to_string(&mut out);
    assert!(out.starts_with("HTTP/1.1 200"), "{out}");
    let r = d.wait_for(&format!("/api/runs/{id}"), Duration::from_secs(10), |r| r["state"] != "running");
    assert_eq!(r["state"], "aborted", "{r}");
    let (_, st) = d.get("/api/status");
    assert_eq!(st["estop"], true);
    // The wheels stop: once the motors have spun down, the twin's truth is at rest.
    std::thread::sleep(Duration::from_millis(1000));
    let at = truth_moved(&d);
    std::thread::sleep(Duration::from_millis(500));
    let moved = (truth_moved(&d) - at).abs();
    assert!(moved < 0.5, "moved {moved:.2} mm in 0.5 s, a second after the e-stop");
}

/// Ids are never reused: a path made after the newest was deleted gets a
/// fresh id, so an old run never points at a path it did not drive.
#[test]
fn a_deleted_paths_id_is_not_given_to_the_next() {
    let d = Daemon::start(&temp_dir("fresh-ids"), &STALE);
    let a = d.line(0.0, 50.0);
    let b = d.line(90.0, 50.0);
    let (code, v) = d.send("DELETE", &format!("/api/paths/{b}"), "");
    assert!(code == 200 || code == 204, "{code} {v}");
    let c = d.line(180.0, 50.0);
    assert!(c > b && b > a, "ids {a}, {b} (deleted), then {c}");
}

/// Concurrent descriptions: serialized and written atomically, never a
/// 500; the file holds the last one in use.
#[test]
fn concurrent_robot_descriptions_never_fail() {
    let data = temp_dir("robot-puts");
    // The daemon's default robot file: `robot.toml` in its working directory.
    let robot = data.join("robot.toml");
    let d = Daemon::start(&data, &STALE);
    let codes: Vec<u16> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..30)
            .map(|i| {
                let d = &d;
                s.spawn(move || d.send("PUT", "/api/robot", &format!(r#"{{"name":"robot {i}"}}"#)).0)
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert!(codes.iter().all(|&c| c == 200), "{codes:?}");
    let (_, now) = d.get("/api/robot");
    let file = std::fs::read_to_string(&robot).unwrap();
    let name = now["description"]["name"].as_str().unwrap_or_else(|| panic!("{now}")).to_string();
    assert!(file.contains(&format!("name = \"{name}\"")), "in use: {name}; file: {file}");
    let (code, v) = d.send("PUT", "/api/robot", r#"{"name":""}"#);
    assert_eq!(code, 422, "{v}");
    assert!(v["error"].as_str().unwrap_or_default().contains("name"), "{v}");
    let leftovers: Vec<_> = std::fs::read_dir(&data)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}
