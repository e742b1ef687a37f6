//! `mwr serve` over real HTTP and WebSocket, with the embedded twin (the
//! daemon issue's *Done when*).
//!
//! The daemons here run with `--stale-ms 250`: CI machines are VMs whose
//! CPUs the host pauses for tens of milliseconds at a time, and a run that
//! must complete should not be failed by the machine. Link-loss detection
//! itself is exercised by cutting the link for seconds.

use crate::support;

use std::sync::Arc;
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use mwr::control::linearizer::Linearizer;
use mwr::control::path::Path;
use mwr::control::run::RunConfig;
use mwr::geometry::Vec2;
use mwr::harness::{Harness, HarnessError};
use mwr::sim::TwinConfig;
use mwr::supervisor::RunStart;
use serde_json::{Value, json};
use support::{Daemon, temp_dir};
use tokio_tungstenite::tungstenite::Message;

const STALE: [&str; 2] = ["--stale-ms", "250"];

/// The next text message of a WebSocket stream.
async fn next_text<S>(ws: &mut S) -> Option<String>
where
    S: futures_util::Stream<Item = Result<Message, tokio_tungstenite::tungstenite::Error>> + Unpin,
{
    loop {
        match ws.next().await? {
            Ok(Message::Text(t)) => return Some(t.to_string()),
            Ok(_) => continue,
            Err(_) => return None,
        }
    }
}

fn run_state(d: &Daemon, id: i64) -> Value {
    d.get(&format!("/api/runs/{id}")).1
}

#[test]
fn upload_run_stream_complete_and_download() {
    let d = Daemon::start(&temp_dir("run"), &STALE);
    let path = d.line(0.0, 60.0);
    let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path},"controller":"lag_plus"}}"#));
    assert_eq!(code, 201, "{v}");
    let id = v["id"].as_i64().unwrap();

    // Watch it stream over the WebSocket.
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let msgs: Vec<Value> = rt.block_on(async {
        let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{}/api/ws", d.addr)).await.unwrap();
        let mut out = Vec::new();
        while out.len() < 40 {
            let t = tokio::time::timeout(Duration::from_secs(5), next_text(&mut ws)).await.unwrap().unwrap();
            out.push(serde_json::from_str(&t).unwrap());
        }
        out
    });
    let with_run: Vec<&Value> = msgs.iter().filter(|m| m["run_id"] == id).collect();
    assert!(!with_run.is_empty(), "no tick carried the run id");
    for m in &with_run {
        assert!(m["x_mm"].is_number() && m["heading_deg"].is_number());
        assert!(m["ref_x_mm"].is_number() && m["error_mm"].is_number() && m["run_t_s"].is_number());
        assert!((1..=4).all(|w| m[format!("pwm{w}")].is_number()), "{m}");
        assert_eq!(m["link_state"], "ready");
    }
    let ts: Vec<f64> = msgs.iter().map(|m| m["t_s"].as_f64().unwrap()).collect();
    assert!(ts.windows(2).all(|w| w[1] > w[0]), "ticks in order");

    let done = d.wait_for(&format!("/api/runs/{id}"), Duration::from_secs(30), |r| r["state"] != "running");
    assert_eq!(done["state"], "completed", "{done}");
    let m = &done["metrics"];
    for k in ["iae_mm_s", "ise_mm2_s", "iae", "ise", "max_error_mm", "rms_error_mm", "duration_s"] {
        assert!(m[k].is_number(), "metric {k} missing: {m}");
    }
    assert!(m["duration_s"].as_f64().unwrap() > 2.0 && m["max_error_mm"].as_f64().unwrap() < 10.0, "{m}");

    let (code, csv) = d.get_raw(&format!("/api/runs/{id}/telemetry?format=csv"));
    assert_eq!(code, 200);
    let csv = String::from_utf8(csv).unwrap();
    let mut lines = csv.lines();
    assert!(lines.next().unwrap().starts_with("t_s,run_id,run_t_s,x_mm,y_mm,heading_deg"));
    let rows = lines.count();
    assert!(rows > 100, "{rows} telemetry rows");
    let (code, nd) = d.get_raw(&format!("/api/runs/{id}/telemetry?format=ndjson"));
    assert_eq!(code, 200);
    let nd = String::from_utf8(nd).unwrap();
    assert_eq!(nd.lines().count(), rows);
    let first: Value = serde_json::from_str(nd.lines().next().unwrap()).unwrap();
    assert!(first["error_mm"].is_number());
    let (_, list) = d.get("/api/runs");
    assert_eq!(list["runs"][0]["id"], id);
}

