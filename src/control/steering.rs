//! Where the robot faces along a path: hold, tangent, or targets at
//! waypoints (`docs/method.md` §4.6).
//!
//! A Mecanum robot can face any way while it translates. The paper's runs
//! hold the heading they start with; users of holonomic robots also ask it
//! to face along the path (a camera looking ahead) or to turn to given
//! headings at given waypoints (a gripper facing a shelf). The profile is a
//! function of arc length; the heading reference is its value where the
//! robot is, ψ_ref(t) = ψ(s_robot(t)), and its rate ψ'(s)·ṡ_robot
//! (`control::reference`).

use std::f64::consts::FRAC_PI_2;

use serde::{Deserialize, Serialize};

use crate::geometry::{Vec2, wrap_rad_pi};

/// Half-width of the window the tangent is taken over, mm: a polyline's
/// tangent is piecewise constant, and its heading would step at every vertex.
pub const TANGENT_WINDOW_MM: f64 = 3.0;

/// The heading along a path (a recording keeps it as `heading.json`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case", deny_unknown_fields)]
pub enum HeadingProfile {
    /// The heading the robot has when the run starts (the paper's runs).
    #[default]
    Hold,
    /// Forward (robot +y) along the direction of travel, plus an offset,
    /// radians counter-clockwise.
    Tangent {
        /// Offset from the tangent, radians counter-clockwise.
        offset_rad: f64,
    },
    /// Headings at arc lengths, interpolated linearly along the arc the
    /// short way round; the first holds before it, the last after it.
    Targets {
        /// In order of arc length.
        targets: Vec<HeadingTarget>,
    },
}

/// One heading target.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadingTarget {
    /// Where along the path, mm.
    pub s_mm: f64,
    /// The heading there, radians counter-clockwise, 0 = facing world +y.
    pub heading_rad: f64,
}

/// The heading that faces along `direction`: robot +y onto it.
pub fn facing(direction: Vec2) -> f64 {
    wrap_rad_pi(direction.angle() - FRAC_PI_2)
}

impl HeadingProfile {
    /// Whether the heading changes along the path (controllers then blend
    /// rotation into translation instead of stopping for it).
    pub fn steers(&self) -> bool {
        !matches!(self, HeadingProfile::Hold)
    }

    /// The heading at arc length `s_mm` and its derivative along the arc,
    /// rad/mm. `direction(s)` is the path's smoothed direction of travel
    /// there; `start_rad` the heading the run began with.
    pub fn at(&self, s_mm: f64, direction: impl Fn(f64) -> Vec2, start_rad: f64) -> (f64, f64) {
        match self {
            HeadingProfile::Hold => (start_rad, 0.0),
            HeadingProfile::Tangent { offset_rad } => {
                let h = facing(direction(s_mm)) + offset_rad;
                let w = TANGENT_WINDOW_MM;
                let d = wrap_rad_pi(facing(direction(s_mm + w)) - facing(direction(s_mm - w)));
                (wrap_rad_pi(h), d / (2.0 * w))
            }
            HeadingProfile::Targets { targets } => targets_at(targets, s_mm),
        }
    }
}

fn targets_at(t: &[HeadingTarget], s: f64) -> (f64, f64) {
    let (Some(first), Some(last)) = (t.first(), t.last()) else { return (0.0, 0.0) };
    if s <= first.s_mm {
        return (wrap_rad_pi(first.heading_rad), 0.0);
    }
    if s >= last.s_mm {
        return (wrap_rad_pi(last.heading_rad), 0.0);
    }
    let i = t.partition_point(|p| p.s_mm <= s).saturating_sub(1);
    let (a, b) = (t[i], t[i + 1]);
    let ds = b.s_mm - a.s_mm;
    if ds <= 0.0 {
        return (wrap_rad_pi(b.heading_rad), 0.0);
    }
    let turn = wrap_rad_pi(b.heading_rad - a.heading_rad);
    let k = (s - a.s_mm) / ds;
    (wrap_rad_pi(a.heading_rad + turn * k), turn / ds)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn facing_follows_the_heading_convention() {
        assert!(facing(Vec2::new(0.0, 1.0)).abs() < 1e-12, "+y is heading 0");
        assert!((facing(Vec2::new(-1.0, 0.0)) - FRAC_PI_2).abs() < 1e-12, "−x is 90° ccw");
        assert!((facing(Vec2::new(1.0, 0.0)) + FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn targets_interpolate_the_short_way_round() {
        let d = |_| Vec2::new(0.0, 1.0);
        let t = HeadingProfile::Targets {
            targets: vec![
                HeadingTarget { s_mm: 0.0, heading_rad: 170f64.to_radians() },
                HeadingTarget { s_mm: 100.0, heading_rad: -170f64.to_radians() },
            ],
        };
        let (h, rate) = t.at(50.0, d, 0.0);
        assert!(
            (h.to_degrees().abs() - 180.0).abs() < 1e-9,
            "through 180°, not through 0°: {}",
            h.to_degrees()
        );
        assert!((rate.to_degrees() - 0.2).abs() < 1e-9, "20° over 100 mm");
        assert_eq!(t.at(-5.0, d, 0.0), (170f64.to_radians(), 0.0));
        assert_eq!(t.at(500.0, d, 0.0), (-170f64.to_radians(), 0.0));
    }

    #[test]
    fn tangent_heading_and_its_rate_on_a_circle() {
        // A counter-clockwise circle of radius 100 mm: direction at arc s is
        // (−sin φ, cos φ) with φ = s/100, so heading φ and rate 1/100 rad/mm.
        let dir = |s: f64| Vec2::new(-(s / 100.0).sin(), (s / 100.0).cos());
        let p = HeadingProfile::Tangent { offset_rad: 0.0 };
        let (h, rate) = p.at(50.0, dir, 0.0);
        assert!((h - 0.5).abs() < 1e-9 && (rate - 0.01).abs() < 1e-6, "{h} {rate}");
        let p = HeadingProfile::Tangent { offset_rad: FRAC_PI_2 };
        assert!((p.at(0.0, dir, 0.0).0 - FRAC_PI_2).abs() < 1e-9);
        assert_eq!(HeadingProfile::Hold.at(10.0, dir, 0.3), (0.3, 0.0));
    }
}
