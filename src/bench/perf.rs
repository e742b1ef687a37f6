//! `mwr bench perf`: what one control tick costs, how fast the lockstep twin
//! runs, and how steady the daemon's loop is under WebSocket and REST load.
//!
//! Benchmarks report; they do not pass or fail. The loop figures come with a
//! baseline from the same run — a bare `timerfd` thread doing nothing — so a
//! noisy machine (a VM whose host pauses its CPUs) is visible as such.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use crate::control::controller::{ControlInput, Controller, ControllerKind, Gains};
use crate::control::linearizer::Linearizer;
use crate::control::localization::{Localizer, LocalizerConfig};
use crate::control::path::{Path, Preset};
use crate::control::reference::RefPoint;
use crate::daemon::telemetry::{PeriodSummary, summarize};
use crate::daemon::ticker::{Ticker, try_realtime};
use crate::geometry::Vec2;
use crate::robot::{Actuation, WheelGeometry};
use crate::sim::{Lockstep, Twin, TwinConfig};

/// One control tick's work, as the daemon does it: a localization update,
/// the controller, the linearizer.
pub struct TickWork {
    path: Path,
    lin: Linearizer,
    loc: Localizer,
    ctl: Box<dyn Controller>,
    k: i16,
}

impl TickWork {
    /// Ready to tick with `kind` on the 8.
    pub fn new(kind: ControllerKind) -> Self {
        Self {
            path: Preset::Eight { size_mm: 200.0 }.build().expect("valid preset"),
            lin: Linearizer::paper(),
            loc: Localizer::new(LocalizerConfig::default()),
            ctl: kind.build(WheelGeometry::default()),
            k: 0,
        }
    }

    /// One tick; returns the PWM so the work cannot be optimised away.
    pub fn tick(&mut self) -> [i16; 4] {
        self.k = self.k.wrapping_add(1);
        self.loc.update([[self.k % 7 - 3, 12], [self.k % 5 - 2, 12]]);
        let pose = self.loc.pose();
        let progress = self.path.nearest_around(pose.pos, 10.0, 40.0);
        let input = ControlInput {
            dt_s: 0.015,
            pose,
            target: RefPoint {
                pos: Vec2::new(5.0, 20.0),
                vel: Vec2::new(0.0, 20.0),
                s_mm: 20.0,
                at_end: false,
            },
            path: &self.path,
            progress,
            heading_setpoint_rad: 0.0,
            linearizer: &self.lin,
            gains: Gains::default(),
        };
        let out = self.ctl.update(&input);
        self.lin.pwm4(out.wheel_v_mm_s)
    }
}

/// Nanoseconds per control tick (best of five batches).
pub fn tick_cost_ns(kind: ControllerKind, iterations: u32) -> f64 {
    let mut w = TickWork::new(kind);
    let mut best = f64::INFINITY;
    let mut sink = 0i64;
    for _ in 0..5 {
        let t = Instant::now();
        for _ in 0..iterations {
            sink += w.tick()[0] as i64;
        }
        best = best.min(t.elapsed().as_secs_f64() * 1e9 / iterations as f64);
    }
    std::hint::black_box(sink);
    best
}

/// Lockstep speed as multiples of real time: the twin alone (physics, mice,
/// firmware core, UART framing) and the twin with the host session driving it.
pub fn lockstep_speed(sim_s: f64) -> (f64, f64) {
    let mut twin = Twin::new(TwinConfig::default());
    let mut sink = Vec::with_capacity(8192);
    let steps = (sim_s * 1000.0) as u64;
    let t = Instant::now();
    for _ in 0..steps {
        twin.step();
        sink.clear();
        twin.host_recv(&mut sink);
    }
    let alone = sim_s / t.elapsed().as_secs_f64();
    let mut ls = match Lockstep::new(TwinConfig::default()) {
        Ok(l) => l,
        Err(_) => return (alone, f64::NAN),
    };
    let t = Instant::now();
    ls.hold_pwm(Actuation::W1W4F.duties(150), (sim_s * 1e6) as u64, |_, _| {});
    (alone, sim_s / t.elapsed().as_secs_f64())
}

/// Jitter of a bare `timerfd` thread at `period` for `duration`, and how
/// many of its ticks missed expiries: the floor the machine itself sets for
/// any loop.
pub fn timer_baseline(period: Duration, duration: Duration) -> (PeriodSummary, u64) {
    let handle = std::thread::spawn(move || {
        try_realtime(20);
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
        rt.block_on(async move {
            let mut ticker = Ticker::new(period).expect("timerfd");
            let (mut periods, mut overruns) = (Vec::new(), 0u64);
            let start = Instant::now();
            let mut last = Instant::now();
            while start.elapsed() < duration {
                if ticker.tick().await.unwrap_or(1) > 1 {
                    overruns += 1;
                }
                let now = Instant::now();
                periods.push(((now - last).as_secs_f64() * 1e3) as f32);
                last = now;
            }
            periods.remove(0);
            (periods, overruns)
        })
    });
    let (periods, overruns) = handle.join().unwrap_or_default();
    (summarize(&periods, period.as_secs_f64() * 1e3), overruns)
}