/// A smooth path facing along itself, through the API: stored as given,
/// previewed, refused with the field named when its headings do not fit,
/// driven with the profile reference to completion, its heading reference
/// in the telemetry and its heading error in the metrics.
#[test]
fn a_smooth_path_that_turns_the_robot_through_the_api() {
    let d = Daemon::start(&temp_dir("turning"), &STALE);
    let body = json!({ "name": "turning", "points": [[0, 0], [0, 80], [80, 120]], "smooth": true,
        "heading": { "mode": "tangent" } });
    let (code, preview) = d.send("POST", "/api/paths/preview", &body.to_string());
    assert_eq!(code, 200, "{preview}");
    let (code, v) = d.send("POST", "/api/paths", &body.to_string());
    assert_eq!(code, 201, "{v}");
    let id = v["id"].as_i64().unwrap();
    let (_, p) = d.get(&format!("/api/paths/{id}"));
    assert_eq!(
        (&p["smooth"], &p["heading"]["mode"], p["n_points"].as_u64()),
        (&json!(true), &json!("tangent"), Some(3))
    );
    assert_eq!(p["curve"], preview["curve"], "the stored path is rebuilt as previewed");
    let marks = p["heading_marks"].as_array().unwrap();
    assert!(marks.len() > 5 && marks[0][2].as_f64().unwrap().abs() < 1.0, "starts facing +y: {:?}", marks[0]);

    for (bad, names) in [
        (
            json!({ "name": "x", "points": [[0, 0], [0, 9]], "heading": { "mode": "waypoints", "headings_deg": [90] } }),
            "1 entries for 2 points",
        ),
        (
            json!({ "name": "x", "points": [[0, 0], [0, 9]], "heading": { "mode": "waypoints", "headings_deg": [null, 400] } }),
            "heading.headings_deg[1]",
        ),
        (
            json!({ "name": "x", "preset": { "kind": "eight" }, "heading": { "mode": "waypoints", "headings_deg": [] } }),
            "needs `points`",
        ),
        (
            json!({ "name": "x", "points": [[0, 0], [0, 9]], "heading": { "mode": "spin" } }),
            "unknown mode `spin`",
        ),
    ] {
        for at in ["/api/paths", "/api/paths/preview"] {
            let (code, e) = d.send("POST", at, &bad.to_string());
            assert_eq!(code, 422, "{at} {bad}: {e}");
            assert!(
                e["error"].as_str().unwrap_or_default().contains(names),
                "{at}: {e} should name {names:?}"
            );
        }
    }

    let (code, v) = d.send(
        "POST",
        "/api/runs",
        &json!({ "path_id": id, "controller": "lag_plus", "reference": "profile" }).to_string(),
    );
    assert_eq!(code, 201, "{v}");
    let run = v["id"].as_i64().unwrap();
    let done = d.wait_for(&format!("/api/runs/{run}"), Duration::from_secs(60), |r| r["state"] != "running");
    assert_eq!(done["state"], "completed", "{done}");
    let m = &done["metrics"];
    assert!(m["heading_max_error_deg"].as_f64().unwrap() < 5.0, "{m}");
    assert!(m["heading_iae_deg_s"].as_f64().unwrap() > 0.0, "{m}");
    let (_, csv) = d.get_raw(&format!("/api/runs/{run}/telemetry?format=csv"));
    let csv = String::from_utf8(csv).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|c| *c == "ref_heading_deg").expect("a ref_heading_deg column");
    let turned = csv
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(col)?.parse::<f64>().ok())
        .fold(0.0f64, |a, h| a.max(-h));
    assert!(turned > 30.0, "the reference turned the robot clockwise toward +x: at most {turned:.1}°");
}

#[test]
fn no_subcommand_starts_the_daemon_with_the_twin() {
    let d = Daemon::start_without_subcommand(&temp_dir("plain"), &STALE);
    let (code, s) = d.get("/api/status");
    assert_eq!(code, 200);
    assert_eq!(s["link"]["state"], "ready");
    assert_eq!(s["sim"], true);
}

