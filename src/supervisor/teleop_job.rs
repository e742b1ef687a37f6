//! A teleop session's state: what a session holds between ticks (the
//! supervisor's [`super::teleop`] drives it).

use super::motion::MotionCheck;
use crate::control::teleop::Teleop;
use crate::geometry::Pose;
use crate::robot::Twist;
use crate::status::BodyVelocity;

/// The measured velocity is smoothed over this, s.
pub(super) const MEASURED_TAU_S: f64 = 0.1;

/// A teleop session's state.
pub(super) struct TeleopJob {
    pub(super) teleop: Teleop,
    pub(super) want: Twist,
    pub(super) lease_s: f64,
    pub(super) lease_until_s: f64,
    pub(super) started_s: f64,
    pub(super) last_s: f64,
    pub(super) motion: MotionCheck,
    pub(super) last_pose: Pose,
    pub(super) measured: Twist,
    pub(super) wheel_v_mm_s: [f64; 4],
    /// The first sample sequence of the session (faults count from it).
    pub(super) first_seq: u32,
}

impl TeleopJob {
    /// Why it ended, when nothing stopped it: its lease ran out.
    pub(super) fn ending(&self) -> String {
        format!("no command for {:.0} ms (the deadman)", self.lease_s * 1e3)
    }

    /// How long it drove, s.
    pub(super) fn seconds(&self) -> f64 {
        self.last_s - self.started_s
    }

    /// The published view of its tick: driven, measured, the lease's end,
    /// and the wheel commands.
    pub(super) fn tick_view(&self) -> (BodyVelocity, BodyVelocity, f64, [f64; 4]) {
        (self.teleop.twist().into(), self.measured.into(), self.lease_until_s, self.wheel_v_mm_s)
    }
}
