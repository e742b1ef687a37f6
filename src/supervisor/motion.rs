//! Does the robot move the way it is told? The commanded wheel velocities,
//! through the described kinematics, against the motion the mice measured.
//!
//! A motor wired backwards, two channels swapped, or a mouse mounted turned
//! or mirrored (and not described so) makes the robot move — or seem to
//! move — in another direction than commanded. The controller then chases
//! its own error and the robot drives off. This check compares windows of
//! commanded and measured body motion, the command taken a little earlier
//! (the drivetrain's dead time and lag), and calls it a mismatch when the
//! two point apart for several ticks in a row — or when, over a longer
//! window, a clear command produced almost no motion at all (two wheels of
//! one pair swapped turn a commanded rotation into none).
//!
//! A wheel whose PWM is within [`MOVE_MARGIN_PWM`] of its calibrated dead
//! zone may not turn at all on a robot whose dead zones are wider than its
//! calibration says; a robot creeping into its arrival radius on such
//! commands has stalled — which the run's own ending judges — not been
//! miswired. What such wheels can do is *less* than commanded, never the
//! opposite: so motion against the commanded direction is judged on every
//! command (a mirrored mouse is caught as fast as ever), and "no response"
//! and a turn the other way — what a few stuck wheels also produce — only
//! on the commands that should move their wheel ([`commands_that_move`]).

use std::collections::VecDeque;

use crate::control::linearizer::Linearizer;
use crate::geometry::Vec2;
use crate::robot::{Actuation, SQRT_2, WheelGeometry};

/// A wheel's command counts for the check only this far above its
/// actuation's calibrated dead zone, PWM: more than a calibration that is
/// off by 30 PWM (measured: a robot whose dead zones were 10–30 PWM wider
/// than calibrated was called miswired 3–9 mm from its end).
pub const MOVE_MARGIN_PWM: i16 = 35;

/// The wheel commands (45° mm/s) of `wheel_v_mm_s` whose PWM is at least
/// `margin_pwm` above their actuation's dead zone; the others as 0.
pub fn commands_that_move(
    lin: &Linearizer,
    wheel_v_mm_s: [f64; 4],
    pwm: [i16; 4],
    margin_pwm: i16,
) -> [f64; 4] {
    std::array::from_fn(|i| {
        let dead_zone = lin.curve(Actuation::of_wheel(i, wheel_v_mm_s[i])).dead_zone_pwm as i16;
        if pwm[i].abs() >= dead_zone + margin_pwm { wheel_v_mm_s[i] } else { 0.0 }
    })
}

/// Ticks in a window (0.6 s at 15 ms).
const WINDOW: usize = 40;
/// How many ticks the command leads the motion (dead time + lag ≈ 120 ms).
const LAG: usize = 8;
/// Ticks in a row that must mismatch.
const STRIKES: u32 = 3;
/// Commanded translation over a window below this is too little to judge, mm.
const MIN_TRANSLATION_MM: f64 = 4.0;
/// Commanded rotation over a window below this is too little to judge, degrees.
const MIN_ROTATION_DEG: f64 = 2.0;
/// Ticks in the long window that judges "no response" (2 s).
const LONG_WINDOW: usize = 133;
/// Over the long window, a command of at least this much translation (mm)
/// or rotation (degrees) that produced less than [`NO_RESPONSE`] of it is a
/// mismatch. Well above what a P controller commands inside the dead zones
/// near its target.
const LONG_MIN_TRANSLATION_MM: f64 = 20.0;
const LONG_MIN_ROTATION_DEG: f64 = 10.0;
/// See [`LONG_MIN_TRANSLATION_MM`].
const NO_RESPONSE: f64 = 0.15;

/// Motion over one tick, robot frame.
#[derive(Debug, Clone, Copy, Default)]
struct Step {
    d: Vec2,
    dphi: f64,
}

/// The check's state over a run.
#[derive(Debug, Clone, Default)]
pub struct MotionCheck {
    /// Every command.
    commanded: VecDeque<Step>,
    /// Only the wheel commands that should turn their wheel.
    moving: VecDeque<Step>,
    measured: VecDeque<Step>,
    strikes: u32,
}

/// What was wrong, in words.
#[derive(Debug, Clone, PartialEq)]
pub struct Mismatch(pub String);

