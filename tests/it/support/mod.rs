//! Shared by the integration tests: start `mwr serve` on an ephemeral port
//! with the embedded twin, and speak plain HTTP/1.1 to it.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::Value;

pub mod ticks;

/// A running daemon; killed on drop. Requests carry its token, if it has one.
pub struct Daemon {
    pub child: Child,
    pub addr: String,
    pub data: PathBuf,
    pub token: Option<String>,
    /// Everything it logged to stderr so far.
    pub log: Arc<Mutex<String>>,
}

/// How a test daemon is started, beyond its arguments.
#[derive(Debug, Clone, Copy, Default)]
struct Opts {
    /// `RLIMIT_AS`, bytes.
    address_space: Option<u64>,
    /// The daemon's default log filter instead of `RUST_LOG=mwr=info`.
    default_log: bool,
}

/// Starts `cmd` with its address space limited to `bytes` (`RLIMIT_AS`).
pub fn limit_address_space(cmd: &mut Command, bytes: u64) {
    use std::os::unix::process::CommandExt;
    // SAFETY: setrlimit is async-signal-safe; nothing else runs between
    // fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            let l = libc::rlimit { rlim_cur: bytes, rlim_max: bytes };
            if libc::setrlimit(libc::RLIMIT_AS, &l) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

/// A fresh temporary directory.
pub fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mwr-test-{tag}-{}-{}", std::process::id(), rand_suffix()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn rand_suffix() -> u128 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() % 1_000_000_007
}

impl Daemon {
    /// `mwr serve --bind 127.0.0.1:0 --data <data> <extra…>`.
    pub fn start(data: &std::path::Path, extra: &[&str]) -> Daemon {
        Self::try_start(data, extra).expect("daemon did not start")
    }

    /// Like `start`, but returns the daemon's stderr when it exits instead.
    pub fn try_start(data: &std::path::Path, extra: &[&str]) -> Result<Daemon, String> {
        Self::spawn(&["serve"], data, extra, Opts::default())
    }

    /// Like `start`, with the address space limited to `bytes`
    /// (`RLIMIT_AS`): an allocation a hostile length asks for fails.
    pub fn start_limited(data: &std::path::Path, extra: &[&str], bytes: u64) -> Daemon {
        Self::spawn(&["serve"], data, extra, Opts { address_space: Some(bytes), ..Opts::default() })
            .expect("daemon did not start")
    }

    /// Like `start`, logging with the daemon's own default filter (no
    /// `RUST_LOG`): what a user sees.
    pub fn start_default_log(data: &std::path::Path, extra: &[&str]) -> Daemon {
        Self::spawn(&["serve"], data, extra, Opts { default_log: true, ..Opts::default() })
            .expect("daemon did not start")
    }

    /// `mwr --bind 127.0.0.1:0 --data <data> <extra…>`: no subcommand is `serve`.
    pub fn start_without_subcommand(data: &std::path::Path, extra: &[&str]) -> Daemon {
        Self::spawn(&[], data, extra, Opts::default()).expect("daemon did not start")
    }

