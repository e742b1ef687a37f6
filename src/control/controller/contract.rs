//! What every controller is handed each tick and hands back, and the
//! trait it implements.

use serde::{Deserialize, Serialize};

use crate::control::linearizer::Linearizer;
use crate::control::path::{Nearest, Path};
use crate::control::reference::RefPoint;
use crate::geometry::{Pose, wrap_deg_180};
use crate::robot::{Actuation, WheelGeometry};

/// The two gains of the paper, tunable live.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    /// Position P gain, 1/s (mm/s of command per mm of error). Paper: 2.0.
    pub pos_kp: f64,
    /// Heading P gain, mm/s of wheel command per degree of error. Paper: 1.0.
    pub head_kp: f64,
}

impl Default for Gains {
    fn default() -> Self {
        Self { pos_kp: 2.0, head_kp: 1.0 }
    }
}

/// Everything a controller may look at in one tick.
#[derive(Debug, Clone, Copy)]
pub struct ControlInput<'a> {
    /// Time since the previous tick, s.
    pub dt_s: f64,
    /// Estimated pose.
    pub pose: Pose,
    /// The reference now.
    pub target: RefPoint,
    /// The path being tracked.
    pub path: &'a Path,
    /// The robot's projection onto the path (local search, so it follows
    /// progress through self-crossings).
    pub progress: Nearest,
    /// The run's linearizer (its limit and dead zones).
    pub linearizer: &'a Linearizer,
    /// Gains.
    pub gains: Gains,
}

impl ControlInput<'_> {
    /// The path's heading changes along it (not `hold`): controllers turn
    /// while they translate instead of stopping to turn.
    pub fn steering(&self) -> bool {
        self.path.heading().steers()
    }

    /// Heading error from the reference, degrees, counter-clockwise
    /// positive, in [−180°, 180°).
    pub fn heading_error_deg(&self) -> f64 {
        wrap_deg_180((self.target.heading_rad - self.pose.heading_rad).to_degrees())
    }

    /// The rotation command (45° wheel mm/s, counter-clockwise positive):
    /// P on the heading error plus the feed-forward of the reference's turn
    /// rate, ω·L/√2 with the lever L of the described geometry, within the
    /// wheel limit (`docs/method.md` §4.6).
    pub fn rotation_command(&self, geometry: WheelGeometry) -> f64 {
        let ff = self.target.heading_rate_rad_s * geometry.lever_mm() / crate::robot::SQRT_2;
        let v_max = self.v_max();
        (self.gains.head_kp * self.heading_error_deg() + ff).clamp(-v_max, v_max)
    }

    /// Largest wheel command, mm/s.
    pub fn v_max(&self) -> f64 {
        self.linearizer.v_max_mm_s()
    }

    /// The slowest speed every actuation can turn at (the worst dead zone).
    pub fn v_min_all(&self) -> f64 {
        Actuation::ALL.into_iter().map(|a| self.linearizer.v_min_mm_s(a)).fold(0.0, f64::max)
    }
}

/// A controller's decision for one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ControlOutput {
    /// Wheel velocity commands, 45° mm/s, wheels 1..4.
    pub wheel_v_mm_s: [f64; 4],
    /// Whether the heading loop has priority (the robot only rotates).
    pub rotating: bool,
}

/// A path-tracking controller.
pub trait Controller: Send {
    /// One control tick.
    fn update(&mut self, input: &ControlInput<'_>) -> ControlOutput;

    /// The run holds the motors at zero this tick (the arrival deadband):
    /// forget what was accumulated (integrals) so that a release starts
    /// from a clean slate instead of a kick.
    fn hold(&mut self) {}
}

/// Scales `v` so that no wheel exceeds `v_max`, keeping the ratios (and so
/// the direction of motion).
pub fn scale_to_limit(v: [f64; 4], v_max: f64) -> [f64; 4] {
    let m = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if m > v_max && m > 0.0 { v.map(|x| x * v_max / m) } else { v }
}
