//! The e-stop's answer time on a daemon, alone and while clients send big
//! previews: what `mwr bench perf` prints, and what nothing may hold up.
//!
//! The stop is handled before `POST /api/estop` answers, so its answer
//! time bounds how long the motors run on after the request. Each sample
//! clears the e-stop, starts a run, lets it drive, and times the e-stop;
//! `/api/health` is timed all the while on a connection of its own.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use super::perf::{agent, post_json};

/// The figures of one condition.
#[derive(Debug, Clone, Copy)]
pub struct EStopFigures {
    /// E-stops timed.
    pub samples: usize,
    /// Their answer time p50 / p99 / max, ms.
    pub estop_ms: (f64, f64, f64),
    /// `/api/health` answer time p50 / p99, ms, over the same time.
    pub health_ms: (f64, f64),
    /// Previews answered, and refused as busy (503), meanwhile.
    pub previews: (u64, u64),
}

/// A preview body of `n` points (100,000 points: about 4 MB), a spiral with
/// a user's decimals.
pub fn preview_body(n: usize) -> String {
    let pts: Vec<String> = (0..n)
        .map(|i| {
            let t = i as f64 * 0.01;
            format!("[{:.3},{:.3}]", 40.0 * t.cos() + t, 40.0 * t.sin())
        })
        .collect();
    format!(r#"{{"name":"big","points":[{}]}}"#, pts.join(","))
}

fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s.get(((s.len().max(1) - 1) as f64 * q).round() as usize).copied().unwrap_or(f64::NAN)
}

/// Times `samples` e-stops of runs on the path `path_id` of the daemon at
/// `addr`, while `preview_clients` clients send previews of
/// `preview_points` points back to back.
pub fn measure(
    addr: &str,
    path_id: i64,
    samples: usize,
    preview_clients: usize,
    preview_points: usize,
) -> Result<EStopFigures, String> {
    let stop = Arc::new(AtomicBool::new(false));
    let (ok, busy) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
    let body = Arc::new(preview_body(preview_points));
    let loaders: Vec<_> = (0..preview_clients)
        .map(|_| {
            let (addr, body, stop, ok, busy) =
                (addr.to_string(), body.clone(), stop.clone(), ok.clone(), busy.clone());
            std::thread::spawn(move || {
                let http = agent();
                while !stop.load(Ordering::Relaxed) {
                    match post_json(&http, &addr, "/api/paths/preview", &body) {
                        Ok(_) => ok.fetch_add(1, Ordering::Relaxed),
                        Err(_) => busy.fetch_add(1, Ordering::Relaxed),
                    };
                }
            })
        })
        .collect();
    let health = {
        let (addr, stop) = (addr.to_string(), stop.clone());
        std::thread::spawn(move || {
            let http = agent();
            let mut lat = Vec::new();
            while !stop.load(Ordering::Relaxed) {
                let t = Instant::now();
                if http.get(format!("http://{addr}/api/health")).call().is_ok() {
                    lat.push(t.elapsed().as_secs_f64() * 1e3);
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            lat
        })
    };
    let http = agent();
    let run = format!(r#"{{"path_id":{path_id}}}"#);
    let mut estops = Vec::with_capacity(samples);
    let mut failed = None;
    for _ in 0..samples {
        let _ = post_json(&http, addr, "/api/estop/clear", "{}");
        // The run may be refused as busy while the previews fill the
        // heavy-work slots: asked again, as a client would after Retry-After.
        let started = (0..50).any(|_| {
            post_json(&http, addr, "/api/runs", &run).is_ok() || {
                std::thread::sleep(Duration::from_millis(20));
                false
            }
        });
        if !started {
            failed = Some("no run could be started".to_string());
            break;
        }
        std::thread::sleep(Duration::from_millis(60));
        let t = Instant::now();
        if let Err(e) = post_json(&http, addr, "/api/estop", "{}") {
            failed = Some(format!("POST /api/estop: {e}"));
            break;
        }
        estops.push(t.elapsed().as_secs_f64() * 1e3);
    }
    stop.store(true, Ordering::Relaxed);
    for l in loaders {
        let _ = l.join();
    }
    let health = health.join().unwrap_or_default();
    let _ = post_json(&http, addr, "/api/estop/clear", "{}");
    if let Some(e) = failed {
        return Err(e);
    }
    Ok(EStopFigures {
        samples: estops.len(),
        estop_ms: (quantile(&estops, 0.5), quantile(&estops, 0.99), quantile(&estops, 1.0)),
        health_ms: (quantile(&health, 0.5), quantile(&health, 0.99)),
        previews: (ok.load(Ordering::Relaxed), busy.load(Ordering::Relaxed)),
    })
}
