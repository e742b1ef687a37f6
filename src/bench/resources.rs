//! What a running daemon holds under load — file descriptors on its
//! database and resident memory, read from `/proc` — for `mwr bench perf`
//! and the test that bounds them.
//!
//! Two loads: many REST clients at once (every read needs a database
//! connection; the pool must bound them), and many slow downloads of one
//! recording at once (each must hold a chunk, not the file). The figures
//! are sampled from `/proc/<pid>` every 10 ms while the load runs.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use super::perf::agent;

/// Descriptors `pid` holds on the SQLite database `db`: the file, its WAL
/// and its shared memory.
pub fn db_fds(pid: u32, db: &Path) -> std::io::Result<usize> {
    let db = db.canonicalize()?;
    let names = [db.clone(), wal_of(&db, "-wal"), wal_of(&db, "-shm")];
    let mut n = 0;
    for entry in std::fs::read_dir(format!("/proc/{pid}/fd"))? {
        if let Ok(target) = std::fs::read_link(entry?.path())
            && names.contains(&target)
        {
            n += 1;
        }
    }
    Ok(n)
}

fn wal_of(db: &Path, suffix: &str) -> PathBuf {
    let mut s = db.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

/// Resident memory of `pid`, KiB (`VmRSS`).
pub fn rss_kib(pid: u32) -> std::io::Result<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .ok_or_else(|| std::io::Error::other(format!("no VmRSS in /proc/{pid}/status")))
}

/// The most of each figure seen while a load ran.
#[derive(Debug, Clone, Copy, Default)]
pub struct Peaks {
    /// Descriptors on the database.
    pub db_fds: usize,
    /// Resident memory, KiB.
    pub rss_kib: u64,
}

/// Samples `pid` every 10 ms on a thread of its own until dropped.
struct Sampler {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<Peaks>>,
}

impl Sampler {
    fn start(pid: u32, db: PathBuf) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let thread = std::thread::spawn(move || {
            let mut p = Peaks::default();
            while !s.load(Ordering::Relaxed) {
                p.db_fds = p.db_fds.max(db_fds(pid, &db).unwrap_or(0));
                p.rss_kib = p.rss_kib.max(rss_kib(pid).unwrap_or(0));
                std::thread::sleep(Duration::from_millis(10));
            }
            p
        });
        Self { stop, thread: Some(thread) }
    }

    fn finish(mut self) -> Peaks {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().and_then(|t| t.join().ok()).unwrap_or_default()
    }
}

/// Figures of [`rest_load`].
#[derive(Debug, Clone, Copy)]
pub struct RestLoad {
    /// Clients at once.
    pub clients: usize,
    /// Requests answered 200 / otherwise.
    pub ok: u64,
    /// Requests that failed (a status other than 200, or no answer).
    pub failed: u64,
    /// Before the load.
    pub idle: Peaks,
    /// The most during the load.
    pub peak: Peaks,
    /// Two seconds after it.
    pub after: Peaks,
}

/// `clients` REST clients at once for `duration`, each reading the
/// database-backed endpoints in turn (run list, a run, the path list, the
/// status) with `pause` between requests.
pub fn rest_load(
    addr: &str,
    pid: u32,
    db: &Path,
    clients: usize,
    duration: Duration,
    pause: Duration,
) -> std::io::Result<RestLoad> {
    let now = || Ok::<_, std::io::Error>(Peaks { db_fds: db_fds(pid, db)?, rss_kib: rss_kib(pid)? });
    let idle = now()?;
    let (ok, failed) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
    let sampler = Sampler::start(pid, db.to_path_buf());
    let deadline = Instant::now() + duration;
    let workers: Vec<_> = (0..clients)
        .map(|w| {
            let (addr, ok, failed) = (addr.to_string(), ok.clone(), failed.clone());
            std::thread::spawn(move || {
                const PATHS: [&str; 4] = ["/api/runs", "/api/runs/1", "/api/paths", "/api/status"];
                let http = agent();
                let mut i = w;
                while Instant::now() < deadline {
                    let path = PATHS[i % PATHS.len()];
                    let answered = http.get(format!("http://{addr}{path}")).call().is_ok_and(|mut r| {
                        // `/api/runs/1` may not exist yet: a 404 is an answer from the database too.
                        let good = r.status() == 200 || (path == "/api/runs/1" && r.status() == 404);
                        good && r.body_mut().read_to_vec().is_ok()
                    });
                    if answered { &ok } else { &failed }.fetch_add(1, Ordering::Relaxed);
                    i += 1;
                    std::thread::sleep(pause);
                }
            })
        })
        .collect();
    for w in workers {
        let _ = w.join();
    }
    let peak = sampler.finish();
    std::thread::sleep(Duration::from_secs(2));
    let after = now()?;
    Ok(RestLoad {
        clients,
        ok: ok.load(Ordering::Relaxed),
        failed: failed.load(Ordering::Relaxed),
        idle,
        peak,
        after,
    })
}

