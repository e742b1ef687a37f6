//! How a run ends — the same rules for every controller.
//!
//! Once the reference has reached the end of the path:
//!
//! - **Arrival deadband.** Within `tolerance_mm` of the end point the motors
//!   are held at zero; they are released only when the robot is pushed (or
//!   drifts) beyond `RELEASE_FACTOR × tolerance_mm`, or when it comes to rest
//!   outside tolerance (it coasted out after the hold began). A P controller near its
//!   target otherwise commands PWMs around the dead zone edge, and the
//!   wheels buzz and hunt, pulsing forward and back across the target.
//! - **Completed, in tolerance**: within tolerance and stopped (speed below
//!   [`STOPPED_MM_S`]) for `settle_s`.
//! - **Stalled**: not in tolerance, but no motion beyond the mice's noise
//!   ([`STALL_MOTION_MM`]) for `stall_s` while the commands stopped growing
//!   — the wheel commands sit inside the dead zones, or the error stopped
//!   shrinking. A P controller has a steady-state error (the paper says
//!   so): within the arrival radius `stall_accept_mm` of the end that is
//!   **completed, stalled** (`final_error_mm` says how far from the end it
//!   stopped). Farther away the robot did not arrive, whatever the
//!   reference did — with the step reference the reference sits at the end
//!   from the first tick, so a stall anywhere on the way would otherwise
//!   pass for an arrival: that is **failed**, at once, not at the timeout.
//! - **Failed, timeout** only for a robot that is still moving or
//!   oscillating when the run's time is up, and the reason says which.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use super::metrics::Settled;
use crate::geometry::Vec2;

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "state", content = "reason", rename_all = "snake_case")]
pub enum Outcome {
    /// Reached the end and came to rest, in tolerance or stalled.
    Completed(Settled),
    /// Stopped by request (API, e-stop) or by a fault.
    Aborted(String),
    /// Did not finish: timeout.
    Failed(String),
}

/// The motors are released from the deadband beyond this many tolerances.
pub const RELEASE_FACTOR: f64 = 2.0;
/// Slower than this is stopped, mm/s (smoothed over 0.1 s).
pub const STOPPED_MM_S: f64 = 1.0;
/// Motion below this is the mice's noise, mm.
pub const STALL_MOTION_MM: f64 = 0.5;
/// With a heading tolerance, turning this far is motion too, degrees (a
/// turn on the spot moves no position).
pub const STALL_TURN_DEG: f64 = 0.3;
/// A command that grows by more than this (relative) is still working on
/// it: the stall timer starts again.
const COMMAND_GROWTH: f64 = 0.05;
/// Window for counting command reversals at a timeout, s.
const REVERSAL_WINDOW_S: f64 = 1.0;

/// Settings, from the run configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EndingConfig {
    /// Arrival tolerance, mm.
    pub tolerance_mm: f64,
    /// In tolerance and stopped this long completes, s.
    pub settle_s: f64,
    /// Not moving this long (commands not growing) is a stall, s.
    pub stall_s: f64,
    /// A stall within this distance of the end completes; farther, it fails, mm.
    pub stall_accept_mm: f64,
    /// Time limit, s.
    pub timeout_s: f64,
    /// When set, arrival also needs the heading within this of the path's
    /// heading at its end, degrees (a go-to: the pose is the point).
    pub heading_tolerance_deg: Option<f64>,
}

/// The ending's state over a run.
#[derive(Debug, Clone)]
pub struct Ending {
    cfg: EndingConfig,
    holding: bool,
    settled_s: f64,
    speed_ema_mm_s: f64,
    last_pos: Option<Vec2>,
    /// Where and when the robot last moved, and the command then.
    anchor: Option<(Vec2, f64, f64, f64)>,
    /// `(t, wheel commands)` over the reversal window.
    recent: VecDeque<(f64, [f64; 4])>,
    /// This tick's heading error, degrees (see [`Self::set_heading_error`]).
    heading_error_deg: f64,
}

impl Ending {
    /// A run that has not yet reached the end.
    pub fn new(cfg: EndingConfig) -> Self {
        Self {
            cfg,
            holding: false,
            settled_s: 0.0,
            speed_ema_mm_s: 0.0,
            last_pos: None,
            anchor: None,
            recent: VecDeque::new(),
            heading_error_deg: 0.0,
        }
    }

    /// This tick's heading error from the path's heading, degrees: with a
    /// heading tolerance, the arrival waits for it too. Call before
    /// [`Self::hold`].
    pub fn set_heading_error(&mut self, deg: f64) {
        self.heading_error_deg = deg;
    }

    /// Whether the heading is within its tolerance (always, without one).
    fn heading_arrived(&self) -> bool {
        self.cfg.heading_tolerance_deg.is_none_or(|tol| self.heading_error_deg.abs() <= tol)
    }

