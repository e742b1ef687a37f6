//! CPU-heavy request work — building a 100,000-point path, its curve and
//! heading marks, a twin fitted for a tune — on workers of its own, never
//! on the async workers that answer `POST /api/estop` and `/api/health`.
//!
//! The API has two async workers on a 2-core machine. A preview of a big
//! path held one for 150–260 ms, and with two of them busy the e-stop's
//! answer (which follows the stop) waited up to half a second. Here the
//! heavy work runs on [`WORKERS`] threads of their own at a lower CPU
//! priority, at most [`SLOTS`] jobs admitted at a time (running or waiting);
//! one more is refused at once with 503 and `Retry-After`, so a burst can
//! neither queue up without bound nor hold memory it has not got. After
//! each job the allocator gives its freed memory back to the system.

use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};

use axum::http::StatusCode;
use tokio::sync::{Semaphore, oneshot};

use super::error::{ApiError, ApiResult};

/// Threads that do the heavy work: one, so that a core is always left to
/// the control loop and the API on a 2-core machine.
pub const WORKERS: usize = 1;
/// Jobs admitted at once, running or waiting for the worker.
pub const SLOTS: usize = 4;
/// The workers' niceness: below the API and the loop, above a tune (19).
const NICE: i32 = 10;

type Job = Box<dyn FnOnce() + Send>;

/// The heavy-work queue.
pub struct Heavy {
    queue: SyncSender<Job>,
    slots: Arc<Semaphore>,
}

impl Default for Heavy {
    fn default() -> Self {
        Self::start(WORKERS, SLOTS)
    }
}

impl Heavy {
    /// `workers` threads, `slots` jobs admitted at once.
    pub fn start(workers: usize, slots: usize) -> Self {
        let (queue, jobs) = sync_channel(slots.max(1));
        let jobs = Arc::new(std::sync::Mutex::new(jobs));
        for i in 0..workers.max(1) {
            let jobs = jobs.clone();
            let spawned = std::thread::Builder::new().name(format!("heavy-{i}")).spawn(move || work(&jobs));
            if let Err(e) = spawned {
                tracing::error!(error = %e, "could not start a heavy-work thread");
            }
        }
        Self { queue, slots: Arc::new(Semaphore::new(slots.max(1))) }
    }

    /// `f` on a heavy-work thread; 503 with `Retry-After` when as many jobs
    /// as there are slots are already admitted (`what` names the request).
    pub async fn run<T: Send + 'static>(
        &self,
        what: &str,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> ApiResult<T> {
        let Ok(permit) = self.slots.clone().try_acquire_owned() else {
            return Err(ApiError(
                StatusCode::SERVICE_UNAVAILABLE,
                format!("{what}: the daemon is busy with {SLOTS} large requests; try again in a second"),
            ));
        };
        let (tx, rx) = oneshot::channel();
        // The slot is given back before the answer, so that a client that
        // sends its next request as soon as it has one finds it free.
        let job: Job = Box::new(move || {
            let r = std::panic::catch_unwind(AssertUnwindSafe(f));
            drop(permit);
            let _ = tx.send(r);
        });
        if self.queue.try_send(job).is_err() {
            return Err(ApiError::internal(format!("{what}: the heavy-work thread has stopped")));
        }
        match rx.await {
            Ok(Ok(v)) => Ok(v),
            Ok(Err(_)) => Err(ApiError::internal(format!("{what}: the work failed (a bug; see the log)"))),
            Err(_) => Err(ApiError::internal(format!("{what}: the heavy-work thread has stopped"))),
        }
    }
}

/// A worker: jobs one at a time, and the memory each freed handed back.
fn work(jobs: &std::sync::Mutex<Receiver<Job>>) {
    lower_priority();
    loop {
        let next = match jobs.lock() {
            Ok(rx) => rx.recv(),
            Err(_) => return,
        };
        let Ok(job) = next else { return };
        job();
        give_back_memory();
    }
}

fn lower_priority() {
    // On Linux, PRIO_PROCESS with id 0 sets the calling thread's niceness.
    // SAFETY: setpriority only reads its integer arguments.
    let r = unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, NICE) };
    if r != 0 {
        tracing::debug!("could not lower the heavy-work thread's priority");
    }
}

/// glibc keeps what a burst of large requests freed in its arenas; trimming
/// after each job returns it, so the daemon's footprint after a burst is
/// what it was before (measured in `tests/it/heavy.rs`).
fn give_back_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only walks the allocator's own free lists.
    unsafe {
        libc::malloc_trim(0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn jobs_run_off_the_caller_and_a_full_queue_refuses_at_once() {
        let heavy = Heavy::start(1, 2);
        let caller = std::thread::current().id();
        let ran_on = heavy.run("test", move || std::thread::current().id()).await.unwrap();
        assert_ne!(ran_on, caller, "the job ran on the caller's thread");
        // Two slots: one running (blocked), one waiting; a third is refused.
        let (release, gate) = std::sync::mpsc::channel::<()>();
        let gate = std::sync::Mutex::new(gate);
        let slow = heavy.run("slow", move || {
            let _ = gate.lock().unwrap().recv();
        });
        let waiting = heavy.run("waiting", || 2);
        let refused = heavy.run("refused", || 3);
        let (slow, waiting, refused) = tokio::join!(slow, waiting, async {
            let r = refused.await;
            release.send(()).unwrap();
            r
        });
        assert!(slow.is_ok() && waiting.unwrap() == 2);
        let e = refused.unwrap_err();
        assert_eq!(e.0, StatusCode::SERVICE_UNAVAILABLE, "{}", e.1);
        assert!(e.1.contains("busy"), "{}", e.1);
        // A job that panics is a 500, and the worker lives on.
        let e = heavy.run("panics", || panic!("a bug")).await.unwrap_err();
        assert_eq!(e.0, StatusCode::INTERNAL_SERVER_ERROR);
        assert_eq!(heavy.run("after", || 4).await.unwrap(), 4);
    }
}
