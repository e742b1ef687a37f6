//! Every tick of `/api/ws`, collected beside a test, and the deadman
//! judged from them.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use serde_json::Value;
use tokio_tungstenite::tungstenite::Message;

use super::Daemon;

/// The loop's period, s.
pub const TICK_S: f64 = 0.015;

/// One tick as `/api/ws` carried it.
#[derive(Debug, Clone, Copy)]
pub struct Seen {
    pub t_s: f64,
    pub moving: bool,
    pub lease_until_s: Option<f64>,
}

/// Every tick of `/api/ws`, collected on a thread of its own.
pub struct Ticks {
    seen: Arc<Mutex<Vec<Seen>>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Ticks {
    pub fn start(d: &Daemon) -> Self {
        let seen: Arc<Mutex<Vec<Seen>>> = Arc::default();
        let stop = Arc::new(AtomicBool::new(false));
        let (addr, s, st) = (d.addr.clone(), seen.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
            rt.block_on(async move {
                let (mut ws, _) =
                    tokio_tungstenite::connect_async(format!("ws://{addr}/api/ws")).await.unwrap();
                while !st.load(Ordering::Relaxed) {
                    let Ok(Some(Ok(Message::Text(t)))) =
                        tokio::time::timeout(Duration::from_millis(200), ws.next()).await
                    else {
                        continue;
                    };
                    let v: Value = serde_json::from_str(&t).unwrap();
                    s.lock().unwrap().push(Seen {
                        t_s: v["t_s"].as_f64().unwrap(),
                        moving: (1..=4).any(|i| v[format!("pwm{i}")].as_i64().unwrap_or(0) != 0),
                        lease_until_s: v["teleop_lease_until_s"].as_f64(),
                    });
                }
            });
        });
        // Subscribed before anything is driven.
        std::thread::sleep(Duration::from_millis(300));
        Ticks { seen, stop, thread: Some(thread) }
    }

    pub fn all(&self) -> Vec<Seen> {
        self.seen.lock().unwrap().clone()
    }

    /// Waits until a tick satisfies `pred`.
    pub fn wait(&self, within: Duration, pred: impl Fn(&Seen) -> bool) -> Seen {
        let t = Instant::now();
        while t.elapsed() < within {
            if let Some(s) = self.all().into_iter().find(|s| pred(s)) {
                return s;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        panic!("no such tick within {within:?}");
    }
}

impl Drop for Ticks {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The deadman, from the ticks: the last lease the loop published, every
/// tick after it with the motors at 0, and how long after the lease the
/// first such tick came, s.
pub fn deadman(ticks: &[Seen]) -> (f64, f64) {
    let lease = ticks.iter().filter_map(|s| s.lease_until_s).fold(f64::NEG_INFINITY, f64::max);
    assert!(lease.is_finite(), "no tick carried a lease");
    for s in ticks.iter().filter(|s| s.t_s > lease) {
        assert!(!s.moving, "a tick {:.1} ms after the lease ended drives the motors", (s.t_s - lease) * 1e3);
    }
    let first = ticks.iter().find(|s| s.t_s > lease).expect("a tick after the lease");
    (lease, first.t_s - lease)
}