/// Counters shared by the load generators.
#[derive(Debug, Default)]
pub struct LoadCounters {
    /// WebSocket messages received, all clients.
    pub ws_messages: AtomicU64,
    /// WebSocket clients that failed or were cut off.
    pub ws_failures: AtomicU64,
    /// REST requests answered.
    pub rest_ok: AtomicU64,
    /// REST requests that failed.
    pub rest_failed: AtomicU64,
}

/// Result of a loop-under-load measurement.
#[derive(Debug, Clone)]
pub struct LoadReport {
    /// Loop periods (the daemon's last 4000 ticks) at the end.
    pub loop_periods: PeriodSummary,
    /// Overruns during the load.
    pub overruns: u64,
    /// Ticks during the load.
    pub ticks: u64,
    /// Messages per client per second.
    pub ws_rate: f64,
    /// WebSocket failures.
    pub ws_failures: u64,
    /// REST requests per second.
    pub rest_rate: f64,
    /// REST latency p50 / p99, ms.
    pub rest_latency_ms: (f64, f64),
    /// REST failures.
    pub rest_failed: u64,
    /// Runs driven during the load.
    pub runs: u64,
}

/// Drives `clients` WebSocket clients and `rest_workers` REST clients
/// against the daemon at `addr` for `duration`, keeping a run active.
pub async fn load(
    addr: &str,
    clients: usize,
    rest_workers: usize,
    duration: Duration,
) -> Result<LoadReport, String> {
    let status = http::get_json(addr, "/api/status").await?;
    let ticks0 = status["loop"]["ticks"].as_u64().unwrap_or(0);
    let over0 = status["loop"]["overruns"].as_u64().unwrap_or(0);
    let counters = Arc::new(LoadCounters::default());
    let deadline = Instant::now() + duration;

    let mut tasks = Vec::new();
    for _ in 0..clients {
        let (c, url) = (counters.clone(), format!("ws://{addr}/api/ws"));
        tasks.push(tokio::spawn(async move { ws_client(&url, deadline, &c).await }));
    }
    let latencies = Arc::new(std::sync::Mutex::new(Vec::<f64>::new()));
    for w in 0..rest_workers {
        let (c, a, lat) = (counters.clone(), addr.to_string(), latencies.clone());
        tasks.push(tokio::spawn(async move { rest_client(&a, w, deadline, &c, &lat).await }));
    }
    let runs = keep_running(addr, deadline).await;
    for t in tasks {
        let _ = t.await;
    }
    let status = http::get_json(addr, "/api/status").await?;
    let periods = &status["loop"]["period_ms"];
    let lat = latencies.lock().map(|l| l.clone()).unwrap_or_default();
    let q = |v: &[f64], p: f64| {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        s.get(((s.len().max(1) - 1) as f64 * p).round() as usize).copied().unwrap_or(f64::NAN)
    };
    let secs = duration.as_secs_f64();
    Ok(LoadReport {
        loop_periods: PeriodSummary {
            p50: periods["p50"].as_f64().unwrap_or(f64::NAN),
            p99: periods["p99"].as_f64().unwrap_or(f64::NAN),
            max: periods["max"].as_f64().unwrap_or(f64::NAN),
            min: periods["min"].as_f64().unwrap_or(f64::NAN),
            p99_jitter: status["loop"]["jitter_ms"]["p99"].as_f64().unwrap_or(f64::NAN),
        },
        overruns: status["loop"]["overruns"].as_u64().unwrap_or(0) - over0,
        ticks: status["loop"]["ticks"].as_u64().unwrap_or(0) - ticks0,
        ws_rate: counters.ws_messages.load(Ordering::Relaxed) as f64 / clients.max(1) as f64 / secs,
        ws_failures: counters.ws_failures.load(Ordering::Relaxed),
        rest_rate: counters.rest_ok.load(Ordering::Relaxed) as f64 / secs,
        rest_latency_ms: (q(&lat, 0.5), q(&lat, 0.99)),
        rest_failed: counters.rest_failed.load(Ordering::Relaxed),
        runs,
    })
}

