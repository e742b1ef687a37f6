//! Shared by the integration tests: start `mwr serve` on an ephemeral port
//! with the embedded twin, and speak plain HTTP/1.1 to it.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

/// A running daemon; killed on drop.
pub struct Daemon {
    pub child: Child,
    pub addr: String,
    pub data: PathBuf,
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
        let mut args = vec!["serve", "--data", data.to_str().unwrap()];
        if !extra.contains(&"--bind") {
            args.extend(["--bind", "127.0.0.1:0"]);
        }
        args.extend_from_slice(extra);
        let mut child = Command::new(env!("CARGO_BIN_EXE_mwr"))
            .args(&args)
            .env("RUST_LOG", "mwr=info")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn mwr");
        let mut out = BufReader::new(child.stdout.take().unwrap());
        let mut line = String::new();
        if out.read_line(&mut line).unwrap_or(0) == 0 {
            let mut err = String::new();
            child.stderr.take().unwrap().read_to_string(&mut err).ok();
            let _ = child.wait();
            return Err(err);
        }
        let addr =
            line.trim().trim_start_matches("mwr listening on http://").trim_end_matches('/').to_string();
        // Keep draining stdout and stderr so the child never blocks on a full pipe.
        std::thread::spawn(move || for _ in out.lines() {});
        let err = child.stderr.take().unwrap();
        std::thread::spawn(move || for _ in BufReader::new(err).lines() {});
        let d = Daemon { child, addr, data: data.to_path_buf() };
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

    pub fn try_get(&self, path: &str) -> std::io::Result<(u16, Value)> {
        let (code, body) = request(&self.addr, "GET", path, None, &[])?;
        Ok((code, serde_json::from_slice(&body).unwrap_or(Value::Null)))
    }

    pub fn get(&self, path: &str) -> (u16, Value) {
        self.try_get(path).unwrap()
    }

    pub fn get_raw(&self, path: &str) -> (u16, Vec<u8>) {
        request(&self.addr, "GET", path, None, &[]).unwrap()
    }

    pub fn send(&self, method: &str, path: &str, body: &str) -> (u16, Value) {
        self.send_with(method, path, body, &[])
    }

    pub fn send_with(&self, method: &str, path: &str, body: &str, headers: &[(&str, &str)]) -> (u16, Value) {
        let (code, b) = request(&self.addr, method, path, Some(body.as_bytes()), headers).unwrap();
        (code, serde_json::from_slice(&b).unwrap_or(Value::Null))
    }

    /// Polls `GET path` until `pred` holds.
    pub fn wait_for(&self, path: &str, within: Duration, pred: impl Fn(&Value) -> bool) -> Value {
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

/// One HTTP/1.1 request with `Connection: close`; returns status and body.
pub fn request(
    addr: &str,
    method: &str,
    path: &str,
    body: Option<&[u8]>,
    headers: &[(&str, &str)],
) -> std::io::Result<(u16, Vec<u8>)> {
    let mut s = TcpStream::connect(addr)?;
    s.set_read_timeout(Some(Duration::from_secs(30)))?;
    let body = body.unwrap_or(b"");
    let mut req = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Length: {}\r\n",
        body.len()
    );
    if !body.is_empty() {
        req += "Content-Type: application/json\r\n";
    }
    for (k, v) in headers {
        req += &format!("{k}: {v}\r\n");
    }
    req += "\r\n";
    s.write_all(req.as_bytes())?;
    // A large body may be refused before it is all sent; that is the server's right.
    let _ = s.write_all(body);
    // Read the head, then exactly the body (some servers, chromedriver among
    // them, keep the connection open despite `Connection: close`).
    let mut reader = BufReader::new(s);
    let mut head = String::new();
    loop {
        let mut line = String::new();
        if reader.read_line(&mut line)? == 0 || line == "\r\n" {
            break;
        }
        head.push_str(&line);
    }
    let code: u16 = head.split_whitespace().nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    let lower = head.to_ascii_lowercase();
    let length = lower
        .lines()
        .find_map(|l| l.strip_prefix("content-length:"))
        .and_then(|v| v.trim().parse::<usize>().ok());
    let mut payload = Vec::new();
    match length {
        Some(n) => {
            payload.resize(n, 0);
            reader.read_exact(&mut payload)?;
        }
        None => {
            reader.read_to_end(&mut payload)?;
            if lower.contains("transfer-encoding: chunked") {
                payload = dechunk(&payload);
            }
        }
    }
    Ok((code, payload))
}

fn dechunk(mut b: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    while let Some(eol) = b.windows(2).position(|w| w == b"\r\n") {
        let n = usize::from_str_radix(std::str::from_utf8(&b[..eol]).unwrap_or("0").trim(), 16).unwrap_or(0);
        if n == 0 {
            break;
        }
        out.extend_from_slice(&b[eol + 2..eol + 2 + n]);
        b = &b[eol + 2 + n + 2..];
    }
    out
}
