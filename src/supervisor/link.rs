//! The link phase's bookkeeping — owned here and nowhere else — and the
//! timing that moves it.

use crate::telemetry::LinkPhase;

/// `Hello` is repeated this often while no reply comes.
pub const HELLO_RETRY_S: f64 = 0.25;
/// A robot that speaks another version is asked again this often (it may be reflashed).
pub const MISMATCH_RETRY_S: f64 = 2.0;
/// A tick more than this far from the nominal period was late, ms.
pub const LATE_TICK_MS: f64 = 2.0;
/// On-time ticks in a row that must see the link stale before it is called stale.
pub const STALE_TICKS: u32 = 2;

/// The phase and the bookkeeping of handshakes and staleness.
#[derive(Debug, Clone)]
pub struct LinkWatch {
    /// The phase.
    pub phase: LinkPhase,
    /// When `Hello` was last sent.
    pub last_hello_s: Option<f64>,
    /// The MCU's version after a mismatch.
    pub robot_version: Option<u16>,
    /// Completed handshakes.
    pub handshakes: u64,
    /// Times the link went stale and came back in the same session (the
    /// robot kept running; its bytes were late).
    pub late_deliveries: u64,
    /// When the last sample before the link went stale arrived, s.
    pub stale_since_s: Option<f64>,
    last_tick_s: Option<f64>,
    stale_ticks: u32,
}

impl Default for LinkWatch {
    fn default() -> Self {
        Self {
            phase: LinkPhase::Disconnected,
            last_hello_s: None,
            robot_version: None,
            handshakes: 0,
            late_deliveries: 0,
            stale_since_s: None,
            last_tick_s: None,
            stale_ticks: 0,
        }
    }
}

impl LinkWatch {
    /// Whether a `Hello` is due at `now_s` in the current phase.
    pub fn hello_due(&self, now_s: f64) -> bool {
        let every = match self.phase {
            LinkPhase::Handshaking => HELLO_RETRY_S,
            LinkPhase::Mismatch => MISMATCH_RETRY_S,
            _ => return false,
        };
        self.last_hello_s.is_none_or(|h| now_s - h >= every)
    }

    /// Records a tick at `now_s` and says whether it came on time (within
    /// [`LATE_TICK_MS`] of `period_s` after the previous one).
    ///
    /// Staleness is judged only on on-time ticks: a late tick means the
    /// host was stalled (a busy VM host pauses CPUs for tens of ms), and a
    /// real robot's samples are then waiting in the port's buffer; the next
    /// on-time tick sees them. A dead link stays dead and is detected
    /// within the limit plus [`STALE_TICKS`] ticks.
    pub fn tick(&mut self, now_s: f64, period_s: f64) -> bool {
        let on_time = self.last_tick_s.is_none_or(|t| ((now_s - t) - period_s).abs() * 1e3 < LATE_TICK_MS);
        self.last_tick_s = Some(now_s);
        on_time
    }

    /// Whether the link has just gone stale: the sample `age_s` exceeds
    /// `limit_s` on [`STALE_TICKS`] on-time ticks in a row.
    pub fn judge_stale(&mut self, age_s: f64, limit_s: f64, on_time: bool) -> bool {
        if age_s <= limit_s {
            self.stale_ticks = 0;
        } else if on_time {
            self.stale_ticks += 1;
        }
        if self.stale_ticks >= STALE_TICKS {
            self.stale_ticks = 0;
            return true;
        }
        false
    }

    /// Moves to `phase`, resetting what belongs to the previous one.
    pub fn enter(&mut self, phase: LinkPhase) {
        if phase != LinkPhase::Ready {
            self.stale_ticks = 0;
        }
        if phase != LinkPhase::Mismatch {
            self.robot_version = None;
        }
        self.phase = phase;
    }
}