async fn ws_client(url: &str, deadline: Instant, c: &LoadCounters) {
    use futures_util::StreamExt;
    let Ok((mut ws, _)) = tokio_tungstenite::connect_async(url).await else {
        c.ws_failures.fetch_add(1, Ordering::Relaxed);
        return;
    };
    while Instant::now() < deadline {
        match tokio::time::timeout_at(deadline.into(), ws.next()).await {
            Ok(Some(Ok(_))) => {
                c.ws_messages.fetch_add(1, Ordering::Relaxed);
            }
            Ok(_) => {
                c.ws_failures.fetch_add(1, Ordering::Relaxed);
                return;
            }
            Err(_) => return,
        }
    }
}

async fn rest_client(
    addr: &str,
    worker: usize,
    deadline: Instant,
    c: &LoadCounters,
    lat: &std::sync::Mutex<Vec<f64>>,
) {
    const PATHS: [&str; 4] = ["/api/status", "/api/runs", "/api/paths", "/metrics"];
    let mut i = worker;
    while Instant::now() < deadline {
        let t = Instant::now();
        match http::get(addr, PATHS[i % PATHS.len()]).await {
            Ok((200, _)) => {
                c.rest_ok.fetch_add(1, Ordering::Relaxed);
                if let Ok(mut l) = lat.lock() {
                    l.push(t.elapsed().as_secs_f64() * 1e3);
                }
            }
            _ => {
                c.rest_failed.fetch_add(1, Ordering::Relaxed);
            }
        }
        i += 1;
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// Keeps a run going on a big circle until the deadline; returns how many were started.
async fn keep_running(addr: &str, deadline: Instant) -> u64 {
    let Ok(p) = http::post_json(
        addr,
        "/api/paths",
        r#"{"name":"bench circle","preset":{"kind":"circle","radius_mm":150}}"#,
    )
    .await
    else {
        return 0;
    };
    let Some(id) = p["id"].as_i64() else { return 0 };
    let mut started = 0;
    while Instant::now() < deadline {
        let s = http::get_json(addr, "/api/status").await.unwrap_or_default();
        if s["run"].is_null() && s["link"]["state"] == "ready" {
            let body = format!(r#"{{"path_id":{id},"controller":"lag_plus"}}"#);
            if http::post_json(addr, "/api/runs", &body).await.is_ok() {
                started += 1;
            }
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    let _ = http::post_json(addr, "/api/estop", "").await;
    let _ = http::post_json(addr, "/api/estop/clear", "").await;
    started
}

/// A minimal HTTP/1.1 client for the load generator (one request per connection).
pub mod http {
    use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader};
    use tokio::net::TcpStream;

    /// One request; status and body.
    pub async fn request(addr: &str, method: &str, path: &str, body: &str) -> Result<(u16, Vec<u8>), String> {
        let s = TcpStream::connect(addr).await.map_err(|e| format!("connect {addr}: {e}"))?;
        let mut r = BufReader::new(s);
        let ctype = if body.is_empty() { "" } else { "Content-Type: application/json\r\n" };
        let req = format!(
            "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n{ctype}Content-Length: {}\r\n\r\n{body}",
            body.len()
        );
        r.get_mut().write_all(req.as_bytes()).await.map_err(|e| e.to_string())?;
        let mut head = String::new();
        loop {
            let mut line = String::new();
            if r.read_line(&mut line).await.map_err(|e| e.to_string())? == 0 || line == "\r\n" {
                break;
            }
            head.push_str(&line);
        }
        let code = head.split_whitespace().nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
        let len = head
            .to_ascii_lowercase()
            .lines()
            .find_map(|l| l.strip_prefix("content-length:").and_then(|v| v.trim().parse::<usize>().ok()));
        let mut out = Vec::new();
        match len {
            Some(n) => {
                out.resize(n, 0);
                r.read_exact(&mut out).await.map_err(|e| e.to_string())?;
            }
            None => {
                r.read_to_end(&mut out).await.map_err(|e| e.to_string())?;
            }
        }
        Ok((code, out))
    }

    /// GET.
    pub async fn get(addr: &str, path: &str) -> Result<(u16, Vec<u8>), String> {
        request(addr, "GET", path, "").await
    }

    /// GET, parsed as JSON.
    pub async fn get_json(addr: &str, path: &str) -> Result<serde_json::Value, String> {
        let (_, b) = get(addr, path).await?;
        serde_json::from_slice(&b).map_err(|e| e.to_string())
    }

    /// POST a JSON body; the answer parsed (errors for 4xx/5xx).
    pub async fn post_json(addr: &str, path: &str, body: &str) -> Result<serde_json::Value, String> {
        let (code, b) = request(addr, "POST", path, body).await?;
        let v: serde_json::Value = serde_json::from_slice(&b).unwrap_or_default();
        if code >= 400 { Err(format!("{code}: {v}")) } else { Ok(v) }
    }
}