    /// Whether the motors are held at zero now (the arrival deadband).
    /// Call before the controller, with the pose this tick.
    pub fn hold(&mut self, pos: Vec2, end: Vec2, ref_at_end: bool) -> bool {
        let d = (pos - end).norm();
        let tol = self.cfg.tolerance_mm;
        // Coasting can carry the robot out of tolerance after the hold
        // began: once it has stopped there, let the controller bring it back.
        let rests_outside = d > tol && self.speed_ema_mm_s < STOPPED_MM_S;
        if !ref_at_end || d > RELEASE_FACTOR * tol || rests_outside || !self.heading_arrived() {
            self.holding = false;
        } else if d <= self.cfg.tolerance_mm {
            self.holding = true;
        }
        self.holding
    }

    /// After the controller: the tick's pose and commands. Returns the
    /// outcome once there is one.
    pub fn update(
        &mut self,
        t_s: f64,
        dt_s: f64,
        pos: Vec2,
        end: Vec2,
        ref_at_end: bool,
        wheel_v_mm_s: [f64; 4],
    ) -> Option<Outcome> {
        if let Some(last) = self.last_pos
            && dt_s > 0.0
        {
            let v = (pos - last).norm() / dt_s;
            self.speed_ema_mm_s += (v - self.speed_ema_mm_s) * (dt_s / 0.1).min(1.0);
        }
        self.last_pos = Some(pos);
        self.recent.push_back((t_s, wheel_v_mm_s));
        while self.recent.front().is_some_and(|(t, _)| t_s - t > REVERSAL_WINDOW_S) {
            self.recent.pop_front();
        }
        let command = wheel_v_mm_s.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let d_end = (pos - end).norm();
        if !ref_at_end {
            self.anchor = None;
            self.settled_s = 0.0;
        } else {
            if d_end <= self.cfg.tolerance_mm && self.speed_ema_mm_s < STOPPED_MM_S && self.heading_arrived()
            {
                self.settled_s += dt_s;
            } else {
                self.settled_s = 0.0;
            }
            if self.settled_s >= self.cfg.settle_s {
                return Some(Outcome::Completed(Settled::InTolerance));
            }
            let h = self.heading_error_deg;
            let (p0, t0, c0, h0) = *self.anchor.get_or_insert((pos, t_s, command, h));
            let turned = self.cfg.heading_tolerance_deg.is_some() && (h - h0).abs() > STALL_TURN_DEG;
            if (pos - p0).norm() > STALL_MOTION_MM || turned || command > c0 * (1.0 + COMMAND_GROWTH) + 0.05 {
                self.anchor = Some((pos, t_s, command, h));
            } else if t_s - t0 >= self.cfg.stall_s {
                if d_end <= self.cfg.stall_accept_mm {
                    return Some(Outcome::Completed(Settled::Stalled));
                }
                return Some(Outcome::Failed(format!(
                    "stalled outside the arrival radius of {:.1} mm: the wheel commands sit in the dead \
                     zones or a wheel does not drive — calibrate (mwr calibrate), or check the wiring \
                     (mwr doctor)",
                    self.cfg.stall_accept_mm
                )));
            }
        }
        if t_s > self.cfg.timeout_s {
            let why = if self.reversals() > 2 {
                format!("oscillating: {} wheel command reversals in the last second", self.reversals())
            } else if self.speed_ema_mm_s >= STOPPED_MM_S {
                format!("still moving at {:.1} mm/s", self.speed_ema_mm_s)
            } else {
                "not settled".to_string()
            };
            return Some(Outcome::Failed(format!("timeout after {t_s:.1} s: {why}")));
        }
        None
    }

