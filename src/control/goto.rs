//! A go-to: the path from where the robot is to a pose, so that driving
//! there is a run like any other (the chosen controller, the ending's
//! arrival radius, and a heading tolerance the run's end waits for).
//!
//! The path is the straight segment from the robot's position to the
//! target, its heading turning from the robot's heading to the target's
//! along the way (a holonomic robot turns while it drives). A target
//! within a few mm of the robot is a turn on the spot, then the step.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::bound::{Bound, SettingError};
use crate::control::path::{Path, PathError};
use crate::control::route::{HeadingSpec, Shape};
use crate::control::run::RunConfig;
use crate::geometry::{Pose, Vec2};

/// A target's world x, mm (100 m either way: beyond any floor).
pub const X_MM: Bound = Bound::closed("x_mm", -100_000.0, 100_000.0);
/// A target's world y, mm.
pub const Y_MM: Bound = Bound::closed("y_mm", -100_000.0, 100_000.0);
/// A target's heading, degrees counter-clockwise.
pub const HEADING_DEG: Bound = Bound::closed("heading_deg", -360.0, 360.0);
/// The heading tolerance a go-to's arrival waits for unless the request
/// names one, degrees: half the 1° a go-to promises, since the mice's
/// heading drifts a few tenths of a degree from the true one on the way.
pub const HEADING_TOLERANCE_DEG: f64 = 0.5;
/// The arrival radius a go-to stops within unless the request names one,
/// mm: half the 3 mm a go-to promises, since the mice's position drifts a
/// little from the true one on the way.
pub const TOLERANCE_MM: f64 = 1.5;
/// Closer than this, the robot turns first and then moves, mm: a heading
/// interpolated over a few mm would ask for tens of degrees per mm.
const ON_THE_SPOT_MM: f64 = 5.0;

/// A go-to's run settings: `base` with a go-to's arrival ([`TOLERANCE_MM`],
/// [`HEADING_TOLERANCE_DEG`]); every go-to (the API's, UMBmark's legs)
/// ends so.
pub fn arrival(base: RunConfig) -> RunConfig {
    RunConfig { heading_tolerance_deg: Some(HEADING_TOLERANCE_DEG), tolerance_mm: TOLERANCE_MM, ..base }
}

/// Where to go.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Target {
    /// World x, mm.
    #[schema(minimum = -100000.0, maximum = 100000.0)]
    pub x_mm: f64,
    /// World y, mm.
    #[schema(minimum = -100000.0, maximum = 100000.0)]
    pub y_mm: f64,
    /// Heading at the target, degrees counter-clockwise (0 = facing world
    /// +y); left out, the robot keeps the heading it has.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = -360.0, maximum = 360.0)]
    pub heading_deg: Option<f64>,
}

impl Target {
    /// Checks every field against its bound.
    pub fn validate(&self) -> Result<(), SettingError> {
        X_MM.check(self.x_mm)?;
        Y_MM.check(self.y_mm)?;
        if let Some(h) = self.heading_deg {
            HEADING_DEG.check(h)?;
        }
        Ok(())
    }

    /// The target as it was given, for a name ("go to (120, -40) at 90°").
    pub fn describe(&self) -> String {
        match self.heading_deg {
            Some(h) => format!("go to ({:.0}, {:.0}) at {h:.0}°", self.x_mm, self.y_mm),
            None => format!("go to ({:.0}, {:.0})", self.x_mm, self.y_mm),
        }
    }

    /// The waypoints and shape of the path from `from` to the target.
    pub fn route(&self, from: Pose) -> (Vec<Vec2>, Shape) {
        let to = Vec2::new(self.x_mm, self.y_mm);
        let now_deg = from.heading_rad.to_degrees();
        let end_deg = self.heading_deg.unwrap_or(now_deg);
        let headings_deg = if (to - from.pos).norm() < ON_THE_SPOT_MM {
            // The target's heading from the start: the robot turns before it
            // sets off.
            vec![None, Some(end_deg)]
        } else {
            vec![Some(now_deg), Some(end_deg)]
        };
        (vec![from.pos, to], Shape { smooth: false, heading: HeadingSpec::Waypoints { headings_deg } })
    }

    /// The path from `from` to the target.
    pub fn path(&self, from: Pose) -> Result<Path, PathError> {
        let (points, shape) = self.route(from);
        shape.build(&points)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64, y: f64, deg: f64) -> Pose {
        Pose { pos: Vec2::new(x, y), heading_rad: deg.to_radians() }
    }

    #[test]
    fn the_path_runs_from_the_robot_to_the_target_turning_on_the_way() {
        let t = Target { x_mm: 100.0, y_mm: 50.0, heading_deg: Some(90.0) };
        let p = t.path(at(0.0, 0.0, 10.0)).unwrap();
        assert!((p.length_mm() - 100.0f64.hypot(50.0)).abs() < 1e-9);
        assert_eq!(p.end(), Vec2::new(100.0, 50.0));
        let h = |s: f64| p.heading_at(s, 0.0).0;
        assert!((h(0.0).to_degrees() - 10.0).abs() < 1e-9, "starts facing as the robot does");
        assert!((h(p.length_mm()).to_degrees() - 90.0).abs() < 1e-9, "ends at the target's heading");
        let mid = h(p.length_mm() / 2.0).to_degrees();
        assert!((mid - 50.0).abs() < 1e-6, "turns along the way: {mid}");
    }

    #[test]
    fn without_a_heading_the_robot_keeps_its_own_and_at_its_place_it_turns_on_the_spot() {
        let p = Target { x_mm: 0.0, y_mm: 200.0, heading_deg: None }.path(at(0.0, 0.0, -30.0)).unwrap();
        assert!((p.heading_at(100.0, 0.0).0.to_degrees() + 30.0).abs() < 1e-9);
        let p = Target { x_mm: 5.0, y_mm: 5.0, heading_deg: Some(45.0) }.path(at(5.0, 5.0, 0.0)).unwrap();
        assert_eq!(p.length_mm(), 0.0);
        assert!((p.heading_at(0.0, 0.0).0.to_degrees() - 45.0).abs() < 1e-9, "the turn's target");
    }

    #[test]
    fn targets_out_of_bounds_are_refused_by_name() {
        for (t, field) in [
            (Target { x_mm: 2e5, y_mm: 0.0, heading_deg: None }, "x_mm"),
            (Target { x_mm: 0.0, y_mm: f64::NAN, heading_deg: None }, "y_mm"),
            (Target { x_mm: 0.0, y_mm: 0.0, heading_deg: Some(400.0) }, "heading_deg"),
        ] {
            let e = t.validate().unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        }
    }
}
