//! Driving by hand, sans-IO: a body-frame velocity command held for a
//! short lease, limited as the robot's motion is, turned into the four
//! wheel commands the linearizer takes.
//!
//! The command is the robot frame's (`x` to the robot's right, `y`
//! forward, turn counter-clockwise positive). Speeding up is limited by
//! the robot's acceleration (`[motion] accel_mm_s2`, and for the turn the
//! same at the wheels' lever); slowing down is not — a released key or a
//! lapsed lease stops at once, which is what an operator expects and what
//! is always safe. The wheels' 45° pair velocities are scaled down
//! together when one would exceed the linearizer's limit, so the robot
//! keeps the commanded direction and turn at a lower speed.
//!
//! The **deadman**: a command holds until its lease ends (default
//! [`LEASE_MS`] ms); without a fresh one the supervisor stops the motors
//! and ends the session.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::bound::{Bound, SettingError};
use crate::control::controller::scale_to_limit;
use crate::geometry::Vec2;
use crate::robot::{SQRT_2, Twist, WheelGeometry};

/// A command's lease when the client names none, ms.
pub const LEASE_MS: f64 = 250.0;
/// A command's lease, ms: long enough for a browser's key repeat, short
/// enough that a lost client stops the robot within a few ticks.
pub const LEASE: Bound = Bound::closed("lease_ms", 50.0, 2000.0);
/// Body speed to the right, mm/s (the linearizer's own limit applies too).
pub const VX: Bound = Bound::closed("vx_mm_s", -1000.0, 1000.0);
/// Body speed forward, mm/s.
pub const VY: Bound = Bound::closed("vy_mm_s", -1000.0, 1000.0);
/// Turn rate, degrees/s.
pub const TURN: Bound = Bound::closed("omega_deg_s", -360.0, 360.0);

/// One teleop command: robot-frame velocity and turn rate.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TeleopCommand {
    /// To the robot's right, mm/s.
    #[serde(default)]
    #[schema(minimum = -1000.0, maximum = 1000.0)]
    pub vx_mm_s: f64,
    /// Forward, mm/s.
    #[serde(default)]
    #[schema(minimum = -1000.0, maximum = 1000.0)]
    pub vy_mm_s: f64,
    /// Turn rate, degrees/s, counter-clockwise positive.
    #[serde(default)]
    #[schema(minimum = -360.0, maximum = 360.0)]
    pub omega_deg_s: f64,
    /// How long the command holds, ms (default 250).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 50.0, maximum = 2000.0)]
    pub lease_ms: Option<f64>,
}

impl TeleopCommand {
    /// Checks every field against its bound.
    pub fn validate(&self) -> Result<(), SettingError> {
        VX.check(self.vx_mm_s)?;
        VY.check(self.vy_mm_s)?;
        TURN.check(self.omega_deg_s)?;
        if let Some(l) = self.lease_ms {
            LEASE.check(l)?;
        }
        Ok(())
    }

    /// The lease, s.
    pub fn lease_s(&self) -> f64 {
        self.lease_ms.unwrap_or(LEASE_MS) / 1e3
    }

    /// The command as a twist.
    pub fn twist(&self) -> Twist {
        Twist { v_mm_s: Vec2::new(self.vx_mm_s, self.vy_mm_s), omega_rad_s: self.omega_deg_s.to_radians() }
    }

    /// Whether it asks for no motion.
    pub fn is_stop(&self) -> bool {
        self.vx_mm_s == 0.0 && self.vy_mm_s == 0.0 && self.omega_deg_s == 0.0
    }
}

/// What limits a teleop command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeleopLimits {
    /// Speeding up, mm/s² (at the wheels' lever for the turn).
    pub accel_mm_s2: f64,
    /// The linearizer's limit on a 45° pair velocity, mm/s.
    pub v_max_mm_s: f64,
    /// The wheel placement.
    pub geometry: WheelGeometry,
}

/// The command being driven, ramped toward what was asked.
#[derive(Debug, Clone, Default)]
pub struct Teleop {
    now: Twist,
}

impl Teleop {
    /// The twist now, after the last step.
    pub fn twist(&self) -> Twist {
        self.now
    }

