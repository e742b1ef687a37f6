//! The suites' worker pool: jobs shared out to threads, results in job order.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Runs `f` on every job on `threads` workers, each taking the next job
/// when it is free; `progress(done, total)` after each. The results come
/// back in the order of `jobs`.
pub fn run_all<J: Sync, R: Send>(
    jobs: &[J],
    threads: usize,
    progress: impl Fn(usize, usize) + Sync,
    f: impl Fn(&J) -> R + Sync,
) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let out = Mutex::new(Vec::with_capacity(jobs.len()));
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(job) = jobs.get(k) else { break };
                    let r = f(job);
                    if let Ok(mut o) = out.lock() {
                        o.push((k, r));
                    }
                    progress(done.fetch_add(1, Ordering::Relaxed) + 1, jobs.len());
                }
            });
        }
    });
    let mut v = out.into_inner().unwrap_or_default();
    v.sort_by_key(|(k, _)| *k);
    v.into_iter().map(|(_, r)| r).collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn every_job_once_in_job_order() {
        let jobs: Vec<u64> = (0..100).collect();
        let seen = std::sync::atomic::AtomicUsize::new(0);
        let out = super::run_all(
            &jobs,
            3,
            |d, t| assert!(d <= t),
            |j| {
                seen.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                j * 2
            },
        );
        assert_eq!(out, jobs.iter().map(|j| j * 2).collect::<Vec<_>>());
        assert_eq!(seen.into_inner(), 100);
    }
}
