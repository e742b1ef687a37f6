//! What the daemon holds under load, read from `/proc` while it runs: the
//! SQLite connection budget under a hundred REST clients, and the memory
//! of thirty downloads of one recording at once. (The exact figures are
//! `mwr bench perf`'s; the bounds here are wide on purpose.)

use crate::support;

use std::time::{Duration, Instant};

use mwr::bench::resources;
use support::{Daemon, temp_dir};

#[test]
fn a_hundred_clients_hold_few_descriptors_and_downloads_stream() {
    let data = temp_dir("resources");
    let d = Daemon::start(&data, &["--stale-ms", "250"]);
    d.wait_ready(Duration::from_secs(20));
    let pid = d.child.id();
    let db = data.join("mwr.db");
    // A run that goes on for minutes: its recording grows during the load.
    let (code, p) =
        d.send("POST", "/api/paths", r#"{"name":"long circle","preset":{"kind":"circle","radius_mm":1500}}"#);
    assert_eq!(code, 201, "{p}");
    let (code, run) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{}}}"#, p["id"]));
    assert_eq!(code, 201, "{run}");
    let id = run["id"].as_i64().unwrap();

    let rest =
        resources::rest_load(&d.addr, pid, &db, 100, Duration::from_secs(30), Duration::from_millis(100))
            .unwrap();
    eprintln!("{rest}");
    assert!(rest.ok > 1000 && rest.failed == 0, "{rest}");
    assert!(rest.peak.db_fds <= 10 && rest.after.db_fds <= 10, "{rest}");
    assert!(rest.after.rss_kib < rest.idle.rss_kib + 20 * 1024, "memory came back within 20 MB: {rest}");

    // 3 MB of recording: the run goes on until its file on disk is that long.
    let file = mwr::dash::recorder::path_for(&data.join("recordings"), id);
    let t = Instant::now();
    while std::fs::metadata(&file).map_or(0, |m| m.len()) < 3_000_000 {
        assert!(t.elapsed() < Duration::from_secs(120), "the recording stayed under 3 MB");
        std::thread::sleep(Duration::from_millis(200));
    }
    let (code, v) = d.send("POST", "/api/estop", "{}");
    assert_eq!(code, 200, "{v}");
    d.wait_for("/api/status", Duration::from_secs(10), |s| s["run"]["state"] != "running");

    let dl = resources::downloads(&d.addr, pid, &db, id, 30).unwrap();
    eprintln!("{dl}");
    assert_eq!(dl.complete, 30, "{dl}");
    assert!(dl.bytes >= 3_000_000, "{dl}");
    assert!(dl.rss_peak_kib < dl.rss_before_kib + 12 * 1024, "{dl}");
}
