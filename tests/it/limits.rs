//! The README's limits as a user meets them, and the last small cases of
//! the hostile review: smooth paths up to the point limit, `mwr replay` on
//! what is not a recording, refused runs that leave no trace, the line
//! preset's angle, messages that name the body's own first problem, and a
//! Prometheus histogram a scraper accepts.

use crate::support;

use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde_json::{Value, json};
use support::{Daemon, temp_dir};

const STALE: [&str; 2] = ["--stale-ms", "250"];

/// A smooth path of `n` waypoints on a slow spiral (every waypoint a few
/// mm from the last, as a drawn or exported path is).
fn smooth_body(n: usize) -> String {
    let pts: Vec<[f64; 2]> = (0..n)
        .map(|i| {
            let t = i as f64 * 0.002;
            let r = 100.0 + 2.0 * t;
            [(r * t.cos() * 1000.0).round() / 1000.0, (r * t.sin() * 1000.0).round() / 1000.0]
        })
        .collect();
    json!({ "name": "spiral", "points": pts, "smooth": true }).to_string()
}

/// Every point count the README allows is accepted with `smooth: true`:
/// the curve's sampling adapts so that the samples stay within the limit.
#[test]
fn smooth_paths_are_accepted_up_to_the_point_limit() {
    let d = Daemon::start(&temp_dir("limits-smooth"), &STALE);
    for n in [75_000, 100_000] {
        let (code, v) = d.send("POST", "/api/paths", &smooth_body(n));
        assert_eq!(code, 201, "{n} waypoints: {v}");
        let id = v["id"].as_i64().unwrap();
        let (code, p) = d.get(&format!("/api/paths/{id}"));
        assert_eq!(code, 200);
        let samples = p["curve"].as_array().map_or(0, Vec::len);
        assert_eq!(p["points"].as_array().map(Vec::len), Some(n), "the waypoints are kept");
        assert!(samples <= 100_000 && samples >= n, "{n} waypoints: {samples} samples");
        assert_eq!(d.get(&format!("/api/paths/{id}")).1, p, "built once, answered the same");
        assert_eq!(d.send("DELETE", &format!("/api/paths/{id}"), "").0, 204);
        assert_eq!(d.get(&format!("/api/paths/{id}")).0, 404, "a deleted path's kept answer is gone");
    }
    let (code, v) = d.send("POST", "/api/paths", &smooth_body(100_001));
    assert_eq!(code, 422, "{v}");
    assert!(v["error"].as_str().unwrap().contains("100000"), "{v}");
}

/// `mwr replay FILE`: its exit code, stderr and peak RSS (KiB). Spawned
/// from a small Python process, whose peak is the child's floor: a child
/// spawned from this test process would count the test process's own
/// resident memory in its peak (a vfork shares it until the exec).
fn replay_peak(file: &str) -> (i32, String, i64) {
    const WAIT: &str = "import os, sys\n\
        pid = os.posix_spawn(sys.argv[1], sys.argv[1:], os.environ)\n\
        _, status, usage = os.wait4(pid, 0)\n\
        print(os.waitstatus_to_exitcode(status), usage.ru_maxrss)\n";
    let out = Command::new("python3")
        .args(["-c", WAIT, env!("CARGO_BIN_EXE_mwr"), "replay", file])
        .stderr(Stdio::piped())
        .output()
        .expect("python3 (the test command needs it)");
    let said = String::from_utf8_lossy(&out.stdout);
    let mut figures = said.split_whitespace().map(|f| f.parse::<i64>().unwrap_or(-1));
    let (code, peak) = (figures.next().unwrap_or(-1), figures.next().unwrap_or(-1));
    (code as i32, String::from_utf8_lossy(&out.stderr).into_owned(), peak)
}

/// What is not a recording is refused before it is read: a device, and a
/// 100 MB file of zeros (exit 2, memory far below the file's size).
#[test]
fn replay_refuses_what_is_not_a_recording_before_reading_it() {
    let dir = temp_dir("limits-replay");
    let zeros = dir.join("zeros.mcap");
    std::fs::File::create(&zeros).unwrap().set_len(100 << 20).unwrap();
    for (file, says) in [("/dev/zero", "not a regular file"), (zeros.to_str().unwrap(), "no MCAP magic")] {
        let (code, err, peak_kib) = replay_peak(file);
        eprintln!(
            "mwr replay {file}: exit {code}, peak RSS {:.1} MB: {}",
            peak_kib as f64 / 1024.0,
            err.trim()
        );
        assert_eq!(code, 2, "{file}: {err}");
        assert!(err.contains(says) && err.contains(file), "{file}: {err}");
        assert!(peak_kib < 30 * 1024, "{file}: peak RSS {peak_kib} KiB");
    }
}

