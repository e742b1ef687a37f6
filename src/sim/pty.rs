//! The twin in real time behind a pseudo-terminal.
//!
//! A pty's slave end looks exactly like a USB serial adapter (`/dev/pts/N`),
//! so the daemon reaches the twin through the same serial code it uses for a
//! real robot. The twin thread owns the master end, steps the physics to the
//! wall clock every millisecond, and models UART byte timing itself (a pty
//! delivers instantly whatever baud rate is set).
//!
//! The thread also holds a slave descriptor open, in raw mode: without it,
//! the line discipline would echo the twin's own output back to it before
//! any client has configured the port, and reads on the master would fail
//! with `EIO` whenever no client is connected.

use std::ffi::CStr;
use std::fs::File;
use std::io::{self, Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::{Path, PathBuf};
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
    stop: Arc<AtomicBool>,
    shared: Arc<Mutex<Shared>>,
    thread: Option<JoinHandle<()>>,
}

impl PtyTwin {
    /// Opens a pty and starts the twin behind it.
    pub fn spawn(cfg: TwinConfig) -> io::Result<PtyTwin> {
        let (master, slave, path) = open_pty()?;
        let stop = Arc::new(AtomicBool::new(false));
        let shared = Arc::new(Mutex::new(Shared::default()));
        let thread = {
            let (stop, shared) = (stop.clone(), shared.clone());
            std::thread::Builder::new()
                .name("twin".into())
                .spawn(move || serve(Twin::new(cfg), master, slave, &stop, &shared))?
        };
        Ok(PtyTwin { path, stop, shared, thread: Some(thread) })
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
}

impl Drop for PtyTwin {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn serve(mut twin: Twin, master: OwnedFd, _slave: OwnedFd, stop: &AtomicBool, shared: &Mutex<Shared>) {
    let mut master = File::from(master);
    let start = Instant::now();
    let mut rx = [0u8; 1024];
    let mut tx = Vec::with_capacity(4096);
    let mut tick: u64 = 0;
    while !stop.load(Ordering::Relaxed) {
        loop {
            match master.read(&mut rx) {
                Ok(0) => break,
                Ok(n) => twin.host_send(&rx[..n]),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(_) => break, // WouldBlock, or EIO while no client is attached
            }
        }
        let now_us = start.elapsed().as_micros() as u64;
        twin.advance_to(now_us);
        tx.clear();
        twin.host_recv(&mut tx);
        write_or_drop(&mut master, &tx);

        tick += 1;
        if tick.is_multiple_of(10) {
            exchange(&mut twin, shared);
        }
        // Sleep to the next millisecond boundary of the schedule.
        let next = Duration::from_micros((now_us / 1000 + 1) * 1000);
        if let Some(d) = next.checked_sub(start.elapsed()) {
            std::thread::sleep(d);
        }
    }
}

/// Writes what the pty will take; the rest is lost, as on a UART whose
/// receiver is not listening.
fn write_or_drop(master: &mut File, mut bytes: &[u8]) {
    while !bytes.is_empty() {
        match master.write(bytes) {
            Ok(0) => return,
            Ok(n) => bytes = &bytes[n..],
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(_) => return,
        }
    }
}

fn exchange(twin: &mut Twin, shared: &Mutex<Shared>) {
    let Ok(mut s) = shared.lock() else { return };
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
fn open_pty() -> io::Result<(OwnedFd, OwnedFd, PathBuf)> {
    // SAFETY: plain libc calls on descriptors we own; each result is checked,
    // and every descriptor is wrapped in an OwnedFd right after it is created.
    unsafe {
        let m = libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY | libc::O_NONBLOCK);
        if m < 0 {
            return Err(io::Error::last_os_error());
        }
        let master = OwnedFd::from_raw_fd(m);
        if libc::grantpt(m) != 0 || libc::unlockpt(m) != 0 {
            return Err(io::Error::last_os_error());
        }
        let mut name = [0 as libc::c_char; 128];
        if libc::ptsname_r(m, name.as_mut_ptr(), name.len()) != 0 {
            return Err(io::Error::last_os_error());
        }
        let path = PathBuf::from(CStr::from_ptr(name.as_ptr()).to_string_lossy().into_owned());
        let s = libc::open(name.as_ptr(), libc::O_RDWR | libc::O_NOCTTY | libc::O_NONBLOCK);
        if s < 0 {
            return Err(io::Error::last_os_error());
        }
        let slave = OwnedFd::from_raw_fd(s);
        let mut tio: libc::termios = std::mem::zeroed();
        if libc::tcgetattr(slave.as_raw_fd(), &mut tio) != 0 {
            return Err(io::Error::last_os_error());
        }
        libc::cfmakeraw(&mut tio);
        if libc::tcsetattr(slave.as_raw_fd(), libc::TCSANOW, &tio) != 0 {
            return Err(io::Error::last_os_error());
        }
        Ok((master, slave, path))
    }
}