#[test]
fn estop_stops_the_wheels_aborts_and_latches() {
    let d = Daemon::start(&temp_dir("estop"), &STALE);
    let path = d.line(270.0, 300.0);
    let (_, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path},"reference":"step"}}"#));
    let id = v["id"].as_i64().unwrap();
    // Wait until the twin's wheels are really turning.
    d.wait_for("/api/sim/truth", Duration::from_secs(10), |t| {
        t["wheels"]["surface_mm_s"]
            .as_array()
            .is_some_and(|w| w.iter().any(|x| x.as_f64().unwrap().abs() > 10.0))
    });
    let (code, _) = d.send("POST", "/api/estop", "{}");
    assert_eq!(code, 200);
    let t0 = Instant::now();
    d.wait_for("/api/sim/truth", Duration::from_secs(2), |t| {
        t["wheels"]["surface_mm_s"]
            .as_array()
            .is_some_and(|w| w.iter().all(|x| x.as_f64().unwrap().abs() < 0.5))
    });
    eprintln!("wheels stopped {:.0} ms after the e-stop", t0.elapsed().as_secs_f64() * 1e3);
    let r = run_state(&d, id);
    assert_eq!(r["state"], "aborted");
    assert!(r["reason"].as_str().unwrap().contains("e-stop"), "{r}");
    let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#));
    assert_eq!(code, 409, "new runs refused while latched: {v}");
    assert!(v["error"].as_str().unwrap().contains("e-stop"));
    d.send("POST", "/api/estop/clear", "{}");
    let (code, _) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#));
    assert_eq!(code, 201);
    // A second run while one is active: 409.
    let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#));
    assert_eq!(code, 409, "{v}");
}