impl MotionCheck {
    /// Records one tick: the commanded 45° wheel velocities (mm/s) for
    /// `dt_s` — all of them, and those that should move their wheel
    /// ([`commands_that_move`]) — and the measured robot-frame displacement
    /// and turn. Returns a mismatch once it is sustained.
    pub fn tick(
        &mut self,
        geometry: &WheelGeometry,
        wheel_v_mm_s: [f64; 4],
        moving_v_mm_s: [f64; 4],
        dt_s: f64,
        measured: Vec2,
        measured_dphi: f64,
    ) -> Option<Mismatch> {
        let step = |v: [f64; 4]| {
            let t = geometry.forward(v.map(|v| v * SQRT_2));
            Step { d: t.v_mm_s.scale(dt_s), dphi: t.omega_rad_s * dt_s }
        };
        self.commanded.push_back(step(wheel_v_mm_s));
        self.moving.push_back(step(moving_v_mm_s));
        self.measured.push_back(Step { d: measured, dphi: measured_dphi });
        if self.commanded.len() > LONG_WINDOW + LAG {
            self.commanded.pop_front();
            self.moving.pop_front();
        }
        if self.measured.len() > LONG_WINDOW {
            self.measured.pop_front();
        }
        if self.commanded.len() < WINDOW + LAG {
            return None;
        }
        let sum = |it: &mut dyn Iterator<Item = &Step>| {
            it.fold(Step::default(), |a, s| Step { d: a.d + s.d, dphi: a.dphi + s.dphi })
        };
        // The command `LAG` ticks before each measured tick.
        let n = self.measured.len();
        let cmd_end = self.commanded.len() - LAG;
        let c = sum(&mut self.commanded.range(cmd_end - WINDOW..cmd_end));
        let moving = sum(&mut self.moving.range(cmd_end - WINDOW..cmd_end));
        let m = sum(&mut self.measured.range(n - WINDOW..));
        let mut why = None;
        if c.d.norm() > MIN_TRANSLATION_MM && m.d.norm() > 0.3 * c.d.norm() {
            let cos = c.d.dot(m.d) / (c.d.norm() * m.d.norm());
            if cos < -0.2 {
                why = Some(format!(
                    "it moved {:.0}° away from the commanded direction",
                    cos.clamp(-1.0, 1.0).acos().to_degrees()
                ));
            }
        }
        let (cr, mr) = (moving.dphi.to_degrees(), m.dphi.to_degrees());
        if why.is_none() && cr.abs() > MIN_ROTATION_DEG && mr.abs() > 1.0 && cr * mr < 0.0 {
            why = Some(format!("it turned {mr:+.1}° when told to turn {cr:+.1}°"));
        }
        if why.is_none() && n == LONG_WINDOW {
            let c = sum(&mut self.moving.range(..cmd_end));
            let m = sum(&mut self.measured.iter());
            let (cr, mr) = (c.dphi.to_degrees(), m.dphi.to_degrees());
            let (ct, mt) = (c.d.norm(), m.d.norm());
            let still =
                |commanded: f64, min: f64, moved: f64| commanded > min && moved < NO_RESPONSE * commanded;
            if still(ct, LONG_MIN_TRANSLATION_MM, mt) && still(cr.abs(), LONG_MIN_ROTATION_DEG, mr.abs()) {
                why = Some(format!(
                    "in 2 s it moved {mt:.0} mm and turned {mr:+.0}° when told {ct:.0} mm, {cr:+.0}°"
                ));
            } else if ct <= LONG_MIN_TRANSLATION_MM && still(cr.abs(), LONG_MIN_ROTATION_DEG, mr.abs()) {
                why = Some(format!("in 2 s it turned {mr:+.1}° when told to turn {cr:+.0}°"));
            } else if cr.abs() <= LONG_MIN_ROTATION_DEG && still(ct, LONG_MIN_TRANSLATION_MM, mt) {
                why = Some(format!("in 2 s it moved {mt:.1} mm when told to move {ct:.0} mm"));
            }
        }
        match why {
            Some(w) => {
                self.strikes += 1;
                (self.strikes >= STRIKES).then_some(Mismatch(w))
            }
            None => {
                self.strikes = 0;
                None
            }
        }
    }
}

