//! A model of the robot that the supervisor steps beside the real one —
//! the shadow twin. The supervisor only needs what it predicts; the model
//! itself (the twin fitted from the active calibration) lives in `sim`, a
//! floor above, and is handed in by the daemon, the harness or the replay.
//!
//! **The model error.** Every [`HORIZON_S`] the model is placed at the
//! measured pose (its motors keep their state); from there it is driven by
//! the duties the robot gets, and the model error is how far its pose is
//! from the measured one, growing over the window. Open loop over a whole
//! run a model drifts however good it is (a heading error of a tenth of a
//! degree is 2 mm per metre); over a few seconds its error is what the
//! robot does that the model does not: a weaker motor, a low battery, a
//! slipping floor. A run's figure is the median of its windows' end
//! errors: a robot that no longer matches its model raises every window,
//! while a model fitted from steps from rest misses the odd window where a
//! wheel sticks near its dead zone.

use crate::geometry::Pose;

/// How long the model runs open loop before it is placed at the measured
/// pose again, s.
pub const HORIZON_S: f64 = 5.0;

/// The median of a run's window-end errors above this, mm (once it has
/// [`WARN_WINDOWS`] windows), is a warning in the run's record: above the
/// medians of robots that match their single-wheel calibration (at most
/// 3.0 mm measured) and below those of one motor 20 % weaker than the
/// calibration saw (5.9 mm and more; README, *Your robot*).
pub const WARN_MM: f64 = 5.5;

/// Windows a run needs before its median is judged.
pub const WARN_WINDOWS: usize = 8;

/// Something that predicts the robot's motion from its duties.
pub trait RobotModel: Send + std::fmt::Debug {
    /// Places the model at `pose`; its motors keep their state.
    fn set_pose(&mut self, pose: Pose);
    /// Advances `dt_s` with these channel duties applied (as sent to the
    /// MCU); returns the predicted pose.
    fn step(&mut self, channel_duty: [i16; 4], dt_s: f64) -> Pose;
    /// What the model is, as JSON that builds it again (a run's recording
    /// keeps it, so that `mwr replay` recomputes the model error); `None`:
    /// it cannot be written down.
    fn to_json(&self) -> Option<String> {
        None
    }
    /// Whether the model knows each motor (fitted from single-wheel steps):
    /// only then is its error judged against [`WARN_MM`]. A model from the
    /// pairs' steps alone misses each motor's own dead zone, and its error
    /// on a robot that matches it is about that of a weak motor.
    fn knows_each_wheel(&self) -> bool {
        false
    }
}