#[test]
fn a_cut_link_aborts_the_run_and_comes_back_by_itself() {
    let d = Daemon::start(&temp_dir("cut"), &STALE);
    let path = d.line(0.0, 300.0);
    let (_, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#));
    let id = v["id"].as_i64().unwrap();
    std::thread::sleep(Duration::from_millis(800));
    let (code, v) = d.send("POST", "/api/sim/faults", r#"{"kind":"link_cut","duration_s":2.0}"#);
    assert_eq!(code, 200, "{v}");
    let r = d.wait_for(&format!("/api/runs/{id}"), Duration::from_secs(5), |r| r["state"] != "running");
    assert_eq!(r["state"], "aborted");
    assert!(r["reason"].as_str().unwrap().contains("stale"), "{r}");
    let s = d.wait_for("/api/status", Duration::from_secs(3), |s| s["link"]["state"] != "ready");
    assert!(s["link"]["state"] == "stale" || s["link"]["state"] == "handshaking", "{s}");
    let s = d.wait_for("/api/status", Duration::from_secs(10), |s| s["link"]["state"] == "ready");
    assert!(s["link"]["reconnects"].as_u64().unwrap() >= 1, "{s}");
    // And it drives again.
    let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#));
    assert_eq!(code, 201, "{v}");
}

#[test]
fn kill_9_mid_run_is_found_interrupted_with_its_telemetry() {
    let data = temp_dir("kill9");
    let d = Daemon::start(&data, &STALE);
    let path = d.line(0.0, 300.0);
    let (_, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#));
    let id = v["id"].as_i64().unwrap();
    std::thread::sleep(Duration::from_millis(2500));
    d.kill9();
    let d = Daemon::start(&data, &STALE);
    let r = run_state(&d, id);
    assert_eq!(r["state"], "interrupted", "{r}");
    let (_, csv) = d.get_raw(&format!("/api/runs/{id}/telemetry?format=csv"));
    let rows = String::from_utf8(csv).unwrap().lines().count() - 1;
    // 2.5 s at 15 ms is ~166 ticks; at most one 250 ms batch may be lost.
    assert!(rows >= 100, "only {rows} telemetry rows survived");
    assert!(r["metrics"]["duration_s"].as_f64().unwrap() > 1.5, "{r}");
    // The recording was cut short too; the restart recovered it, and it
    // lost no more than the telemetry did (give or take one flush, 17 ticks).
    let (code, mcap) = d.get_raw(&format!("/api/runs/{id}/recording.mcap"));
    assert_eq!(code, 200);
    let rec = mwr::dash::replay::read(&mcap).expect("the recovered recording reads");
    let ticks = rec.run_ticks().count();
    assert!(ticks + 17 >= rows, "{ticks} recorded ticks, {rows} telemetry rows");
    let again = mwr::dash::replay::replay(&rec, None).unwrap();
    assert!(again.max_position_diff_mm <= 1e-9, "{}", again.max_position_diff_mm);
    let aside = std::fs::read_dir(data.join("recordings").join("damaged")).map(|d| d.count()).unwrap_or(0);
    assert_eq!(aside, 1, "the cut original is kept in recordings/damaged/");
}

#[test]
fn sigterm_stops_the_robot_and_exits_cleanly() {
    let data = temp_dir("term");
    let mut d = Daemon::start(&data, &STALE);
    let path = d.line(0.0, 300.0);
    let (_, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#));
    let id = v["id"].as_i64().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    support::unsafe_kill(d.child.id(), 15);
    let status = d.child.wait().unwrap();
    assert!(status.success(), "exit status {status}");
    let d = Daemon::start(&data, &STALE);
    let r = run_state(&d, id);
    assert_eq!(r["state"], "aborted", "{r}");
    assert!(r["reason"].as_str().unwrap().contains("shutting down"), "{r}");
}

#[test]
fn auth_with_a_token() {
    let data = temp_dir("auth");
    // Non-loopback without a token: refused, with the reason.
    let err = Daemon::try_start(&data, &["--bind", "0.0.0.0:0"]).err().expect("must refuse to start");
    assert!(err.contains("token"), "{err}");
    let d = Daemon::start(&data, &["--bind", "0.0.0.0:0", "--token", "s3cret"]);
    let body = r#"{"name":"l","preset":{"kind":"line","alpha0_deg":0}}"#;
    let anon = |m: &str, p: &str, b: Option<&[u8]>| support::request(&d.addr, m, p, b, &[]).unwrap().0;
    assert_eq!(anon("POST", "/api/paths", Some(body.as_bytes())), 401);
    assert_eq!(d.send_with("POST", "/api/paths", body, &[("Authorization", "Bearer nope")]).0, 401);
    assert_eq!(d.send_with("POST", "/api/paths", body, &[("Authorization", "Bearer s3cret")]).0, 201);
    assert_eq!(anon("GET", "/api/paths", None), 401, "reads need the token too");
    assert_eq!(anon("GET", "/api/status", None), 401);
    assert_eq!(anon("GET", "/metrics", None), 401);
    assert_eq!(anon("GET", "/api/health", None), 200, "health does not");
    assert_eq!(anon("GET", "/", None), 200, "nor does the web UI's page");
    assert_eq!(anon("POST", "/api/estop", Some(b"{}")), 401);
    assert_eq!(
        d.send_with("GET", "/api/status", "", &[("Authorization", "bearer s3cret")]).0,
        200,
        "scheme case"
    );
    assert_eq!(anon("GET", "/api/ws", None), 401, "the WebSocket needs the token too");
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    rt.block_on(async {
        assert!(tokio_tungstenite::connect_async(format!("ws://{}/api/ws", d.addr)).await.is_err());
        assert!(
            tokio_tungstenite::connect_async(format!("ws://{}/api/ws?token=s3cret", d.addr)).await.is_ok()
        );
    });
}

#[test]
fn validation_names_the_problem() {
    let d = Daemon::start(&temp_dir("valid"), &STALE);
    let big = format!(r#"{{"name":"x","points":[{}]}}"#, vec!["[-12345.678,98765.432]"; 200_000].join(","));
    assert!(big.len() > 4 << 20);
    let (code, v) = d.send("POST", "/api/paths", &big);
    assert_eq!(code, 413, "{v}");
    assert!(v["error"].as_str().unwrap().contains("too large"), "{v}");
    let cases: &[(&str, &str, u16, &str)] = &[
        ("/api/paths", r#"{"name":"x","points":[[0,0],[NaN,1]]}"#, 400, "JSON"),
        ("/api/paths", r#"{"name":"x","points":[[0,0],[1e999,1]]}"#, 400, "JSON"),
        ("/api/paths", r#"{"name":"x","points":[]}"#, 422, "points"),
        ("/api/paths", r#"{"name":"x","points":[[1,1],[1,1e6]]}"#, 422, "points[1]"),
        ("/api/paths", r#"{"name":"","points":[[0,0],[1,1]]}"#, 422, "name"),
        ("/api/paths", r#"{"name":"x","preset":{"kind":"circle","radius_mm":-5}}"#, 422, "radius_mm"),
        ("/api/paths", r#"{"name":"x","points":[[0,0],["a",1]]}"#, 422, "points"),
        ("/api/runs", r#"{"path_id":999}"#, 404, "path_id"),
        ("/api/runs", r#"{"path_id":1,"pos_kp":-1}"#, 422, "pos_kp"),
        ("/api/runs", r#"{"path_id":1,"speed_mm_s":500}"#, 409, "speed_mm_s"),
        ("/api/runs", r#"{"path_id":1,"speed_mm_s":5000}"#, 422, "speed_mm_s"),
        ("/api/runs", r#"{"path_id":1,"controller":"pid"}"#, 422, "controller"),
        (
            "/api/config",
            r#"{"controller":"lag","reference":"ramp","speed_mm_s":20,"pos_kp":2,"head_kp":99}"#,
            422,
            "head_kp",
        ),
        ("/api/config", r#"{"gains":{"pos_kp":2}}"#, 422, "gains"),
        ("/api/sim/faults", r#"{"kind":"mouse_lifted","mouse":5,"duration_s":1}"#, 422, "mouse"),
        ("/api/calibration/run", r#"{"settle_s":-1}"#, 422, "settle_s"),
        ("/api/calibration/run", r#"{"pwm_from":200,"pwm_to":100}"#, 422, "pwm_from"),
    ];
    d.line(0.0, 100.0);
    for (path, body, code, word) in cases {
        let method = if *path == "/api/config" { "PUT" } else { "POST" };
        let (got, v) = d.send(method, path, body);
        assert_eq!(got, *code, "{path} {body}: {v}");
        let msg = v["error"].as_str().unwrap_or_default();
        assert!(msg.contains(word), "{path} {body}: error `{msg}` should name {word}");
    }
    // The rule is the supervisor's: a run started through the lockstep
    // harness is refused in the same words as through the API.
    let (code, v) = d.send("POST", "/api/runs", r#"{"path_id":1,"pos_kp":50}"#);
    assert_eq!(code, 422, "{v}");
    assert_eq!(harness_refusal(RunConfig { pos_kp: 50.0, ..RunConfig::default() }), v["error"], "{v}");
    let (code, v) = d.send("POST", "/api/runs", r#"{"path_id":1,"speed_mm_s":500}"#);
    assert_eq!(code, 409, "{v}");
    assert_eq!(harness_refusal(RunConfig { speed_mm_s: 500.0, ..RunConfig::default() }), v["error"], "{v}");
    let many = format!(r#"{{"name":"x","points":[{}]}}"#, vec!["[1.5,2]"; 100_001].join(","));
    let (code, v) = d.send("POST", "/api/paths", &many);
    assert_eq!(code, 422, "{v}");
    assert!(v["error"].as_str().unwrap().contains("100000"));
    // The documented 100,000 points fit with realistic decimals (2.3 MB).
    let pts: Vec<String> = (0..100_000)
        .map(|i| format!("[{:.3},{:.3}]", -12345.678 + i as f64 * 0.25, 98765.432 - i as f64 * 0.5))
        .collect();
    let full = format!(r#"{{"name":"x","points":[{}]}}"#, pts.join(","));
    assert!(full.len() > 2 << 20);
    let (code, v) = d.send("POST", "/api/paths", &full);
    assert_eq!(code, 201, "{v}");
    assert_eq!(d.get("/api/runs/12345").0, 404);
    assert_eq!(d.get("/api/nope").0, 404);
    // The daemon is still fine.
    assert_eq!(d.get("/api/health").0, 200);
}

/// Why the lockstep harness refuses to start a run with `cfg` on the default twin.
fn harness_refusal(cfg: RunConfig) -> String {
    let mut h = Harness::with_defaults(TwinConfig::default(), Linearizer::paper()).unwrap();
    let path = Arc::new(Path::new(vec![Vec2::new(0.0, 0.0), Vec2::new(0.0, 100.0)]).unwrap());
    let refused = h.run(RunStart { id: 1, path_id: 1, path, cfg, plan: None }, 1.0, |_| {}).unwrap_err();
    assert!(matches!(refused, HarnessError::Refused(_)), "{refused:?}");
    refused.to_string()
}

#[test]
fn every_documented_operation_exists_and_metrics_are_exported() {
    let d = Daemon::start(&temp_dir("docs"), &STALE);
    let (code, doc) = d.get("/api/openapi.json");
    assert_eq!(code, 200);
    let paths = doc["paths"].as_object().unwrap();
    assert!(paths.len() >= 25);
    for (path, ops) in paths {
        for method in ops.as_object().unwrap().keys() {
            let url = path.replace("{id}", "1").replace("{name}", "fits.svg");
            let (code, body) =
                support::request(&d.addr, &method.to_uppercase(), &url, Some(b"{}"), &[]).unwrap();
            let text = String::from_utf8_lossy(&body);
            assert!(code != 405 && !text.contains("no endpoint"), "{method} {path}: {code} {text}");
        }
    }
    let (code, docs) = d.get_raw("/api/docs");
    assert_eq!(code, 200);
    assert!(String::from_utf8_lossy(&docs).contains("openapi.json"));
    let (_, m) = d.get_raw("/metrics");
    let m = String::from_utf8(m).unwrap();
    for name in [
        "mwr_loop_jitter_seconds_bucket",
        "mwr_loop_overruns_total",
        "mwr_loop_missed_ticks_total",
        "mwr_link_frames_ok_total",
        "mwr_link_reconnects_total",
    ] {
        assert!(m.contains(name), "/metrics lacks {name}");
    }
}

/// A run is retuned live through its own endpoint; the defaults for new
/// runs are a separate thing, changed only by `PUT /api/config`, and have
/// the shape of a run's `config`.
#[test]
fn gains_speed_and_controller_tune_the_active_run_live() {
    let d = Daemon::start(&temp_dir("tune"), &STALE);
    let path = d.line(0.0, 300.0);
    let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#));
    assert_eq!(code, 201);
    let id = v["id"].as_i64().unwrap();
    let before = d.get("/api/config").1;
    let body = r#"{"controller":"lag_plus","speed_mm_s":12,"pos_kp":3.5,"head_kp":0.5}"#;
    let (code, v) = d.send("PUT", &format!("/api/runs/{id}/tuning"), body);
    assert_eq!(code, 200, "{v}");
    let s = d.wait_for("/api/status", Duration::from_secs(3), |s| s["run"]["tuning"]["pos_kp"] == 3.5);
    let t = &s["run"]["tuning"];
    assert_eq!(t["controller"], "lag_plus");
    assert_eq!(t["speed_mm_s"], 12.0);
    assert_eq!(t["head_kp"], 0.5);
    assert_eq!(d.get("/api/config").1, before, "retuning a run leaves the defaults alone");
    // A part left out keeps its value.
    let (code, v) = d.send("PUT", &format!("/api/runs/{id}/tuning"), r#"{"head_kp":0.8}"#);
    assert_eq!(code, 200, "{v}");
    assert_eq!((v["pos_kp"].as_f64(), v["head_kp"].as_f64()), (Some(3.5), Some(0.8)));
    // A run that is not running is not retuned.
    let (code, v) = d.send("PUT", "/api/runs/9999/tuning", r#"{"pos_kp":1}"#);
    assert_eq!(code, 404, "{v}");
    // The defaults: the shape of a run's config, gains at the top level.
    let (code, v) = d.send("PUT", "/api/config", r#"{"controller":"ik","pos_kp":2.5}"#);
    assert_eq!(code, 200, "{v}");
    let config = d.get("/api/config").1;
    assert_eq!((config["controller"].as_str(), config["pos_kp"].as_f64()), (Some("ik"), Some(2.5)));
    let run = d.get(&format!("/api/runs/{id}")).1;
    let keys = |v: &Value| {
        let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
        k.sort();
        k
    };
    assert_eq!(keys(&config), keys(&run["config"]), "one shape: {config} vs {}", run["config"]);
}

#[test]
fn calibration_through_the_api_from_start_to_active() {
    let d = Daemon::start(&temp_dir("calapi"), &STALE);
    // A short sweep (7 PWM values, short steps) to keep the test brief. The
    // dead-zone refinement stays on: without it nothing pins the cubic below
    // the first moving PWM (~25 mm/s) and the fit may swing there.
    let cfg = r#"{"pwm_from":50,"pwm_to":250,"pwm_step":40,"step_s":0.6,"settle_s":0.3,"activate":true}"#;
    let (code, v) = d.send("POST", "/api/calibration/run", cfg);
    assert_eq!(code, 202, "{v}");
    assert!(v["estimated_s"].as_f64().unwrap() > 0.0 && v["area_mm"][0].as_f64().unwrap() > 0.0);
    let (code, _) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{}}}"#, d.line(0.0, 50.0)));
    assert_eq!(code, 409, "no run while calibrating");
    let s =
        d.wait_for("/api/status", Duration::from_secs(5), |s| s["calibration"]["job"]["state"] == "running");
    // 50..250 by 40 and 255: 7 PWMs, and ⌈log₂ 40⌉ = 6 refinement rounds, × 4 actuations.
    let total = s["calibration"]["job"]["progress"]["steps_total"].as_u64().unwrap();
    assert_eq!(total, 52, "{s}");
    let mut totals = std::collections::BTreeSet::new();
    let job = d.wait_for("/api/calibration/run", Duration::from_secs(300), |v| {
        if let Some(t) = v["job"]["progress"]["steps_total"].as_u64() {
            totals.insert(t);
        }
        matches!(v["job"]["state"].as_str(), Some("done") | Some("failed"))
    });
    assert_eq!(totals.into_iter().collect::<Vec<_>>(), vec![total], "the step count is fixed from the start");
    assert_eq!(job["job"]["state"], "done", "{job}");
    assert_eq!(job["job"]["active"], true, "`activate: true` made it active: {job}");
    let (_, active) = d.get("/api/calibration");
    assert_eq!(active["stored_id"], job["job"]["calibration_id"], "{active}");
    let id = job["job"]["calibration_id"].as_i64().unwrap();
    let (_, file) = d.get(&format!("/api/calibrations/{id}"));
    for a in ["W1W4_F", "W1W4_B", "W2W3_F", "W2W3_B"] {
        assert!(file["actuations"][a]["r2"].as_f64().unwrap() > 0.95, "{a}: {}", file["actuations"][a]);
    }
    let (code, svg) = d.get_raw(&format!("/api/calibrations/{id}/plots/fits.svg"));
    assert_eq!(code, 200);
    assert!(String::from_utf8_lossy(&svg).starts_with("<svg"));
    let s =
        d.wait_for("/api/status", Duration::from_secs(3), |s| s["calibration"]["name"] != "paper eqs. 9-12");
    assert!(s["calibration"]["name"].as_str().unwrap().starts_with("calibration"), "{s}");
    let (code, v) = d.send("POST", &format!("/api/calibrations/{id}/activate"), "{}");
    assert_eq!(code, 200, "{v}");
}

#[test]
fn every_rejection_is_json_with_the_documented_status() {
    let d = Daemon::start(&temp_dir("errors"), &STALE);
    let big = vec![b' '; (4 << 20) + 10];
    let cases: Vec<(&str, &str, Option<&[u8]>, u16)> = vec![
        ("GET", "/api/runs/abc", None, 400),
        ("GET", "/api/runs?limit=many", None, 400),
        ("GET", "/api/runs?limit=0", None, 422),
        ("GET", "/api/runs/1/telemetry?format=xml", None, 400),
        ("GET", "/api/calibrations/1/plots/nope.svg", None, 400),
        ("GET", "/api/ws", None, 426),
        ("GET", "/api/nope", None, 404),
        ("GET", "/nope.html", None, 404),
        ("DELETE", "/api/status", None, 405),
        ("POST", "/api/paths", Some(&big), 413),
        ("POST", "/api/paths", Some(b"{\"name\":\"x\",\"points\":[[0,0]]} xyz"), 400),
        ("PUT", "/api/config", Some(b"[\"ik\",\"step\",5,2,1]"), 422),
        ("POST", "/api/calibration/run", Some(b"[1,2]"), 422),
    ];
    for (method, path, body, want) in cases {
        let (code, bytes) = support::request(&d.addr, method, path, body, &[]).unwrap();
        let v: Value = serde_json::from_slice(&bytes)
            .unwrap_or_else(|_| panic!("{method} {path}: not JSON: {}", String::from_utf8_lossy(&bytes)));
        assert_eq!(code, want, "{method} {path}: {v}");
        assert!(v["error"].as_str().is_some_and(|e| !e.is_empty()), "{method} {path}: {v}");
    }
    // The document covers every status seen above for its operations.
    let (_, doc) = d.get("/api/openapi.json");
    let responses = |path: &str, method: &str| doc["paths"][path][method]["responses"].clone();
    for (path, method, code) in [
        ("/api/runs/{id}", "get", "400"),
        ("/api/runs", "get", "422"),
        ("/api/paths", "post", "413"),
        ("/api/ws", "get", "426"),
    ] {
        assert!(responses(path, method)[code].is_object(), "{method} {path} does not document {code}");
    }
}

/// `mwr calibrate --sim --twin-out` fits a twin from the sweep, and `mwr
/// serve --twin-from` simulates the calibrated robot: it comes up, and a
/// line run on it completes; a calibration without steps is refused with a
/// clear message.
#[test]
fn a_twin_fitted_from_a_calibration_serves_and_drives() {
    let dir = temp_dir("twinfrom");
    let (cal, twin) = (dir.join("cal.json"), dir.join("twin.json"));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mwr"))
        .args(["calibrate", "--sim", "--out", cal.to_str().unwrap(), "--twin-out", twin.to_str().unwrap()])
        .args(["--plots", dir.join("plots").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("plant: dead time"), "{stdout}");
    let t: Value = serde_json::from_str(&std::fs::read_to_string(&twin).unwrap()).unwrap();
    assert_eq!(t["preset"], "ideal");
    assert!(t["actuators"]["pair_imbalance_fixed"].is_array(), "{t}");
    let (data, data2) = (dir.join("data"), dir.join("data2"));
    std::fs::create_dir_all(&data).unwrap();
    std::fs::create_dir_all(&data2).unwrap();
    let d = Daemon::start(&data, &["--twin-from", cal.to_str().unwrap()]);
    let id = d.line(0.0, 60.0);
    let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{id}}}"#));
    assert_eq!(code, 201, "{v}");
    let run = v["id"].as_i64().unwrap();
    let r = d.wait_for(&format!("/api/runs/{run}"), Duration::from_secs(30), |r| r["state"] != "running");
    assert_eq!(r["state"], "completed", "{r}");
    assert!(r["metrics"]["final_error_mm"].as_f64().is_some_and(|e| e < 5.0), "{r}");

    let empty = dir.join("empty.json");
    let mut f: Value = serde_json::from_str(&std::fs::read_to_string(&cal).unwrap()).unwrap();
    f["steps"] = json!([]);
    std::fs::write(&empty, f.to_string()).unwrap();
    let err = Daemon::try_start(&data2, &["--twin-from", empty.to_str().unwrap()]).err().unwrap();
    assert!(err.contains("moving steps"), "{err}");
}

/// Every address is bound before `mwr listening …` is printed: with the
/// Foxglove port taken, the daemon exits non-zero without printing it,
/// and says which flags avoid the clash.
#[test]
fn a_taken_foxglove_port_refuses_the_start_before_listening() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    let data = temp_dir("taken");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mwr"))
        .args(["serve", "--bind", "127.0.0.1:0", "--foxglove", &format!("127.0.0.1:{port}")])
        .arg("--data")
        .arg(&data)
        .current_dir(&data)
        .output()
        .unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(!out.status.success(), "started with its Foxglove port taken: {stdout}");
    assert!(!stdout.contains("mwr listening"), "printed `listening` before failing: {stdout}");
    for flag in ["--foxglove 127.0.0.1:0", "--no-foxglove"] {
        assert!(stderr.contains(flag), "the refusal does not name {flag}: {stderr}");
    }
    drop(taken);
}

/// A daemon whose output goes to a file (a service, `> serve.log 2>&1`)
/// writes plain text: no ANSI colour codes.
#[test]
fn a_log_written_to_a_file_has_no_colour_codes() {
    let data = temp_dir("log");
    let log = data.join("serve.log");
    let file = std::fs::File::create(&log).unwrap();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_mwr"))
        .args(["serve", "--bind", "127.0.0.1:0", "--foxglove", "127.0.0.1:0"])
        .arg("--data")
        .arg(&data)
        .current_dir(&data)
        .stdout(file.try_clone().unwrap())
        .stderr(file)
        .spawn()
        .unwrap();
    let t = Instant::now();
    let text = loop {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        if text.contains("robot ready") || t.elapsed() > Duration::from_secs(20) {
            break text;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let _ = child.kill();
    let _ = child.wait();
    assert!(text.contains("robot ready") && text.contains("mwr listening"), "{text}");
    assert!(!text.contains('\x1b'), "ESC in a log written to a file:\n{text}");
}