/// A run whose robot stays put this long before its reference reaches
/// the end is stuck, s.
pub const STALL_S: f64 = 10.0;
/// Motion below this (mm, and degrees) is staying put.
const STALL_MM: f64 = 2.0;
const STALL_DEG: f64 = 2.0;

/// Watches for a robot that stays put while its reference moves on: its
/// commands stay inside the dead zones, or cancel out (two wheels of one
/// pair swapped turn a commanded rotation into none).
#[derive(Debug, Clone, Default)]
pub struct StallWatch {
    anchor: Option<(f64, crate::geometry::Pose)>,
}

impl StallWatch {
    /// At robot time `t_s` with the estimated `pose`; returns for how long
    /// it has stayed put once that is [`STALL_S`] or more.
    pub fn tick(&mut self, t_s: f64, pose: crate::geometry::Pose) -> Option<f64> {
        let (t0, p0) = *self.anchor.get_or_insert((t_s, pose));
        let moved = (pose.pos - p0.pos).norm() > STALL_MM
            || (pose.heading_rad - p0.heading_rad).abs().to_degrees() > STALL_DEG;
        if moved {
            self.anchor = Some((t_s, pose));
            None
        } else {
            (t_s - t0 >= STALL_S).then_some(t_s - t0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drive(
        check: &mut MotionCheck,
        wheels: [f64; 4],
        seen: impl Fn(Vec2, f64) -> (Vec2, f64),
    ) -> Option<Mismatch> {
        let g = WheelGeometry::default();
        let t = g.forward(wheels.map(|v| v * SQRT_2));
        for _ in 0..300 {
            let (d, phi) = seen(t.v_mm_s.scale(0.015), t.omega_rad_s * 0.015);
            if let Some(m) = check.tick(&g, wheels, wheels, 0.015, d, phi) {
                return Some(m);
            }
        }
        None
    }

    #[test]
    fn motion_as_commanded_passes() {
        assert_eq!(drive(&mut MotionCheck::default(), [10.0, 10.0, 10.0, 10.0], |d, p| (d, p)), None);
        assert_eq!(drive(&mut MotionCheck::default(), [10.0, -10.0, 10.0, -10.0], |d, p| (d, p)), None);
        // Slower than commanded (a dead zone, a stall) is not a wiring fault.
        assert_eq!(
            drive(&mut MotionCheck::default(), [10.0, 0.0, 0.0, 10.0], |d, p| (d.scale(0.1), p)),
            None
        );
    }

    #[test]
    fn a_clear_command_with_no_response_is_a_mismatch() {
        // Turning at 0.3 rad/s in place, nothing happens.
        let m = drive(&mut MotionCheck::default(), [58.5, -58.5, 58.5, -58.5], |d, p| (d, p * 0.0));
        assert!(m.is_some_and(|m| m.0.contains("turned +0.0°")), "a stalled rotation");
        // A command inside the dead zones near a target is not one.
        let m = drive(&mut MotionCheck::default(), [2.0, 2.0, 2.0, 2.0], |d, p| (d.scale(0.0), p));
        assert_eq!(m, None);
    }

    #[test]
    fn staying_put_for_ten_seconds_is_a_stall() {
        use crate::geometry::Pose;
        let mut w = StallWatch::default();
        let mut t = 0.0;
        let mut pose = Pose::ORIGIN;
        // Creeping (1 mm/s) is motion.
        while t < 30.0 {
            pose.pos.y += 0.015;
            assert_eq!(w.tick(t, pose), None);
            t += 0.015;
        }
        let stuck = (0..700).map(|i| w.tick(t + i as f64 * 0.015, pose)).find_map(|s| s);
        assert!(stuck.is_some_and(|s| (STALL_S..STALL_S + 0.1).contains(&s)), "{stuck:?}");
    }

    #[test]
    fn motion_against_the_command_is_a_mismatch() {
        let m = drive(&mut MotionCheck::default(), [10.0, 0.0, 0.0, 10.0], |d, p| (d.scale(-1.0), p));
        assert!(m.is_some_and(|m| m.0.contains("180°")));
        let m = drive(&mut MotionCheck::default(), [10.0, -10.0, 10.0, -10.0], |d, p| (d, -p));
        assert!(m.is_some_and(|m| m.0.contains("turned")));
    }
}
