//! A precise periodic tick for the control loop, from a Linux `timerfd`.
//!
//! tokio's timer wheel has millisecond granularity and fires late by up to a
//! millisecond, which alone would break a ±0.2 ms jitter budget at 15 ms. A
//! `timerfd` on `CLOCK_MONOTONIC` with an absolute periodic schedule is woken
//! by the kernel's high-resolution timers; tokio only waits for its
//! readiness, and the schedule never drifts because the kernel keeps it.

use std::io;
use std::os::fd::{AsFd, AsRawFd, RawFd};
use std::time::Duration;

use nix::errno::Errno;
use nix::sys::time::TimeSpec;
use nix::sys::timerfd::{ClockId, Expiration, TimerFd, TimerFlags, TimerSetTimeFlags};
use tokio::io::Interest;
use tokio::io::unix::AsyncFd;

/// The timer as tokio's reactor needs it (a raw descriptor to watch).
struct Timer(TimerFd);

impl AsRawFd for Timer {
    fn as_raw_fd(&self) -> RawFd {
        self.0.as_fd().as_raw_fd()
    }
}

/// A periodic timer.
pub struct Ticker {
    fd: AsyncFd<Timer>,
}

impl Ticker {
    /// A timer firing every `period`, first one `period` from now. Must be
    /// called inside a tokio runtime.
    pub fn new(period: Duration) -> io::Result<Ticker> {
        let timer =
            TimerFd::new(ClockId::CLOCK_MONOTONIC, TimerFlags::TFD_NONBLOCK | TimerFlags::TFD_CLOEXEC)?;
        timer.set(Expiration::Interval(TimeSpec::from_duration(period)), TimerSetTimeFlags::empty())?;
        // SAFETY: `Timer` owns the timerfd; its descriptor stays open and the
        // same for as long as the AsyncFd holds it.
        let fd = unsafe { AsyncFd::register_with_interest(Timer(timer), Interest::READABLE) }?;
        Ok(Ticker { fd })
    }

    /// Waits for the next expiry; returns how many expired since the last
    /// call (more than 1 means ticks were missed: an overrun).
    pub async fn tick(&mut self) -> io::Result<u64> {
        loop {
            let mut guard = self.fd.readable().await?;
            let mut buf = [0u8; 8];
            match nix::unistd::read(guard.get_inner().0.as_fd(), &mut buf) {
                Ok(8) => return Ok(u64::from_ne_bytes(buf)),
                Ok(n) => return Err(io::Error::other(format!("timerfd read {n} bytes, not 8"))),
                Err(Errno::EAGAIN) => guard.clear_ready(),
                Err(Errno::EINTR) => {}
                Err(e) => return Err(e.into()),
            }
        }
    }
}

/// Asks for real-time scheduling for the calling thread (SCHED_FIFO); returns
/// whether the kernel agreed. Without the privilege the loop still runs, on
/// the normal scheduler, with more jitter under load. (`nix` does not wrap
/// `sched_setscheduler`, hence the one libc call.)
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
