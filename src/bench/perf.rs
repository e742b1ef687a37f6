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
use crate::control::reference::{RefPoint, ReferenceKind};
use crate::daemon::loop_stats::{PeriodSummary, summarize};
use crate::daemon::ticker::{Ticker, try_realtime};
use crate::geometry::Vec2;
use crate::harness::Harness;
use crate::robot::WheelGeometry;
use crate::sim::{Twin, TwinConfig};
use crate::supervisor::RunStart;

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
            ctl: kind.build(WheelGeometry::default(), Default::default()),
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
            dt_s: crate::supervisor::CONTROL_PERIOD_MS / 1e3,
            pose,
            target: RefPoint {
                pos: Vec2::new(5.0, 20.0),
                vel: Vec2::new(0.0, 20.0),
                s_mm: 20.0,
                ..RefPoint::at(Vec2::ZERO, 0.0)
            },
            path: &self.path,
            progress,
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
/// firmware core, UART framing) and the twin driven through the harness —
/// session, supervisor and a `lag_plus` run on a large circle, as in a test.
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
    let path = Preset::Circle { radius_mm: 2000.0 }.build().expect("valid preset");
    (alone, run_speed(path, ReferenceKind::Auto, sim_s))
}

/// Lockstep speed, as a multiple of real time, of a `lag_plus` run on
/// `path` with `reference` for `sim_s` of robot time (the twin, session and supervisor
/// included); NaN when the run does not start. The ratio of two paths'
/// speeds is what a path's size costs a tick.
pub fn run_speed(path: Path, reference: ReferenceKind, sim_s: f64) -> f64 {
    let Ok(mut h) = Harness::with_defaults(TwinConfig::default(), Linearizer::paper()) else {
        return f64::NAN;
    };
    let path = Arc::new(path);
    let cfg = crate::control::run::RunConfig {
        controller: ControllerKind::LagPlus,
        reference,
        ..Default::default()
    };
    let plan = Some(Arc::new(crate::control::run::RunPlan::new(&path, &cfg, h.supervisor().robot())));
    let start = RunStart { id: 1, path_id: 1, path, cfg, plan };
    if h.command(crate::supervisor::Command::StartRun(Box::new(start))).is_err() {
        return f64::NAN;
    }
    let t = Instant::now();
    h.run_for_us((sim_s * 1e6) as u64);
    sim_s / t.elapsed().as_secs_f64()
}

/// A spiral of `n` vertices 0.5 mm apart, starting at the origin heading
/// along +x: the largest path a user may store, for [`run_speed`].
pub fn long_spiral(n: usize) -> Path {
    let pts = (0..n)
        .map(|i| {
            let s = i as f64 * 0.5;
            let r = 300.0 + s / 100.0;
            let a = s / r;
            Vec2::new(r * a.sin(), r * (1.0 - a.cos()))
        })
        .collect();
    Path::new(pts).expect("a valid spiral")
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
    /// Foxglove messages received, all clients.
    pub fx_messages: AtomicU64,
    /// Foxglove clients that failed or were cut off.
    pub fx_failures: AtomicU64,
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
    /// Foxglove messages per client per second (all topics).
    pub fx_rate: f64,
    /// Foxglove failures.
    pub fx_failures: u64,
    /// REST requests per second.
    pub rest_rate: f64,
    /// REST latency p50 / p99, ms.
    pub rest_latency_ms: (f64, f64),
    /// REST failures.
    pub rest_failed: u64,
    /// Runs driven during the load.
    pub runs: u64,
}

/// An HTTP agent for loopback: errors are statuses, not `Err`.
pub fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(Duration::from_secs(30)))
        .build()
        .into()
}

/// `GET http://{addr}{path}` as JSON.
pub fn get_json(agent: &ureq::Agent, addr: &str, path: &str) -> Result<serde_json::Value, String> {
    let mut r = agent.get(format!("http://{addr}{path}")).call().map_err(|e| e.to_string())?;
    r.body_mut().read_json().map_err(|e| e.to_string())
}

/// `POST http://{addr}{path}` with a JSON body; the answer, or the error for 4xx/5xx.
pub fn post_json(
    agent: &ureq::Agent,
    addr: &str,
    path: &str,
    body: &str,
) -> Result<serde_json::Value, String> {
    let mut r = agent
        .post(format!("http://{addr}{path}"))
        .header("Content-Type", "application/json")
        .send(body)
        .map_err(|e| e.to_string())?;
    let code = r.status().as_u16();
    let v: serde_json::Value = r.body_mut().read_json().unwrap_or_default();
    if code >= 400 { Err(format!("{code}: {v}")) } else { Ok(v) }
}

