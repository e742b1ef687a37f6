//! Loop-period statistics behind `/api/status` and `/metrics`: the last
//! periods, overruns, and a jitter histogram.

use serde::Serialize;
use utoipa::ToSchema;

/// Ticks of history kept for the period statistics.
pub const PERIOD_WINDOW: usize = 4000;

/// Loop period history (the last [`PERIOD_WINDOW`] periods) and counters.
#[derive(Debug, Clone)]
pub struct PeriodStats {
    periods_ms: Vec<f32>,
    next: usize,
    /// Ticks handled.
    pub ticks: u64,
    /// Ticks that ran late (missed expiries, or took longer than a period).
    pub overruns: u64,
    /// Timer expiries that found the loop still busy (or paused) and were
    /// folded into the next tick: periods with no tick at all.
    pub missed: u64,
    /// Histogram of |period − nominal| for Prometheus, by [`JITTER_BUCKETS_MS`].
    pub jitter_buckets: [u64; JITTER_BUCKETS_MS.len()],
    /// Periods recorded in the histogram (its `+Inf` bucket and count).
    pub jitter_count: u64,
    /// Sum of their |period − nominal|, ms.
    pub jitter_sum_ms: f64,
}

/// Upper bounds (ms) of the jitter histogram buckets.
pub const JITTER_BUCKETS_MS: [f64; 8] = [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 5.0];

impl Default for PeriodStats {
    fn default() -> Self {
        Self {
            periods_ms: Vec::with_capacity(PERIOD_WINDOW),
            next: 0,
            ticks: 0,
            overruns: 0,
            missed: 0,
            jitter_buckets: [0; JITTER_BUCKETS_MS.len()],
            jitter_count: 0,
            jitter_sum_ms: 0.0,
        }
    }
}

impl PeriodStats {
    /// Records one period.
    pub fn record(&mut self, period_ms: f64, nominal_ms: f64) {
        self.ticks += 1;
        if self.periods_ms.len() < PERIOD_WINDOW {
            self.periods_ms.push(period_ms as f32);
        } else {
            self.periods_ms[self.next] = period_ms as f32;
        }
        self.next = (self.next + 1) % PERIOD_WINDOW;
        let jitter = (period_ms - nominal_ms).abs();
        self.jitter_count += 1;
        self.jitter_sum_ms += jitter;
        if let Some(i) = JITTER_BUCKETS_MS.iter().position(|b| jitter <= *b) {
            self.jitter_buckets[i] += 1;
        }
    }

    /// The most recent period, ms.
    pub fn last_ms(&self) -> Option<f64> {
        if self.periods_ms.is_empty() {
            return None;
        }
        let i = (self.next + PERIOD_WINDOW - 1) % PERIOD_WINDOW;
        self.periods_ms.get(i.min(self.periods_ms.len() - 1)).map(|&p| p as f64)
    }

    /// A copy of the window (for a request handler to summarise off the loop).
    pub fn window(&self) -> Vec<f32> {
        self.periods_ms.clone()
    }
}

/// p50, p99 and max of a set of periods, ms.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, ToSchema)]
pub struct PeriodSummary {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// Smallest.
    pub min: f64,
    /// 99th percentile of |period − nominal|.
    pub p99_jitter: f64,
}

/// Summarises periods (sorting a copy: do it off the control loop).
pub fn summarize(periods_ms: &[f32], nominal_ms: f64) -> PeriodSummary {
    if periods_ms.is_empty() {
        return PeriodSummary::default();
    }
    let mut v: Vec<f64> = periods_ms.iter().map(|&p| p as f64).collect();
    v.sort_by(f64::total_cmp);
    let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    let mut j: Vec<f64> = v.iter().map(|p| (p - nominal_ms).abs()).collect();
    j.sort_by(f64::total_cmp);
    PeriodSummary {
        p50: q(0.5),
        p99: q(0.99),
        max: v[v.len() - 1],
        min: v[0],
        p99_jitter: j[((j.len() - 1) as f64 * 0.99).round() as usize],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_and_summary() {
        let mut s = PeriodStats::default();
        for i in 0..(PERIOD_WINDOW + 100) {
            s.record(15.0 + if i % 100 == 0 { 1.0 } else { 0.0 }, 15.0);
        }
        assert_eq!(s.window().len(), PERIOD_WINDOW);
        let sum = summarize(&s.window(), 15.0);
        assert_eq!((sum.p50, sum.max), (15.0, 16.0));
        assert_eq!(s.ticks, (PERIOD_WINDOW + 100) as u64);
        assert_eq!(s.jitter_buckets[0], (PERIOD_WINDOW + 100 - 41) as u64);
        // The 41 periods 1 ms off are in the 1 ms bucket; a 9 ms one is
        // beyond the last, yet counted (the +Inf bucket).
        assert_eq!(s.jitter_buckets[6], 41);
        s.record(24.0, 15.0);
        assert_eq!(s.jitter_buckets.iter().sum::<u64>(), s.jitter_count - 1);
        assert_eq!(s.jitter_sum_ms, 41.0 + 9.0);
    }
}
