//! A budget for log lines a remote client can cause.
//!
//! The Foxglove SDK's server logs one ERROR line for every message a client
//! sends that it rejects (a subscription to an unknown channel id, say):
//! a client naming 200,000 unknown channels wrote 286 MB of log in 11 s.
//! The front door would do the same with one WARN per refused connection.
//! Each gets a budget: so many lines per window, then silence and a count,
//! which the next window's first line (or the door's periodic summary)
//! reports.

use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// Lines let through per window.
pub const LINES_PER_WINDOW: u32 = 20;
/// The window, s.
pub const WINDOW_S: f64 = 10.0;

/// Lines allowed per window; the rest counted. Time is passed in.
#[derive(Debug, Clone, Default)]
pub struct LogBudget {
    window_start_s: Option<f64>,
    used: u32,
    suppressed: u64,
}

impl LogBudget {
    /// Whether a line at `now_s` may be written; if not, it is counted.
    pub fn allow(&mut self, now_s: f64) -> bool {
        if self.window_start_s.is_none_or(|t| now_s - t >= WINDOW_S) {
            self.window_start_s = Some(now_s);
            self.used = 0;
        }
        if self.used < LINES_PER_WINDOW {
            self.used += 1;
            true
        } else {
            self.suppressed += 1;
            false
        }
    }

    /// Lines suppressed since the last call.
    pub fn take_suppressed(&mut self) -> u64 {
        std::mem::take(&mut self.suppressed)
    }
}

/// The SDK's lines (target `foxglove…`), on the process's clock.
static SDK: Mutex<Option<(Instant, LogBudget)>> = Mutex::new(None);
/// Lines of the SDK suppressed and not yet reported.
static SDK_SUPPRESSED: AtomicU64 = AtomicU64::new(0);

/// The log's filter: every event of a `foxglove…` target spends the SDK's
/// budget (asked once per event, on the process's clock); other events
/// pass.
#[derive(Debug, Clone, Copy, Default)]
pub struct SdkBudget;

fn is_sdk(meta: &tracing::Metadata<'_>) -> bool {
    meta.is_event() && meta.target().starts_with("foxglove")
}

impl<S> tracing_subscriber::layer::Filter<S> for SdkBudget {
    fn enabled(&self, _: &tracing::Metadata<'_>, _: &tracing_subscriber::layer::Context<'_, S>) -> bool {
        true
    }

    fn callsite_enabled(&self, meta: &'static tracing::Metadata<'static>) -> tracing::subscriber::Interest {
        // A budget changes its mind: the SDK's call sites are asked each time.
        if is_sdk(meta) {
            tracing::subscriber::Interest::sometimes()
        } else {
            tracing::subscriber::Interest::always()
        }
    }

    fn event_enabled(
        &self,
        event: &tracing::Event<'_>,
        _: &tracing_subscriber::layer::Context<'_, S>,
    ) -> bool {
        if !is_sdk(event.metadata()) {
            return true;
        }
        let Ok(mut g) = SDK.lock() else { return true };
        let (t0, budget) = g.get_or_insert_with(|| (Instant::now(), LogBudget::default()));
        let ok = budget.allow(t0.elapsed().as_secs_f64());
        SDK_SUPPRESSED.fetch_add(budget.take_suppressed(), Ordering::Relaxed);
        ok
    }
}

/// Lines of the SDK's server suppressed since the last call (the door
/// reports them).
pub fn take_sdk_suppressed() -> u64 {
    SDK_SUPPRESSED.swap(0, Ordering::Relaxed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flood_costs_a_few_lines_per_window() {
        let mut b = LogBudget::default();
        let allowed = (0..200_000).filter(|i| b.allow(*i as f64 * 1e-4)).count();
        // 20 s of flood: two windows' worth.
        assert_eq!(allowed, 2 * LINES_PER_WINDOW as usize);
        assert_eq!(b.take_suppressed(), 200_000 - allowed as u64);
        assert_eq!(b.take_suppressed(), 0);
        assert!(b.allow(100.0), "a new window");
    }
}