/// A run the daemon refuses (another is running; the e-stop is latched)
/// uses no id and is never listed, let alone as running.
#[test]
fn a_refused_run_uses_no_id_and_never_shows_as_running() {
    let d = Daemon::start(&temp_dir("limits-refused"), &STALE);
    let path = d.line(0.0, 300.0);
    let body = format!(r#"{{"path_id":{path}}}"#);
    let (code, v) = d.send("POST", "/api/runs", &body);
    assert_eq!(code, 201, "{v}");
    let first = v["id"].as_i64().unwrap();
    // A watcher lists the runs all the while.
    let stop = Arc::new(AtomicBool::new(false));
    let seen: Arc<Mutex<Vec<Value>>> = Arc::default();
    let watcher = {
        let (addr, stop, seen) = (d.addr.clone(), stop.clone(), seen.clone());
        std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                let (_, b) = support::request(&addr, "GET", "/api/runs", None, &[]).unwrap();
                let runs: Value = serde_json::from_slice(&b).unwrap();
                for r in runs.as_array().into_iter().flatten() {
                    if r["id"].as_i64() != Some(first) {
                        seen.lock().unwrap().push(r.clone());
                    }
                }
            }
        })
    };
    let refuse = |n: usize| {
        let codes: Vec<_> = (0..n)
            .map(|_| {
                let (addr, body) = (d.addr.clone(), body.clone());
                std::thread::spawn(move || {
                    support::request(&addr, "POST", "/api/runs", Some(body.as_bytes()), &[]).unwrap().0
                })
            })
            .collect::<Vec<_>>()
            .into_iter()
            .map(|t| t.join().unwrap())
            .collect();
        assert!(codes.iter().all(|c| *c == 409), "{codes:?}");
    };
    refuse(30);
    assert_eq!(d.send("POST", "/api/estop", "").0, 200);
    d.wait_for(&format!("/api/runs/{first}"), Duration::from_secs(10), |r| r["state"] != "running");
    refuse(10);
    stop.store(true, Ordering::Relaxed);
    watcher.join().unwrap();
    assert!(seen.lock().unwrap().is_empty(), "refused runs were listed: {:?}", seen.lock().unwrap());
    assert_eq!(d.send("POST", "/api/estop/clear", "{}").0, 200);
    let (code, v) = d.send("POST", "/api/runs", &body);
    assert_eq!(code, 201, "{v}");
    assert_eq!(v["id"].as_i64(), Some(first + 1), "40 refused runs used no id");
    assert_eq!(d.send("POST", "/api/estop", "").0, 200);
}

/// The small ones: the line preset's angle has a range; `heading: null`
/// and an all-null body get messages about what they sent.
#[test]
fn bodies_get_messages_about_what_they_sent() {
    let d = Daemon::start(&temp_dir("limits-small"), &STALE);
    let (code, v) = d.send(
        "POST",
        "/api/paths",
        r#"{"name":"l","preset":{"kind":"line","alpha0_deg":1e308,"length_mm":100}}"#,
    );
    assert_eq!(code, 422, "{v}");
    assert!(v["error"].as_str().unwrap().contains("alpha0_deg"), "{v}");
    let (code, v) = d.send("POST", "/api/paths", r#"{"name":"l","points":[[0,0],[100,0]],"heading":null}"#);
    assert!(code == 422 || code == 400, "{code} {v}");
    let e = v["error"].as_str().unwrap();
    assert!(e.contains("heading") && !e.contains("missing field `mode`"), "{v}");
    let (code, v) =
        d.send("POST", "/api/paths", r#"{"name":null,"points":null,"heading":null,"smooth":null}"#);
    assert!(code == 422 || code == 400, "{code} {v}");
    assert!(v["error"].as_str().unwrap().contains("name"), "the body's first field: {v}");
}

/// `/metrics`' jitter histogram is a valid cumulative histogram at every
/// scrape: buckets never decrease, `+Inf` equals the count, and it has a sum.
#[test]
fn the_jitter_histogram_is_cumulative_at_every_scrape() {
    let d = Daemon::start(&temp_dir("limits-metrics"), &STALE);
    for _ in 0..50 {
        let (code, body) = d.get_raw("/metrics");
        assert_eq!(code, 200);
        let text = String::from_utf8(body).unwrap();
        let value = |line: &str| line.rsplit(' ').next().unwrap().parse::<f64>().unwrap();
        let buckets: Vec<f64> =
            text.lines().filter(|l| l.starts_with("mwr_loop_jitter_seconds_bucket")).map(value).collect();
        let count = text.lines().find(|l| l.starts_with("mwr_loop_jitter_seconds_count")).map(value);
        let sum = text.lines().find(|l| l.starts_with("mwr_loop_jitter_seconds_sum")).map(value);
        assert!(buckets.windows(2).all(|w| w[0] <= w[1]), "not cumulative: {buckets:?}");
        assert_eq!(buckets.last().copied(), count, "+Inf is the count");
        assert!(sum.is_some_and(|s| s >= 0.0), "a sum: {sum:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}
