//! A go-to's last turn: on the spot at the end of the path, a rotation
//! that grows until the heading is within the run's heading tolerance.
//!
//! The controllers' heading loops are proportional: a degree or two off,
//! their command falls inside the dead zones — the calibrated ones, which
//! the linearizer steps over, and the true ones, which may be wider (a
//! worn wheel, a low battery, a twin unlike its calibration). A run that
//! only follows a path does not care; a go-to promises a heading, so once
//! the robot is in position its turn is at least the slowest motor's
//! speed and grows while the heading stays out of tolerance, the way an
//! integrator works a command through friction. The growth starts again
//! when the error changes sign, so an overshoot is not chased harder.

use crate::control::heading::rotation_wheels;

/// How fast the turn's command grows while the heading stays out of
/// tolerance, mm/s per s (45° wheel speed).
pub const GROWTH_MM_S2: f64 = 10.0;

/// The last turn's state.
#[derive(Debug, Clone, Copy, Default)]
pub struct FinalTurn {
    boost_mm_s: f64,
    last_sign: f64,
}

/// What the last turn takes for one tick.
#[derive(Debug, Clone, Copy)]
pub struct TurnInput {
    /// The heading error, degrees counter-clockwise.
    pub error_deg: f64,
    /// The run's heading tolerance, degrees.
    pub tolerance_deg: f64,
    /// The heading loop's gain, mm/s per degree.
    pub head_kp: f64,
    /// The slowest speed every motor turns at (the calibrated dead zones), mm/s.
    pub v_min_mm_s: f64,
    /// The linearizer's limit, mm/s.
    pub v_max_mm_s: f64,
    /// The tick, s.
    pub dt_s: f64,
}

impl FinalTurn {
    /// The wheel commands of the turn while the robot is in position
    /// (`in_position`) and its heading out of tolerance; `None` otherwise,
    /// and the growth starts again.
    pub fn update(&mut self, in_position: bool, i: TurnInput) -> Option<[f64; 4]> {
        let sign = i.error_deg.signum();
        if !in_position || i.error_deg.abs() <= i.tolerance_deg || !i.error_deg.is_finite() {
            *self = Self::default();
            return None;
        }
        if sign != self.last_sign {
            self.boost_mm_s = 0.0;
            self.last_sign = sign;
        }
        let p = i.head_kp * i.error_deg.abs();
        let h = p.max(i.v_min_mm_s + self.boost_mm_s).min(i.v_max_mm_s);
        self.boost_mm_s += GROWTH_MM_S2 * i.dt_s;
        Some(rotation_wheels(sign * h))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(error_deg: f64) -> TurnInput {
        TurnInput {
            error_deg,
            tolerance_deg: 0.5,
            head_kp: 2.0,
            v_min_mm_s: 6.0,
            v_max_mm_s: 100.0,
            dt_s: 0.015,
        }
    }

    #[test]
    fn the_turn_grows_while_stuck_and_starts_again_after_an_overshoot() {
        let mut t = FinalTurn::default();
        assert_eq!(t.update(false, input(2.0)), None, "not before the robot is in position");
        assert_eq!(t.update(true, input(0.4)), None, "within tolerance");
        let first = t.update(true, input(2.0)).unwrap();
        assert_eq!(first, rotation_wheels(6.0), "at least the slowest motor's speed, counter-clockwise");
        let mut last = first;
        for _ in 0..200 {
            last = t.update(true, input(2.0)).unwrap();
        }
        assert!((last[0] - (6.0 + 200.0 * 0.015 * GROWTH_MM_S2)).abs() < 1e-9, "grew for 3 s: {last:?}");
        let back = t.update(true, input(-1.0)).unwrap();
        assert_eq!(back, rotation_wheels(-6.0), "an overshoot starts again from the dead zone");
        let big = t.update(true, input(-30.0)).unwrap();
        assert!((big[0] + 60.0).abs() < 1e-9, "a large error turns at the P command: {big:?}");
        assert_eq!(t.update(true, input(f64::NAN)), None);
    }
}
