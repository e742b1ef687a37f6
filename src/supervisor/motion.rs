//! Does the robot move the way it is told? The commanded wheel velocities,
//! through the described kinematics, against the motion the mice measured.
//!
//! A motor wired backwards, two channels swapped, or a mouse mounted turned
//! or mirrored (and not described so) makes the robot move — or seem to
//! move — in another direction than commanded. The controller then chases
//! its own error and the robot drives off. This check compares windows of
//! commanded and measured body motion, the command taken a little earlier
//! (the drivetrain's dead time and lag), and calls it a mismatch when the
//! two point apart for several ticks in a row.

use std::collections::VecDeque;

use crate::geometry::Vec2;
use crate::robot::{SQRT_2, WheelGeometry};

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

/// Motion over one tick, robot frame.
#[derive(Debug, Clone, Copy, Default)]
struct Step {
    d: Vec2,
    dphi: f64,
}

/// The check's state over a run.
#[derive(Debug, Clone, Default)]
pub struct MotionCheck {
    commanded: VecDeque<Step>,
    measured: VecDeque<Step>,
    strikes: u32,
}

/// What was wrong, in words.
#[derive(Debug, Clone, PartialEq)]
pub struct Mismatch(pub String);

impl MotionCheck {
    /// Records one tick: the commanded 45° wheel velocities (mm/s) for `dt_s`,
    /// and the measured robot-frame displacement and turn. Returns a
    /// mismatch once it is sustained.
    pub fn tick(
        &mut self,
        geometry: &WheelGeometry,
        wheel_v_mm_s: [f64; 4],
        dt_s: f64,
        measured: Vec2,
        measured_dphi: f64,
    ) -> Option<Mismatch> {
        let t = geometry.forward(wheel_v_mm_s.map(|v| v * SQRT_2));
        self.commanded.push_back(Step { d: t.v_mm_s.scale(dt_s), dphi: t.omega_rad_s * dt_s });
        self.measured.push_back(Step { d: measured, dphi: measured_dphi });
        if self.commanded.len() > WINDOW + LAG {
            self.commanded.pop_front();
        }
        if self.measured.len() > WINDOW {
            self.measured.pop_front();
        }
        if self.commanded.len() < WINDOW + LAG {
            return None;
        }
        let sum = |it: &mut dyn Iterator<Item = &Step>| {
            it.fold(Step::default(), |a, s| Step { d: a.d + s.d, dphi: a.dphi + s.dphi })
        };
        let c = sum(&mut self.commanded.iter().take(WINDOW));
        let m = sum(&mut self.measured.iter());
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
        let (cr, mr) = (c.dphi.to_degrees(), m.dphi.to_degrees());
        if why.is_none() && cr.abs() > MIN_ROTATION_DEG && mr.abs() > 1.0 && cr * mr < 0.0 {
            why = Some(format!("it turned {mr:+.1}° when told to turn {cr:+.1}°"));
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
        for _ in 0..100 {
            let (d, phi) = seen(t.v_mm_s.scale(0.015), t.omega_rad_s * 0.015);
            if let Some(m) = check.tick(&g, wheels, 0.015, d, phi) {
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
    fn motion_against_the_command_is_a_mismatch() {
        let m = drive(&mut MotionCheck::default(), [10.0, 0.0, 0.0, 10.0], |d, p| (d.scale(-1.0), p));
        assert!(m.is_some_and(|m| m.0.contains("180°")));
        let m = drive(&mut MotionCheck::default(), [10.0, -10.0, 10.0, -10.0], |d, p| (d, -p));
        assert!(m.is_some_and(|m| m.0.contains("turned")));
    }
}
