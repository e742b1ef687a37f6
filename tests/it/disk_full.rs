//! A full disk is a fault: the run that cannot be stored ends `failed`
//! with the cause, the motors stop, `status.faults` names it, the log says
//! it a few times (not once per batch), and it clears when space is back.

use crate::support;

use std::process::Command;
use std::time::{Duration, Instant};

use support::{Daemon, temp_dir};

/// A tmpfs of `size` at `dir`, unmounted on drop; `None` where this user
/// may not mount (the test then says SKIPPED).
struct Tmpfs(std::path::PathBuf);

impl Tmpfs {
    fn mount(dir: &std::path::Path, size: &str) -> Option<Tmpfs> {
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Tmpfs(dir.to_path_buf()))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

/// Free bytes on the filesystem of `dir`.
fn free_bytes(dir: &std::path::Path) -> u64 {
    let out = Command::new("df").args(["-B1", "--output=avail"]).arg(dir).output().unwrap();
    String::from_utf8_lossy(&out.stdout).lines().nth(1).and_then(|l| l.trim().parse().ok()).unwrap_or(0)
}

#[test]
fn a_full_disk_fails_the_run_and_clears_when_space_is_back() {
    let data = temp_dir("disk-full");
    let Some(_fs) = Tmpfs::mount(&data, "8m") else {
        eprintln!("SKIPPED: cannot mount a tmpfs here (not root?)");
        return;
    };
    let d = Daemon::start(&data, &["--stale-ms", "250"]);
    let path = d.line(0.0, 300.0);
    // Leave about 256 kB: the run's recording and telemetry fill it in a second or two.
    let filler = data.join("filler");
    let leave = 256 * 1024;
    let fill = free_bytes(&data).saturating_sub(leave);
    std::fs::write(&filler, vec![0u8; fill as usize]).ok();
    let before = d.logged().len();
    let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path},"speed_mm_s":30}}"#));
    assert_eq!(code, 201, "{v}");
    let id = v["id"].as_i64().unwrap();
    let t = Instant::now();
    let s = d.wait_for("/api/status", Duration::from_secs(60), |s| s["run"]["state"] != "running");
    let took = t.elapsed();
    assert_eq!(s["run"]["id"], id, "{s}");
    assert_eq!(s["run"]["state"], "failed", "{s}");
    let reason = s["run"]["reason"].as_str().unwrap_or_default();
    assert!(reason.starts_with("storage: "), "{reason}");
    let faults: Vec<&str> = s["faults"].as_array().unwrap().iter().filter_map(|f| f.as_str()).collect();
    assert!(faults.iter().any(|f| f.starts_with("storage: ")), "{faults:?}");
    // Motors at zero: once they have spun down the twin is at rest.
    let at = |d: &Daemon| {
        let (_, t) = d.get("/api/sim/truth");
        (t["pose"]["x_mm"].as_f64().unwrap(), t["pose"]["y_mm"].as_f64().unwrap())
    };
    std::thread::sleep(Duration::from_millis(1000));
    let a = at(&d);
    std::thread::sleep(Duration::from_millis(500));
    let b = at(&d);
    assert!((a.0 - b.0).hypot(a.1 - b.1) < 0.5, "still moving: {a:?} → {b:?}");
    // One truth while the disk is full: the run is failed everywhere.
    let (_, r) = d.get(&format!("/api/runs/{id}"));
    assert_eq!(r["state"], "failed", "the run says {r}");
    assert_eq!(r["reason"].as_str(), Some(reason), "{r}");
    let (_, list) = d.get("/api/runs");
    assert_eq!(list["runs"][0]["state"], "failed", "{list}");
    // No new job, path or setting while the disk is full: 409, naming the fault.
    let (code, v) = d.send("POST", "/api/runs", &format!(r#"{{"path_id":{path}}}"#));
    assert_eq!(code, 409, "a run on a full disk: {v}");
    assert!(v["error"].as_str().unwrap_or("").starts_with("storage: "), "{v}");
    let (code, v) = d.send("POST", "/api/paths", r#"{"name":"p","points":[[0,0],[10,0]]}"#);
    assert_eq!(code, 409, "a path on a full disk: {v}");
    assert!(v["error"].as_str().unwrap_or("").contains("storage"), "{v}");
    let (_, before_cfg) = d.get("/api/config");
    let (code, v) = d.send("PUT", "/api/config", r#"{"pos_kp": 3}"#);
    assert_eq!(code, 409, "a setting that cannot be saved is refused: {v}");
    let (_, after_cfg) = d.get("/api/config");
    assert_eq!(after_cfg, before_cfg, "nothing changed that was not saved");
    let lines: Vec<String> = d.logged()[before..]
        .lines()
        .filter(|l| l.contains("disk") || l.contains("storage") || l.contains("write"))
        .map(str::to_string)
        .collect();
    assert!(lines.len() <= 10, "{} lines about it:\n{}", lines.len(), lines.join("\n"));
    // Space back: the fault clears, runs may start again.
    std::fs::remove_file(&filler).unwrap();
    let s = d.wait_for("/api/status", Duration::from_secs(10), |s| {
        s["faults"]
            .as_array()
            .is_some_and(|f| f.iter().all(|f| !f.as_str().unwrap_or("").starts_with("storage")))
    });
    // Nothing lost: the run's end, which the full disk refused, is stored now.
    let r = d.wait_for(&format!("/api/runs/{id}"), Duration::from_secs(10), |r| r["state"] != "running");
    assert_eq!(r["state"], "failed", "{r}");
    assert_eq!(r["reason"].as_str(), Some(reason), "{r}");
    eprintln!("{}", lines.join("\n"));
    eprintln!(
        "run {id} ended {:.1} s after it started: {reason}; {} log lines about it; cleared: {}",
        took.as_secs_f64(),
        lines.len(),
        s["faults"]
    );
}
