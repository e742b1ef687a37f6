//! The twin in real time behind a pseudo-terminal.
//!
//! A pty's slave end looks exactly like a USB serial adapter (`/dev/pts/N`),
//! so the daemon reaches the twin through the same serial code it uses for a
//! real robot. The [`TwinDriver`] owns the master end, steps the physics to
//! the wall clock every millisecond, and models UART byte timing itself (a
//! pty delivers instantly whatever baud rate is set).
//!
//! The driver also holds a slave descriptor open, in raw mode: without it,
//! the line discipline would echo the twin's own output back to it before
//! any client has configured the port, and reads on the master would fail
//! with `EIO` whenever no client is connected.

use std::fs::File;
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};

use nix::pty::{PtyMaster, grantpt, posix_openpt, ptsname_r, unlockpt};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::config::{FaultKind, TwinConfig};
use super::twin::{Truth, Twin};

/// Requests to the twin thread and what it publishes back.
#[derive(Debug, Default)]
struct Shared {
    inject: Vec<(FaultKind, f64)>,
    clear_faults: bool,
    truth: Option<Truth>,
    resets: u32,
}

/// A running real-time twin.
pub struct PtyTwin {
    path: PathBuf,
    cfg: TwinConfig,
    stop: Arc<AtomicBool>,
    shared: Arc<Mutex<Shared>>,
    thread: Option<JoinHandle<()>>,
}

impl PtyTwin {
    /// Opens a pty and starts the twin behind it on its own thread.
    pub fn spawn(cfg: TwinConfig) -> io::Result<PtyTwin> {
        let (mut twin, driver) = Self::open(cfg)?;
        let stop = twin.stop.clone();
        let thread =
            std::thread::Builder::new().name("twin".into()).spawn(move || driver.run_blocking(&stop))?;
        twin.thread = Some(thread);
        Ok(twin)
    }

    /// Opens a pty and returns the handle and the driver, for a caller that
    /// runs the twin on a thread of its own choosing ([`TwinDriver::run`]).
    ///
    /// The daemon runs its embedded twin on the control loop's thread: on a
    /// machine whose CPUs can be stalled one at a time (a busy VM host), a
    /// twin on another thread could be frozen while the loop runs, and the
    /// loop would rightly call the link dead; sharing a thread, they stall
    /// together, as a robot and its host never would.
    pub fn open(cfg: TwinConfig) -> io::Result<(PtyTwin, TwinDriver)> {
        let (master, slave, path) = open_pty()?;
        let stop = Arc::new(AtomicBool::new(false));
        let shared = Arc::new(Mutex::new(Shared::default()));
        let now = Instant::now();
        let driver = TwinDriver {
            twin: Twin::new(cfg.clone()),
            master,
            _slave: slave,
            shared: shared.clone(),
            start: now,
            frozen: Duration::ZERO,
            last_wake: now,
            rx: vec![0u8; 1024],
            tx: Vec::with_capacity(4096),
            iterations: 0,
        };
        Ok((PtyTwin { path, cfg, stop, shared, thread: None }, driver))
    }

    /// What the twin was built from (`mwr tune` tunes on a copy of it when
    /// no calibration with steps is active).
    pub fn config(&self) -> &TwinConfig {
        &self.cfg
    }

    /// The device path to open, e.g. `/dev/pts/7`.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Injects a fault now, for `duration_s`.
    pub fn inject(&self, kind: FaultKind, duration_s: f64) {
        if let Ok(mut s) = self.shared.lock() {
            s.inject.push((kind, duration_s));
        }
    }

    /// Ends every fault.
    pub fn clear_faults(&self) {
        if let Ok(mut s) = self.shared.lock() {
            s.clear_faults = true;
        }
    }

    /// The latest ground truth (for tests and the API's sim endpoints).
    pub fn truth(&self) -> Option<Truth> {
        self.shared.lock().ok().and_then(|s| s.truth)
    }

    /// MCU resets so far.
    pub fn resets(&self) -> u32 {
        self.shared.lock().map(|s| s.resets).unwrap_or(0)
    }

    /// The flag that stops the driver (set on drop).
    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        self.stop.clone()
    }
}