    /// Sign changes of the wheel commands over the last second (zeros in
    /// between do not count as a sign), summed over the wheels.
    pub fn reversals(&self) -> usize {
        (0..4)
            .map(|j| {
                let mut last = 0.0f64;
                let mut n = 0;
                for (_, w) in &self.recent {
                    let v = w[j];
                    if v != 0.0 {
                        if last != 0.0 && v.signum() != last.signum() {
                            n += 1;
                        }
                        last = v;
                    }
                }
                n
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ending() -> Ending {
        Ending::new(EndingConfig {
            tolerance_mm: 3.0,
            settle_s: 0.3,
            stall_s: 2.0,
            stall_accept_mm: 5.0,
            timeout_s: 30.0,
            heading_tolerance_deg: None,
        })
    }

    #[test]
    fn the_deadband_holds_inside_tolerance_and_releases_beyond_twice_it() {
        let mut e = ending();
        let end = Vec2::ZERO;
        assert!(!e.hold(Vec2::new(2.0, 0.0), end, false), "not before the reference ends");
        assert!(!e.hold(Vec2::new(4.0, 0.0), end, true));
        assert!(e.hold(Vec2::new(2.9, 0.0), end, true));
        e.speed_ema_mm_s = 5.0;
        assert!(e.hold(Vec2::new(5.5, 0.0), end, true), "hysteresis while it coasts");
        assert!(!e.hold(Vec2::new(6.5, 0.0), end, true));
        assert!(e.hold(Vec2::new(2.0, 0.0), end, true));
        e.speed_ema_mm_s = 0.2;
        assert!(!e.hold(Vec2::new(3.5, 0.0), end, true), "came to rest outside tolerance");
    }

    #[test]
    fn stopped_in_tolerance_completes_and_stuck_outside_it_is_stalled() {
        let mut e = ending();
        let mut t = 0.0;
        let mut out = None;
        while out.is_none() && t < 5.0 {
            t += 0.015;
            out = e.update(t, 0.015, Vec2::new(1.0, 0.0), Vec2::ZERO, true, [0.0; 4]);
        }
        assert_eq!(out, Some(Outcome::Completed(Settled::InTolerance)));
        assert!(t < 0.5, "{t}");

        let mut e = ending();
        let (mut t, mut out) = (0.0, None);
        while out.is_none() && t < 10.0 {
            t += 0.015;
            out = e.update(t, 0.015, Vec2::new(4.7, 0.0), Vec2::ZERO, true, [5.0, -6.4, -6.4, 5.0]);
        }
        assert_eq!(out, Some(Outcome::Completed(Settled::Stalled)));
        assert!((2.0..2.1).contains(&t), "{t}");
    }

    #[test]
    fn a_stall_beyond_the_arrival_radius_fails_at_once() {
        let mut e = ending();
        let (mut t, mut out) = (0.0, None);
        while out.is_none() && t < 30.0 {
            t += 0.015;
            out = e.update(t, 0.015, Vec2::new(182.4, 0.0), Vec2::ZERO, true, [5.0, -6.4, -6.4, 5.0]);
        }
        let Some(Outcome::Failed(why)) = out else { panic!("{out:?}") };
        assert!(why.starts_with("stalled outside the arrival radius of 5.0 mm"), "{why}");
        assert!(why.contains("calibrate") && why.contains("doctor"), "{why}");
        assert!((2.0..2.1).contains(&t), "failed after {t} s, not at the stall");
    }

    #[test]
    fn with_a_heading_tolerance_arrival_waits_for_the_heading_and_turning_is_not_a_stall() {
        let mut e = Ending::new(EndingConfig { heading_tolerance_deg: Some(1.0), ..ending().cfg });
        let (mut t, mut out) = (0.0, None);
        // On the spot, the heading closing 1.5 degrees a second: no stall,
        // and no arrival until it is within 1 degree.
        while out.is_none() && t < 20.0 {
            t += 0.015;
            let err = (10.0f64 - 1.5 * t).max(0.0);
            e.set_heading_error(err);
            assert!(!e.hold(Vec2::new(1.0, 0.0), Vec2::ZERO, true) || err <= 1.0, "held at {err} degrees");
            out = e.update(t, 0.015, Vec2::new(1.0, 0.0), Vec2::ZERO, true, [3.0, -3.0, 3.0, -3.0]);
        }
        assert_eq!(out, Some(Outcome::Completed(Settled::InTolerance)));
        assert!(t > 6.0 && t < 6.5, "completed at {t} s, once within 1 degree (6 s) and settled");
    }

    #[test]
    fn a_growing_command_is_not_a_stall() {
        let mut e = ending();
        let (mut t, mut out) = (0.0, None);
        while out.is_none() && t < 8.0 {
            t += 0.015;
            // An integrator working the command up through the dead zone.
            let c = 1.0 + 2.0 * t;
            out = e.update(t, 0.015, Vec2::new(4.0, 0.0), Vec2::ZERO, true, [c, 0.0, 0.0, c]);
        }
        assert_eq!(out, None);
    }

    #[test]
    fn a_timeout_says_whether_the_robot_was_moving_or_oscillating() {
        let mut e = ending();
        let (mut t, mut out, mut x) = (0.0, None, 50.0);
        while out.is_none() {
            t += 0.015;
            x -= 0.05;
            out = e.update(t, 0.015, Vec2::new(x, 0.0), Vec2::ZERO, false, [3.0; 4]);
        }
        let Some(Outcome::Failed(why)) = out else { panic!("{out:?}") };
        assert!(why.contains("still moving at 3.3 mm/s"), "{why}");

        let mut e = ending();
        let (mut t, mut out, mut k) = (0.0, None, 0u32);
        while out.is_none() {
            t += 0.015;
            k += 1;
            let s = if k % 8 < 4 { 2.0 } else { -2.0 };
            let wiggle = 0.1 * s;
            out = e.update(t, 0.015, Vec2::new(10.0 + wiggle, 0.0), Vec2::ZERO, false, [s, 0.0, 0.0, s]);
        }
        let Some(Outcome::Failed(why)) = out else { panic!("{out:?}") };
        assert!(why.contains("oscillating"), "{why}");
    }
}
