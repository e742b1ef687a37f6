//! The command watchdog: motors stop when the host goes quiet.
//!
//! It re-arms on the next valid command. A watchdog that only ever fires
//! once is a known bug class (a timeout that never re-arms leaves the robot
//! dead, or worse, a stale flag masks a second silence).

/// Tracks the time since the last valid `SetPwm`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Watchdog {
    timeout_us: u32,
    last_feed_us: u32,
    armed: bool,
    tripped: bool,
}

impl Watchdog {
    /// A disarmed watchdog with the given timeout.
    pub const fn new(timeout_ms: u16) -> Self {
        Self { timeout_us: timeout_ms as u32 * 1000, last_feed_us: 0, armed: false, tripped: false }
    }

    /// Changes the timeout; the current arming is kept.
    pub fn set_timeout_ms(&mut self, timeout_ms: u16) {
        self.timeout_us = timeout_ms as u32 * 1000;
    }

    /// The timeout in milliseconds.
    pub const fn timeout_ms(&self) -> u16 {
        (self.timeout_us / 1000) as u16
    }

    /// A valid command arrived: (re)arm and clear any trip.
    pub fn feed(&mut self, now_us: u32) {
        self.last_feed_us = now_us;
        self.armed = true;
        self.tripped = false;
    }

    /// The host stopped the motors on purpose: nothing to watch.
    pub fn disarm(&mut self) {
        self.armed = false;
        self.tripped = false;
    }

    /// Returns `true` exactly once, when the timeout elapses while armed.
    pub fn check(&mut self, now_us: u32) -> bool {
        if self.armed && now_us.wrapping_sub(self.last_feed_us) >= self.timeout_us {
            self.armed = false;
            self.tripped = true;
            return true;
        }
        false
    }

    /// Whether the watchdog stopped the motors and has not been re-armed.
    pub const fn tripped(&self) -> bool {
        self.tripped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trips_once_and_rearms() {
        let mut w = Watchdog::new(100);
        assert!(!w.check(1_000_000), "disarmed watchdog must not trip");
        w.feed(0);
        assert!(!w.check(99_999));
        assert!(w.check(100_000));
        assert!(w.tripped());
        assert!(!w.check(200_000), "trips once");
        w.feed(300_000);
        assert!(!w.tripped());
        assert!(w.check(400_000), "re-armed by the next command");
    }

    #[test]
    fn survives_clock_wrap() {
        let mut w = Watchdog::new(100);
        w.feed(u32::MAX - 50_000);
        assert!(!w.check(u32::MAX));
        assert!(w.check(49_999 + 1));
    }
}