impl Drop for PtyTwin {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A wall-clock gap longer than this means the driver was not running (a
/// stalled or paused machine): the twin's world stands still for it instead
/// of lurching forward.
const FREEZE_AFTER: Duration = Duration::from_millis(20);

/// Moves bytes between the pty and the twin, and keeps the twin on the clock.
pub struct TwinDriver {
    twin: Twin,
    master: PtyMaster,
    _slave: File,
    shared: Arc<Mutex<Shared>>,
    start: Instant,
    frozen: Duration,
    last_wake: Instant,
    rx: Vec<u8>,
    tx: Vec<u8>,
    iterations: u64,
}

impl TwinDriver {
    /// One round: read the host's bytes, step the physics to now, write what
    /// the MCU sent. Returns how long to sleep until the next round.
    pub fn service(&mut self) -> Duration {
        loop {
            match self.master.read(&mut self.rx) {
                Ok(0) => break,
                Ok(n) => self.twin.host_send(&self.rx[..n]),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(_) => break, // WouldBlock, or EIO while no client is attached
            }
        }
        let wake = Instant::now();
        let gap = wake - self.last_wake;
        if gap > FREEZE_AFTER {
            tracing::debug!(
                gap_ms = gap.as_secs_f64() * 1e3,
                "twin driver was stalled; freezing the twin's clock"
            );
            self.frozen += gap - Duration::from_millis(1);
        }
        self.last_wake = wake;
        let now_us = (wake - self.start - self.frozen).as_micros() as u64;
        self.twin.advance_to(now_us);
        self.tx.clear();
        self.twin.host_recv(&mut self.tx);
        write_or_drop(&mut self.master, &self.tx);

        self.iterations += 1;
        if self.iterations.is_multiple_of(10) {
            exchange(&mut self.twin, &self.shared);
        }
        let next = Duration::from_micros((now_us / 1000 + 1) * 1000) + self.frozen;
        next.saturating_sub(self.start.elapsed())
    }

    /// Runs on the current thread until `stop` is set.
    pub fn run_blocking(mut self, stop: &AtomicBool) {
        while !stop.load(Ordering::Relaxed) {
            let d = self.service();
            std::thread::sleep(d);
        }
    }

    /// Runs as a task of the current tokio runtime until `stop` is set.
    pub async fn run(mut self, stop: Arc<AtomicBool>) {
        while !stop.load(Ordering::Relaxed) {
            let d = self.service();
            tokio::time::sleep(d.max(Duration::from_micros(500))).await;
        }
    }
}

/// Writes what the pty will take; the rest is lost, as on a UART whose
/// receiver is not listening.
fn write_or_drop(master: &mut PtyMaster, mut bytes: &[u8]) {
    while !bytes.is_empty() {
        match master.write(bytes) {
            Ok(0) => return,
            Ok(n) => bytes = &bytes[n..],
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(_) => return,
        }
    }
}

/// Never waits: the daemon runs this driver on its robot loop's thread, and an
/// API handler may be holding the lock; the exchange simply happens a few
/// milliseconds later.
fn exchange(twin: &mut Twin, shared: &Mutex<Shared>) {
    let Ok(mut s) = shared.try_lock() else { return };
    if std::mem::take(&mut s.clear_faults) {
        twin.clear_faults();
    }
    for (kind, duration) in s.inject.drain(..) {
        twin.inject(kind, duration);
    }
    s.truth = Some(twin.truth());
    s.resets = twin.resets();
}

/// `posix_openpt` + `grantpt` + `unlockpt`, the master non-blocking, and the
/// slave opened once and put in raw mode.
fn open_pty() -> io::Result<(PtyMaster, File, PathBuf)> {
    use nix::fcntl::OFlag;
    use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
    use std::os::unix::fs::OpenOptionsExt;

    let master = posix_openpt(OFlag::O_RDWR | OFlag::O_NOCTTY | OFlag::O_NONBLOCK)?;
    grantpt(&master)?;
    unlockpt(&master)?;
    let path = PathBuf::from(ptsname_r(&master)?);
    let slave = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
        .open(&path)?;
    let mut tio = tcgetattr(&slave)?;
    cfmakeraw(&mut tio);
    tcsetattr(&slave, SetArg::TCSANOW, &tio)?;
    Ok((master, slave, path))
}