/// Drives `clients` WebSocket clients, `fx_clients` Foxglove clients
/// (subscribed to every topic) and `rest_workers` REST clients against the
/// daemon at `addr` for `duration`, keeping a run active (and recorded).
pub async fn load(
    addr: &str,
    clients: usize,
    fx_clients: usize,
    rest_workers: usize,
    duration: Duration,
) -> Result<LoadReport, String> {
    let http = agent();
    let status = get_json(&http, addr, "/api/status")?;
    let ticks0 = status["loop"]["ticks"].as_u64().unwrap_or(0);
    let over0 = status["loop"]["overruns"].as_u64().unwrap_or(0);
    let counters = Arc::new(LoadCounters::default());
    let deadline = Instant::now() + duration;

    let mut tasks = Vec::new();
    for _ in 0..clients {
        let (c, url) = (counters.clone(), format!("ws://{addr}/api/ws"));
        tasks.push(tokio::spawn(async move { ws_client(&url, deadline, &c).await }));
    }
    if fx_clients > 0 {
        let url = status["foxglove_url"].as_str().ok_or("the daemon runs no Foxglove server")?.to_string();
        for _ in 0..fx_clients {
            let (c, url) = (counters.clone(), url.clone());
            tasks.push(tokio::spawn(async move { fx_client(&url, deadline, &c).await }));
        }
    }
    let latencies = Arc::new(std::sync::Mutex::new(Vec::<f64>::new()));
    let mut workers = Vec::new();
    for w in 0..rest_workers {
        let (c, a, lat) = (counters.clone(), addr.to_string(), latencies.clone());
        workers.push(std::thread::spawn(move || rest_client(&a, w, deadline, &c, &lat)));
    }
    let a = addr.to_string();
    let runs = tokio::task::spawn_blocking(move || keep_running(&a, deadline)).await.unwrap_or(0);
    for t in tasks {
        let _ = t.await;
    }
    for w in workers {
        let _ = w.join();
    }
    let status = get_json(&http, addr, "/api/status")?;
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
        fx_rate: counters.fx_messages.load(Ordering::Relaxed) as f64 / fx_clients.max(1) as f64 / secs,
        fx_failures: counters.fx_failures.load(Ordering::Relaxed),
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

/// A Foxglove client that subscribes to every advertised topic and counts
/// the messages (the SDK server's subprotocol, `foxglove.sdk.v1`).
async fn fx_client(url: &str, deadline: Instant, c: &LoadCounters) {
    use futures_util::{SinkExt, StreamExt};
    use tokio_tungstenite::tungstenite::{Message, client::IntoClientRequest};
    let Ok(mut req) = url.into_client_request() else { return };
    req.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().expect("literal"));
    let Ok((mut ws, _)) = tokio_tungstenite::connect_async(req).await else {
        c.fx_failures.fetch_add(1, Ordering::Relaxed);
        return;
    };
    let mut next_sub = 1u64;
    while Instant::now() < deadline {
        match tokio::time::timeout_at(deadline.into(), ws.next()).await {
            Ok(Some(Ok(Message::Binary(_)))) => {
                c.fx_messages.fetch_add(1, Ordering::Relaxed);
            }
            Ok(Some(Ok(Message::Text(t)))) => {
                let Ok(v) = serde_json::from_str::<serde_json::Value>(&t) else { continue };
                if v["op"] == "advertise" {
                    let subs: Vec<_> = v["channels"]
                        .as_array()
                        .into_iter()
                        .flatten()
                        .map(|ch| {
                            next_sub += 1;
                            serde_json::json!({ "id": next_sub, "channelId": ch["id"] })
                        })
                        .collect();
                    let msg = serde_json::json!({ "op": "subscribe", "subscriptions": subs }).to_string();
                    if ws.send(Message::text(msg)).await.is_err() {
                        c.fx_failures.fetch_add(1, Ordering::Relaxed);
                        return;
                    }
                }
            }
            Ok(Some(Ok(_))) => {}
            Ok(_) => {
                c.fx_failures.fetch_add(1, Ordering::Relaxed);
                return;
            }
            Err(_) => return,
        }
    }
}

fn rest_client(
    addr: &str,
    worker: usize,
    deadline: Instant,
    c: &LoadCounters,
    lat: &std::sync::Mutex<Vec<f64>>,
) {
    const PATHS: [&str; 4] = ["/api/status", "/api/runs", "/api/paths", "/metrics"];
    let http = agent();
    let mut i = worker;
    while Instant::now() < deadline {
        let t = Instant::now();
        let ok = http
            .get(format!("http://{addr}{}", PATHS[i % PATHS.len()]))
            .call()
            .is_ok_and(|mut r| r.status() == 200 && r.body_mut().read_to_vec().is_ok());
        if ok {
            c.rest_ok.fetch_add(1, Ordering::Relaxed);
            if let Ok(mut l) = lat.lock() {
                l.push(t.elapsed().as_secs_f64() * 1e3);
            }
        } else {
            c.rest_failed.fetch_add(1, Ordering::Relaxed);
        }
        i += 1;
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Keeps a run going on a big circle until the deadline; returns how many were started.
fn keep_running(addr: &str, deadline: Instant) -> u64 {
    let http = agent();
    let Ok(p) = post_json(
        &http,
        addr,
        "/api/paths",
        r#"{"name":"bench circle","preset":{"kind":"circle","radius_mm":150}}"#,
    ) else {
        return 0;
    };
    let Some(id) = p["id"].as_i64() else { return 0 };
    let mut started = 0;
    while Instant::now() < deadline {
        let s = get_json(&http, addr, "/api/status").unwrap_or_default();
        // `run` is `{state: idle}` (or the last run's ending) when none drives.
        if s["run"]["state"] != "running" && s["link"]["state"] == "ready" {
            let body = format!(r#"{{"path_id":{id},"controller":"lag_plus"}}"#);
            if post_json(&http, addr, "/api/runs", &body).is_ok() {
                started += 1;
            }
        }
        std::thread::sleep(Duration::from_millis(500));
    }
    let _ = post_json(&http, addr, "/api/estop", "{}");
    let _ = post_json(&http, addr, "/api/estop/clear", "{}");
    started
}