    /// One tick of `dt_s` toward `want`: the twist to drive and its four
    /// wheel commands (45° pair velocities, mm/s). `want` is first scaled
    /// down as a whole to what the wheels can do, then each of its parts
    /// ramped toward that.
    pub fn step(&mut self, want: Twist, dt_s: f64, lim: &TeleopLimits) -> (Twist, [f64; 4]) {
        let wheels = |t: Twist| lim.geometry.inverse(t).map(|w| w / SQRT_2);
        let asked = wheels(want);
        let top = asked.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let k = if top > lim.v_max_mm_s { lim.v_max_mm_s / top } else { 1.0 };
        let target = Twist { v_mm_s: want.v_mm_s.scale(k), omega_rad_s: want.omega_rad_s * k };
        let dv = lim.accel_mm_s2 * dt_s;
        let dw = dv / lim.geometry.lever_mm();
        self.now = Twist {
            v_mm_s: Vec2::new(
                toward(self.now.v_mm_s.x, target.v_mm_s.x, dv),
                toward(self.now.v_mm_s.y, target.v_mm_s.y, dv),
            ),
            omega_rad_s: toward(self.now.omega_rad_s, target.omega_rad_s, dw),
        };
        // Parts ramping at their own pace can add up past the limit on the
        // way: the wheels are held to it whatever.
        (self.now, scale_to_limit(wheels(self.now), lim.v_max_mm_s))
    }
}

/// `from` moved toward `to`: at once when it slows down (toward 0 or a
/// smaller value of the same sign), by at most `step` when it speeds up.
fn toward(from: f64, to: f64, step: f64) -> f64 {
    let slowing = to.abs() <= from.abs() && (to == 0.0 || to.signum() == from.signum());
    if slowing {
        return to;
    }
    // A reversal first stops, then speeds up the other way.
    let base = if to.signum() != from.signum() { 0.0 } else { from };
    if to > base { (base + step).min(to) } else { (base - step).max(to) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lim() -> TeleopLimits {
        TeleopLimits { accel_mm_s2: 40.0, v_max_mm_s: 30.0, geometry: WheelGeometry::default() }
    }

    #[test]
    fn speeds_up_within_the_acceleration_and_stops_at_once() {
        let mut t = Teleop::default();
        let want = TeleopCommand { vy_mm_s: 20.0, ..Default::default() }.twist();
        let (tw, w) = t.step(want, 0.015, &lim());
        assert!((tw.v_mm_s.y - 0.6).abs() < 1e-12, "40 mm/s² × 15 ms: {tw:?}");
        assert!(w.iter().all(|v| (*v - 0.6 / SQRT_2).abs() < 1e-12), "all four forward: {w:?}");
        for _ in 0..100 {
            t.step(want, 0.015, &lim());
        }
        assert!((t.twist().v_mm_s.y - 20.0).abs() < 1e-12);
        let (tw, w) = t.step(Twist::default(), 0.015, &lim());
        assert_eq!((tw, w), (Twist::default(), [0.0; 4]), "released: stopped in one tick");
    }

    #[test]
    fn a_reversal_stops_first_and_a_turn_ramps_at_the_lever() {
        let mut t = Teleop::default();
        for _ in 0..200 {
            t.step(Twist { v_mm_s: Vec2::new(0.0, 10.0), omega_rad_s: 0.0 }, 0.015, &lim());
        }
        let (tw, _) = t.step(Twist { v_mm_s: Vec2::new(0.0, -10.0), omega_rad_s: 0.0 }, 0.015, &lim());
        assert!((tw.v_mm_s.y + 0.6).abs() < 1e-12, "from 10 forward to 0.6 back: {tw:?}");
        let mut t = Teleop::default();
        let (tw, _) = t.step(Twist { v_mm_s: Vec2::ZERO, omega_rad_s: 1.0 }, 0.015, &lim());
        assert!((tw.omega_rad_s - 0.6 / lim().geometry.lever_mm()).abs() < 1e-12, "{tw:?}");
    }

    #[test]
    fn the_wheels_limit_the_whole_command_together() {
        let mut t = Teleop::default();
        let want = Twist { v_mm_s: Vec2::new(30.0, 30.0), omega_rad_s: 0.2 };
        for _ in 0..1000 {
            t.step(want, 0.015, &lim());
        }
        let (tw, w) = t.step(want, 0.015, &lim());
        let top = w.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!((top - 30.0).abs() < 1e-9, "the fastest wheel at the limit: {w:?}");
        let k = tw.v_mm_s.x / 30.0;
        assert!(
            k < 1.0 && (tw.v_mm_s.y / 30.0 - k).abs() < 1e-12 && (tw.omega_rad_s / 0.2 - k).abs() < 1e-12
        );
    }

    #[test]
    fn commands_are_checked_against_their_bounds() {
        let ok = TeleopCommand { vx_mm_s: 10.0, vy_mm_s: -5.0, omega_deg_s: 30.0, lease_ms: Some(250.0) };
        assert_eq!(ok.validate(), Ok(()));
        let e = TeleopCommand { lease_ms: Some(10_000.0), ..ok }.validate().unwrap_err();
        assert!(e.to_string().contains("lease_ms"), "{e}");
        let e = TeleopCommand { omega_deg_s: f64::NAN, ..ok }.validate().unwrap_err();
        assert!(e.to_string().contains("omega_deg_s"), "{e}");
        assert!((TeleopCommand::default().lease_s() - 0.25).abs() < 1e-12);
    }
}
