//! Heading control with priority (`docs/method.md` §4.4).
//!
//! A P loop on the heading error drives the rotation actuation — wheels 1
//! and 3 against 2 and 4. With *priority*, the robot only rotates while the
//! loop's output is non-zero and resumes position control once the error is
//! "compensated". The paper gives no deadband; without one the robot would
//! never translate, so this one enters at `enter_deg`, and counts the error
//! compensated below `exit_deg` or when the command has fallen below what the
//! slowest motor can turn at (its dead zone): a command that moves nothing is
//! zero.

use serde::{Deserialize, Serialize};

/// Deadband of the heading priority.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeadingDeadband {
    /// Rotation takes over when |error| exceeds this, degrees. Default 1.0.
    pub enter_deg: f64,
    /// The error counts as compensated below this, degrees. Default 0.3.
    pub exit_deg: f64,
}

impl Default for HeadingDeadband {
    fn default() -> Self {
        Self { enter_deg: 1.0, exit_deg: 0.3 }
    }
}

/// Hysteresis state of the priority switch.
#[derive(Debug, Clone, Copy, Default)]
pub struct HeadingPriority {
    /// Deadband thresholds.
    pub deadband: HeadingDeadband,
    active: bool,
}

impl HeadingPriority {
    /// A switch with the given deadband, not rotating.
    pub const fn new(deadband: HeadingDeadband) -> Self {
        Self { deadband, active: false }
    }

    /// Whether rotation has priority now, given the heading error (degrees,
    /// counter-clockwise) and the P output (mm/s) it produces, and the smallest
    /// speed the motors can turn at.
    pub fn update(&mut self, error_deg: f64, command_mm_s: f64, v_min_mm_s: f64) -> bool {
        let e = error_deg.abs();
        if self.active {
            if e < self.deadband.exit_deg || command_mm_s.abs() < v_min_mm_s {
                self.active = false;
            }
        } else if e > self.deadband.enter_deg && command_mm_s.abs() >= v_min_mm_s {
            self.active = true;
        }
        self.active
    }
}

/// Wheel velocities that turn the robot counter-clockwise at `h` (45° mm/s
/// per wheel; negative turns clockwise): wheels 1 and 3 forward, 2 and 4 back.
pub const fn rotation_wheels(h: f64) -> [f64; 4] {
    [h, -h, h, -h]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hysteresis() {
        let mut p = HeadingPriority::new(HeadingDeadband::default());
        assert!(!p.update(0.9, 0.9, 0.5));
        assert!(p.update(1.2, 1.2, 0.5));
        assert!(p.update(0.6, 0.6, 0.5), "stays on inside the band");
        assert!(!p.update(0.2, 0.2, 0.1), "off below exit");
        assert!(p.update(-2.0, -2.0, 0.5));
        assert!(!p.update(-0.8, -0.4, 0.5), "off once the command cannot move the motors");
    }
}