    fn spawn(first: &[&str], data: &std::path::Path, extra: &[&str], opts: Opts) -> Result<Daemon, String> {
        let mut args = first.to_vec();
        args.extend(["--data", data.to_str().unwrap()]);
        if !extra.contains(&"--bind") {
            args.extend(["--bind", "127.0.0.1:0"]);
        }
        // Tests run side by side: each Foxglove server on a port of its own.
        if !extra.iter().any(|a| a.contains("foxglove")) {
            args.extend(["--foxglove", "127.0.0.1:0"]);
        }
        args.extend_from_slice(extra);
        // In the data directory: a `robot.toml` the daemon reads or writes
        // by default belongs to the test, not to the repository.
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_mwr"));
        if let Some(bytes) = opts.address_space {
            limit_address_space(&mut cmd, bytes);
        }
        let mut child = cmd
            .args(&args)
            .current_dir(data)
            .env("RUST_LOG", if opts.default_log { "" } else { "mwr=info" })
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("spawn mwr: {e}"))?;
        // Drain stderr from the start: a daemon that logs more than a pipe
        // holds (64 kB) before it listens would otherwise block on it, and
        // the test on the line it never prints (a start-up that sets aside
        // hundreds of recordings logs a warning for each).
        let err = child.stderr.take().unwrap();
        let log = Arc::new(Mutex::new(String::new()));
        let sink = log.clone();
        let drain = std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                if let Ok(mut l) = sink.lock() {
                    l.push_str(&line);
                    l.push('\n');
                }
            }
        });
        let mut out = BufReader::new(child.stdout.take().unwrap());
        let mut line = String::new();
        if out.read_line(&mut line).unwrap_or(0) == 0 {
            let _ = child.wait();
            let _ = drain.join();
            return Err(log.lock().map(|l| l.clone()).unwrap_or_default());
        }
        let addr =
            line.trim().trim_start_matches("mwr listening on http://").trim_end_matches('/').to_string();
        // Keep draining stdout so the child never blocks on a full pipe.
        std::thread::spawn(move || for _ in out.lines() {});
        let token =
            extra.iter().position(|a| *a == "--token").and_then(|i| extra.get(i + 1)).map(|t| t.to_string());
        let d = Daemon { child, addr, data: data.to_path_buf(), token, log };
        d.wait_ready(Duration::from_secs(20));
        Ok(d)
    }

    /// Waits until the robot link is ready.
    pub fn wait_ready(&self, within: Duration) {
        let t = Instant::now();
        while t.elapsed() < within {
            if let Ok((200, s)) = self.try_get("/api/status")
                && s["link"]["state"] == "ready"
            {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!("robot link not ready within {within:?}");
    }

    /// What the daemon logged so far.
    pub fn logged(&self) -> String {
        self.log.lock().map(|l| l.clone()).unwrap_or_default()
    }

    fn req(
        &self,
        method: &str,
        path: &str,
        body: Option<&[u8]>,
        headers: &[(&str, &str)],
    ) -> std::io::Result<(u16, Vec<u8>)> {
        let bearer = self.token.as_ref().map(|t| format!("Bearer {t}"));
        let mut all: Vec<(&str, &str)> = headers.to_vec();
        if let Some(b) = &bearer
            && !headers.iter().any(|(k, _)| k.eq_ignore_ascii_case("authorization"))
        {
            all.push(("Authorization", b));
        }
        request(&self.addr, method, path, body, &all)
    }

    pub fn try_get(&self, path: &str) -> std::io::Result<(u16, Value)> {
        let (code, body) = self.req("GET", path, None, &[])?;
        Ok((code, serde_json::from_slice(&body).unwrap_or(Value::Null)))
    }

    pub fn get(&self, path: &str) -> (u16, Value) {
        self.try_get(path).unwrap()
    }

    pub fn get_raw(&self, path: &str) -> (u16, Vec<u8>) {
        self.req("GET", path, None, &[]).unwrap()
    }

    pub fn send(&self, method: &str, path: &str, body: &str) -> (u16, Value) {
        self.send_with(method, path, body, &[])
    }

    pub fn send_with(&self, method: &str, path: &str, body: &str, headers: &[(&str, &str)]) -> (u16, Value) {
        let (code, b) = self.req(method, path, Some(body.as_bytes()), headers).unwrap();
        (code, serde_json::from_slice(&b).unwrap_or(Value::Null))
    }

    /// Polls `GET path` until `pred` holds.
    pub fn wait_for(&self, path: &str, within: Duration, mut pred: impl FnMut(&Value) -> bool) -> Value {
        let t = Instant::now();
        let mut last = Value::Null;
        while t.elapsed() < within {
            let (_, v) = self.get(path);
            if pred(&v) {
                return v;
            }
            last = v;
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!("{path} did not satisfy the condition within {within:?}; last: {last}");
    }

    /// A path: a straight line of `length_mm` at the paper's α0.
    pub fn line(&self, alpha0_deg: f64, length_mm: f64) -> i64 {
        let body = format!(
            r#"{{"name":"line","preset":{{"kind":"line","alpha0_deg":{alpha0_deg},"length_mm":{length_mm}}}}}"#
        );
        let (code, v) = self.send("POST", "/api/paths", &body);
        assert_eq!(code, 201, "{v}");
        v["id"].as_i64().unwrap()
    }

    pub fn kill9(mut self) {
        unsafe_kill(self.child.id(), 9);
        let _ = self.child.wait();
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub fn unsafe_kill(pid: u32, sig: i32) {
    let _ = Command::new("kill").arg(format!("-{sig}")).arg(pid.to_string()).status();
}

/// One HTTP request through ureq; returns status and body. A JSON body
/// gets `Content-Type: application/json` unless `headers` set one.
pub fn request(
    addr: &str,
    method: &str,
    path: &str,
    body: Option<&[u8]>,
    headers: &[(&str, &str)],
) -> std::io::Result<(u16, Vec<u8>)> {
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(Duration::from_secs(60)))
        .build()
        .into();
    let mut req = ureq::http::Request::builder().method(method).uri(format!("http://{addr}{path}"));
    let has_type = headers.iter().any(|(k, _)| k.eq_ignore_ascii_case("content-type"));
    if body.is_some_and(|b| !b.is_empty()) && !has_type {
        req = req.header("Content-Type", "application/json");
    }
    for (k, v) in headers {
        req = req.header(*k, *v);
    }
    let req = req.body(body.unwrap_or_default().to_vec()).map_err(std::io::Error::other)?;
    let mut res = agent.run(req).map_err(std::io::Error::other)?;
    let code = res.status().as_u16();
    let payload =
        res.body_mut().with_config().limit(256 << 20).read_to_vec().map_err(std::io::Error::other)?;
    Ok((code, payload))
}