/// Figures of [`downloads`].
#[derive(Debug, Clone, Copy)]
pub struct Downloads {
    /// Downloads at once.
    pub clients: usize,
    /// The recording's size, bytes.
    pub bytes: u64,
    /// Downloads that got every byte.
    pub complete: usize,
    /// Resident memory before, KiB.
    pub rss_before_kib: u64,
    /// The most during, KiB.
    pub rss_peak_kib: u64,
}

/// `clients` downloads at once of run `run_id`'s recording, each read
/// slowly (64 KiB, then 5 ms) so that all are in flight together.
pub fn downloads(addr: &str, pid: u32, db: &Path, run_id: i64, clients: usize) -> std::io::Result<Downloads> {
    let rss_before_kib = rss_kib(pid)?;
    let sampler = Sampler::start(pid, db.to_path_buf());
    let url = format!("http://{addr}/api/runs/{run_id}/recording.mcap");
    let go = Arc::new(std::sync::Barrier::new(clients));
    let workers: Vec<_> = (0..clients)
        .map(|_| {
            let (url, go) = (url.clone(), go.clone());
            std::thread::spawn(move || -> Option<(u64, u64)> {
                go.wait();
                let mut r = agent().get(&url).call().ok()?;
                let want: u64 = r.headers().get("content-length")?.to_str().ok()?.parse().ok()?;
                let mut body = r.body_mut().with_config().limit(u64::MAX).reader();
                let (mut got, mut buf) = (0u64, vec![0u8; 64 * 1024]);
                loop {
                    match body.read(&mut buf) {
                        Ok(0) => break,
                        Ok(n) => got += n as u64,
                        Err(_) => return None,
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
                Some((got, want))
            })
        })
        .collect();
    let results: Vec<Option<(u64, u64)>> = workers.into_iter().map(|w| w.join().ok().flatten()).collect();
    let peak = sampler.finish();
    let bytes = results.iter().flatten().map(|r| r.1).max().unwrap_or(0);
    let complete = results.iter().flatten().filter(|(got, want)| got == want).count();
    Ok(Downloads { clients, bytes, complete, rss_before_kib, rss_peak_kib: peak.rss_kib })
}

impl std::fmt::Display for RestLoad {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} REST clients: {} answered, {} failed; descriptors on mwr.db {} idle, {} at most, {} after; \
             RSS {:.1} MB idle, {:.1} MB at most, {:.1} MB after",
            self.clients,
            self.ok,
            self.failed,
            self.idle.db_fds,
            self.peak.db_fds,
            self.after.db_fds,
            mb(self.idle.rss_kib),
            mb(self.peak.rss_kib),
            mb(self.after.rss_kib)
        )
    }
}

impl std::fmt::Display for Downloads {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} downloads at once of a {:.1} MB recording: {} complete; RSS {:.1} MB before, {:.1} MB at most (+{:.1} MB)",
            self.clients,
            self.bytes as f64 / 1e6,
            self.complete,
            mb(self.rss_before_kib),
            mb(self.rss_peak_kib),
            mb(self.rss_peak_kib.saturating_sub(self.rss_before_kib))
        )
    }
}

fn mb(kib: u64) -> f64 {
    kib as f64 * 1024.0 / 1e6
}
