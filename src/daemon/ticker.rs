//! A precise periodic tick for the control loop, from a Linux `timerfd`.
//!
//! tokio's timer wheel has millisecond granularity and fires late by up to a
//! millisecond, which alone would break a ±0.2 ms jitter budget at 15 ms. A
//! `timerfd` on `CLOCK_MONOTONIC` with an absolute periodic schedule is woken
//! by the kernel's high-resolution timers; tokio only waits for its
//! readiness, and the schedule never drifts because the kernel keeps it.

use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::time::Duration;

use tokio::io::Interest;
use tokio::io::unix::AsyncFd;

/// A periodic timer.
pub struct Ticker {
    fd: AsyncFd<OwnedFd>,
}

impl Ticker {
    /// A timer firing every `period`, first one `period` from now. Must be
    /// called inside a tokio runtime.
    pub fn new(period: Duration) -> io::Result<Ticker> {
        // SAFETY: timerfd_create/settime with checked results; the descriptor
        // is owned by an OwnedFd from the moment it exists.
        let fd = unsafe {
            let raw = libc::timerfd_create(libc::CLOCK_MONOTONIC, libc::TFD_NONBLOCK | libc::TFD_CLOEXEC);
            if raw < 0 {
                return Err(io::Error::last_os_error());
            }
            let fd = OwnedFd::from_raw_fd(raw);
            let ts = timespec(period);
            let spec = libc::itimerspec { it_interval: ts, it_value: ts };
            if libc::timerfd_settime(fd.as_raw_fd(), 0, &spec, std::ptr::null_mut()) != 0 {
                return Err(io::Error::last_os_error());
            }
            fd
        };
        // SAFETY: the OwnedFd is moved into the AsyncFd, which owns it until drop.
        let fd = unsafe { AsyncFd::register_with_interest(fd, Interest::READABLE)? };
        Ok(Ticker { fd })
    }

    /// Waits for the next expiry; returns how many expired since the last
    /// call (more than 1 means ticks were missed: an overrun).
    pub async fn tick(&mut self) -> io::Result<u64> {
        loop {
            let mut guard = self.fd.readable().await?;
            let mut buf = [0u8; 8];
            // SAFETY: reading 8 bytes from our own timerfd into an 8-byte buffer.
            let n = unsafe { libc::read(guard.get_inner().as_raw_fd(), buf.as_mut_ptr().cast(), 8) };
            if n == 8 {
                return Ok(u64::from_ne_bytes(buf));
            }
            let err = io::Error::last_os_error();
            if err.kind() == io::ErrorKind::WouldBlock {
                guard.clear_ready();
                continue;
            }
            return Err(err);
        }
    }
}

fn timespec(d: Duration) -> libc::timespec {
    libc::timespec { tv_sec: d.as_secs() as libc::time_t, tv_nsec: d.subsec_nanos() as libc::c_long }
}

/// Asks for real-time scheduling for the calling thread (SCHED_FIFO); returns
/// whether the kernel agreed. Without the privilege the loop still runs, on
/// the normal scheduler, with more jitter under load.
pub fn try_realtime(priority: i32) -> bool {
    // SAFETY: sched_setscheduler on the calling thread with a valid param.
    unsafe {
        let param = libc::sched_param { sched_priority: priority };
        libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn ticks_at_the_period() {
        let mut t = Ticker::new(Duration::from_millis(5)).unwrap();
        let start = std::time::Instant::now();
        let mut n = 0;
        while n < 20 {
            n += t.tick().await.unwrap();
        }
        let ms = start.elapsed().as_secs_f64() * 1e3;
        // The kernel keeps the schedule: 20 expiries cannot come before 100 ms.
        // (Jitter is measured by `mwr bench perf`, not asserted here.)
        assert!((99.0..1000.0).contains(&ms), "{ms} ms");
    }
}
