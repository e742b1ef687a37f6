//! Driving by hand over real HTTP and WebSocket: the deadman measured from
//! the recorded ticks (a client that stops sending, one suspended with
//! SIGSTOP, one whose socket closes), the one-job rule both ways, the
//! e-stop, and go-to on the realistic twin judged by its true pose.

use crate::support;

use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use serde_json::Value;
use support::ticks::{TICK_S, Ticks, deadman};
use support::{Daemon, temp_dir};
use tokio_tungstenite::tungstenite::Message;

fn truth(d: &Daemon) -> (f64, f64, f64) {
    let (_, v) = d.get("/api/sim/truth");
    let p = &v["pose"];
    (p["x_mm"].as_f64().unwrap(), p["y_mm"].as_f64().unwrap(), p["heading_deg"].as_f64().unwrap())
}

fn forward(vy: f64, lease_ms: f64) -> String {
    format!(r#"{{"vx_mm_s":0,"vy_mm_s":{vy},"omega_deg_s":0,"lease_ms":{lease_ms}}}"#)
}

#[test]
fn a_client_that_stops_sending_stops_the_robot_at_the_lease() {
    let d = Daemon::start(&temp_dir("teleop-lease"), &[]);
    let ticks = Ticks::start(&d);
    let (x0, y0, _) = truth(&d);
    let t = Instant::now();
    while t.elapsed() < Duration::from_millis(1000) {
        let (code, v) = d.send("POST", "/api/teleop", &forward(100.0, 250.0));
        assert_eq!(code, 200, "{v}");
        assert_eq!(v["lease_ms"], 250.0);
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(800));
    let (x1, y1, _) = truth(&d);
    // 1 s at up to 100 mm/s, speeding up at the robot's 40 mm/s².
    assert!(
        y1 - y0 > 15.0 && (x1 - x0).abs() < (y1 - y0) / 5.0,
        "forward: moved ({:.1}, {:.1}) mm",
        x1 - x0,
        y1 - y0
    );
    let (_, after) = deadman(&ticks.all());
    assert!(after <= TICK_S + 0.004, "the first tick after the lease came {:.1} ms after it", after * 1e3);
    let (_, s) = d.get("/api/status");
    assert_eq!(s["teleop"]["active"], false);
    assert!(s["teleop"]["ended"].as_str().unwrap().contains("deadman"), "{}", s["teleop"]);
    // Bad commands are named and change nothing.
    let (code, v) = d.send("POST", "/api/teleop", &forward(5000.0, 250.0));
    assert_eq!(code, 422);
    assert!(v["error"].as_str().unwrap().contains("vy_mm_s"), "{v}");
}

#[test]
fn a_suspended_python_client_leaves_the_motors_at_zero_within_the_lease() {
    let d = Daemon::start(&temp_dir("teleop-sigstop"), &[]);
    let ticks = Ticks::start(&d);
    let client = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/python/mwr_client.py");
    let mut py = std::process::Command::new("python3")
        .args([client, "--url", &format!("http://{}", d.addr), "--drive", "0,80,0,30"])
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("python3");
    let first = ticks.wait(Duration::from_secs(20), |s| s.moving);
    ticks.wait(Duration::from_secs(5), |s| s.moving && s.t_s > first.t_s + 0.7);
    support::unsafe_kill(py.id(), libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(1000));
    let (lease, after) = deadman(&ticks.all());
    support::unsafe_kill(py.id(), libc::SIGKILL);
    let _ = py.wait();
    assert!(
        after <= TICK_S + 0.004,
        "motors at 0 {:.1} ms after the lease, not within one tick",
        after * 1e3
    );
    let driven = ticks.all().iter().filter(|s| s.moving).count();
    assert!(driven > 40, "the client drove {driven} ticks before it was stopped");
    eprintln!("deadman: lease ended at {lease:.3} s, motors 0 on the tick {:.1} ms after it", after * 1e3);
}

#[test]
fn the_teleop_websocket_drives_and_closing_it_stops_at_once() {
    let d = Daemon::start(&temp_dir("teleop-ws"), &[]);
    let ticks = Ticks::start(&d);
    let addr = d.addr.clone();
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let closed_at = rt.block_on(async move {
        let (mut ws, _) =
            tokio_tungstenite::connect_async(format!("ws://{addr}/api/teleop/ws")).await.unwrap();
        for _ in 0..8 {
            ws.send(Message::Text(forward(100.0, 2000.0).into())).await.unwrap();
            let Some(Ok(Message::Text(r))) = ws.next().await else { panic!("no answer") };
            let r: Value = serde_json::from_str(&r).unwrap();
            assert_eq!((r["ok"].as_bool(), r["lease_ms"].as_f64()), (Some(true), Some(2000.0)), "{r}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        ws.send(Message::Text("{\"vy_mm_s\": \"fast\"}".into())).await.unwrap();
        let Some(Ok(Message::Text(r))) = ws.next().await else { panic!("no answer") };
        let r: Value = serde_json::from_str(&r).unwrap();
        assert_eq!(r["ok"], false);
        assert!(r["error"].as_str().unwrap().contains("not a teleop command"), "{r}");
        ws.close(None).await.unwrap();
        Instant::now()
    });
    std::thread::sleep(Duration::from_millis(500));
    let all = ticks.all();
    let lease = all.iter().filter_map(|s| s.lease_until_s).fold(f64::NEG_INFINITY, f64::max);
    let last_moving = all.iter().filter(|s| s.moving).map(|s| s.t_s).fold(f64::NEG_INFINITY, f64::max);
    assert!(
        last_moving < lease - 1.5,
        "closing the socket stops the robot, not its 2 s lease: last drive {:.2} s before the lease's end",
        lease - last_moving
    );
    assert!(closed_at.elapsed() < Duration::from_secs(5));
    let (_, s) = d.get("/api/status");
    assert!(s["teleop"]["ended"].as_str().unwrap().contains("stopped by request"), "{}", s["teleop"]);
}

#[test]
fn teleop_and_runs_refuse_each_other_and_the_estop_stops_teleop_at_once() {
    let d = Daemon::start(&temp_dir("teleop-jobs"), &[]);
    let ticks = Ticks::start(&d);
    let path = d.line(0.0, 300.0);
    assert_eq!(d.send("POST", "/api/teleop", &forward(60.0, 2000.0)).0, 200);
    let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#));
    assert_eq!(code, 409, "{v}");
    assert!(v["error"].as_str().unwrap().contains("teleop session"), "{v}");
    let (code, v) = d.send("POST", "/api/goto", r#"{"x_mm":10,"y_mm":10}"#);
    assert_eq!(code, 409, "{v}");
    ticks.wait(Duration::from_secs(5), |s| s.moving);
    let (code, v) = d.send("POST", "/api/estop", "");
    assert_eq!(code, 200);
    let stopped_at = v["stopped_at_s"].as_f64().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let late: Vec<f64> =
        ticks.all().iter().filter(|s| s.t_s >= stopped_at && s.moving).map(|s| s.t_s).collect();
    assert!(late.is_empty(), "ticks driving after the e-stop: {late:?}");
    let (code, v) = d.send("POST", "/api/teleop", &forward(60.0, 250.0));
    assert_eq!(code, 409);
    assert!(v["error"].as_str().unwrap().contains("e-stop"), "{v}");
    assert_eq!(d.send("POST", "/api/estop/clear", "{}").0, 200);
    let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#));
    assert_eq!(code, 201, "{v}");
    let (code, v) = d.send("POST", "/api/teleop", &forward(60.0, 250.0));
    assert_eq!(code, 409, "{v}");
    assert!(v["error"].as_str().unwrap().contains("run"), "{v}");
    assert_eq!(d.send("POST", &format!("/api/runs/{}/stop", v_id(&d)), "{}").0, 200);
}

/// The running run's id.
fn v_id(d: &Daemon) -> i64 {
    d.get("/api/status").1["run"]["id"].as_i64().unwrap()
}

fn wait_run(d: &Daemon, id: i64) -> Value {
    d.wait_for(&format!("/api/runs/{id}"), Duration::from_secs(120), |r| r["state"] != "running")
}

fn heading_off(a: f64, b: f64) -> f64 {
    (a - b + 540.0).rem_euclid(360.0) - 180.0
}

#[test]
fn goto_ends_within_3_mm_and_1_degree_of_its_target_and_back_at_the_start() {
    let d = Daemon::start(&temp_dir("goto"), &[]);
    // A run of a user's path first: its start is where "back to start" goes.
    let (code, v) = d.send("POST", "/api/goto/start", "{}");
    assert_eq!(code, 404, "nothing to go back to yet: {v}");
    let path = d.line(0.0, 120.0);
    let (_, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#));
    let run = v["id"].as_i64().unwrap();
    assert_eq!(wait_run(&d, run)["state"], "completed");
    let (_, tel) = d.get_raw(&format!("/api/runs/{run}/telemetry"));
    let t0: Value = serde_json::from_slice(tel.split(|b| *b == b'\n').next().unwrap()).unwrap();
    let start =
        (t0["x_mm"].as_f64().unwrap(), t0["y_mm"].as_f64().unwrap(), t0["heading_deg"].as_f64().unwrap());
    let mut worst = (0.0f64, 0.0f64);
    for (x, y, h, ctl) in
        [(90.0, 60.0, 90.0, "lag_plus"), (-40.0, 100.0, -45.0, "lag"), (-40.0, 100.0, 30.0, "ik")]
    {
        let (code, v) = d.send(
            "POST",
            "/api/goto",
            &format!(r#"{{"x_mm":{x},"y_mm":{y},"heading_deg":{h},"controller":"{ctl}"}}"#),
        );
        assert_eq!(code, 201, "{v}");
        let r = wait_run(&d, v["id"].as_i64().unwrap());
        assert_eq!(r["state"], "completed", "{r}");
        let (tx, ty, th) = truth(&d);
        let (e, eh) = ((tx - x).hypot(ty - y), heading_off(th, h).abs());
        eprintln!("go to ({x}, {y}) at {h}° with {ctl}: true pose {e:.2} mm and {eh:.2}° off");
        assert!(e <= 3.0 && eh <= 1.0, "go to ({x}, {y}, {h}°): true pose {e:.2} mm, {eh:.2}° off");
        worst = (worst.0.max(e), worst.1.max(eh));
    }
    let (code, v) = d.send("POST", "/api/goto/start", "{}");
    assert_eq!(code, 201, "{v}");
    assert_eq!(wait_run(&d, v["id"].as_i64().unwrap())["state"], "completed");
    let (tx, ty, th) = truth(&d);
    let (e, eh) = ((tx - start.0).hypot(ty - start.1), heading_off(th, start.2).abs());
    eprintln!(
        "back to start: {e:.2} mm and {eh:.2}° off; the go-tos' worst {:.2} mm, {:.2}°",
        worst.0, worst.1
    );
    assert!(e <= 3.0 && eh <= 1.0, "back at the start: {e:.2} mm, {eh:.2}° off");
    // The go-tos' paths are kept for their runs but not listed.
    let (_, paths) = d.get("/api/paths");
    assert_eq!(paths["paths"].as_array().unwrap().len(), 1, "{paths}");
    let (code, v) = d.send("POST", "/api/goto", r#"{"x_mm":1e6,"y_mm":0}"#);
    assert_eq!(code, 422);
    assert!(v["error"].as_str().unwrap().contains("x_mm"), "{v}");
}
