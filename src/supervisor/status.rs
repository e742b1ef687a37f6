//! What the supervisor publishes: its state for `/api/status`, and one
//! telemetry message per tick for the WebSocket and the dashboards.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::link::LinkPhase;
use crate::calibrate::procedure::Progress;
use crate::control::controller::{ControllerKind, Gains};
use crate::control::metrics::TrackingMetrics;
use crate::doctor::{Diagnosis, Stage};
use crate::geometry::{Pose, Vec2};

/// A pose as the API speaks it: millimetres, degrees counter-clockwise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct PoseJson {
    /// World x, mm.
    pub x_mm: f64,
    /// World y, mm.
    pub y_mm: f64,
    /// Heading, degrees, counter-clockwise positive, 0 = facing +y, in [−180, 180).
    pub heading_deg: f64,
}

impl From<Pose> for PoseJson {
    fn from(p: Pose) -> Self {
        Self { x_mm: p.pos.x, y_mm: p.pos.y, heading_deg: p.heading_deg() }
    }
}

/// A point as the API speaks it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct PointJson {
    /// x, mm.
    pub x_mm: f64,
    /// y, mm.
    pub y_mm: f64,
}

impl From<Vec2> for PointJson {
    fn from(v: Vec2) -> Self {
        Self { x_mm: v.x, y_mm: v.y }
    }
}

/// Wheel commands of one tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct WheelsJson {
    /// Velocity commands, mm/s (45° pair velocities), wheels 1..4.
    pub v_mm_s: [f64; 4],
    /// PWM commanded now, wheels 1..4 (0 after any stop).
    pub pwm: [i16; 4],
}

/// One telemetry message, published every control tick (`GET /api/ws`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct TickTelemetry {
    /// Daemon time, s.
    pub t_s: f64,
    /// The run being driven, if any.
    pub run_id: Option<i64>,
    /// Estimated pose.
    pub pose: PoseJson,
    /// The run's reference point.
    #[serde(rename = "ref")]
    pub reference: Option<PointJson>,
    /// Cross-track error of the estimated pose, mm.
    pub error_mm: Option<f64>,
    /// Wheel commands.
    pub wheels: WheelsJson,
    /// Link phase.
    pub link_state: LinkPhase,
    /// Heading priority active (the robot only rotates).
    pub rotating: bool,
    /// E-stop latched.
    pub estop: bool,
    /// Localization is degraded (samples lost on the link).
    pub degraded: bool,
}

/// Live tuning of the active run: the part of its configuration that can
/// change while it drives (the same names as in its `config`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Tuning {
    /// Controller.
    pub controller: ControllerKind,
    /// Ramp speed, mm/s.
    pub speed_mm_s: f64,
    /// Position P gain, 1/s.
    pub pos_kp: f64,
    /// Heading P gain, mm/s per degree.
    pub head_kp: f64,
}

impl Tuning {
    /// The tuning part of a run's configuration.
    pub fn of(cfg: &crate::control::run::RunConfig) -> Self {
        Tuning {
            controller: cfg.controller,
            speed_mm_s: cfg.speed_mm_s,
            pos_kp: cfg.pos_kp,
            head_kp: cfg.head_kp,
        }
    }

    /// The two gains, as the controllers take them.
    pub fn gains(&self) -> Gains {
        Gains { pos_kp: self.pos_kp, head_kp: self.head_kp }
    }
}

/// The active run as the API sees it.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct LiveRun {
    /// Run id.
    pub id: i64,
    /// Path id.
    pub path_id: i64,
    /// Seconds since it started.
    pub t_s: f64,
    /// Metrics so far (estimated pose).
    pub metrics: TrackingMetrics,
    /// Live configuration.
    pub tuning: Tuning,
}

/// The calibration procedure run from the API, as it stands.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum CalJob {
    /// Stepping.
    Running {
        /// Progress.
        progress: Progress,
    },
    /// The steps are being fitted and stored.
    Fitting,
    /// Stored.
    Done {
        /// Stored calibration id.
        calibration_id: i64,
        /// Its name.
        name: String,
        /// Whether it was made the active calibration.
        active: bool,
    },
    /// No usable result.
    Failed {
        /// Why.
        reason: String,
    },
}

/// The bring-up run from the API or `mwr doctor`, as it stands.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum DoctorJob {
    /// Testing.
    Running {
        /// Where it is.
        stage: Stage,
    },
    /// Finished: what was found, and the description proposed.
    Done {
        /// The result.
        diagnosis: Box<Diagnosis>,
    },
    /// Stopped before it finished.
    Failed {
        /// Why.
        reason: String,
    },
}

/// The supervisor's state, published after every event and tick.
#[derive(Debug, Clone, Serialize)]
pub struct SupervisorStatus {
    /// Link phase.
    pub link: LinkPhase,
    /// The MCU's protocol version when it differs from ours.
    pub robot_protocol: Option<u16>,
    /// The MCU's firmware version.
    pub firmware: Option<[u8; 3]>,
    /// Handshakes completed.
    pub handshakes: u64,
    /// Times the link went stale and came back in the same session.
    pub late_deliveries: u64,
    /// Frames decoded.
    pub frames_ok: u64,
    /// Frames rejected.
    pub frames_bad: u64,
    /// Samples received.
    pub samples: u64,
    /// Samples missing from the sequence.
    pub samples_lost: u64,
    /// Battery voltage in the last sample, mV.
    pub battery_mv: Option<u16>,
    /// Estimated pose.
    pub pose: Pose,
    /// Mouse residual over the fault window, mm.
    pub mouse_residual_mm: f64,
    /// The mice disagree.
    pub mice_disagree: bool,
    /// Per mouse: not reporting.
    pub mouse_timeout: [bool; 2],
    /// The active run.
    pub run: Option<LiveRun>,
    /// Name of the active linearizer.
    pub calibration_name: String,
    /// Velocity limit of the active linearizer, mm/s.
    pub v_max_mm_s: f64,
    /// The calibration procedure, if one ran.
    pub calibration_job: Option<CalJob>,
    /// E-stop latched.
    pub estop: bool,
    /// PWM commanded now.
    pub pwm: [i16; 4],
    /// Every fault that keeps jobs from starting, in words.
    pub faults: Vec<String>,
    /// Localization is degraded: too many samples lost in the last second.
    pub degraded: bool,
    /// Fraction of the last second's samples that were lost.
    pub loss_fraction: f64,
    /// The robot description in use.
    pub robot: crate::robot::RobotDescription,
    /// The bring-up, if one ran.
    pub doctor: Option<DoctorJob>,
    /// Each mouse's raw counts since the link came up, sensor axes
    /// (`[[x1, y1], [x2, y2]]`).
    pub mouse_counts: [[i64; 2]; 2],
    /// The mice's resolution as the MCU reports it, µm per count.
    pub um_per_count: f64,
    /// The last run that ended since the daemon started.
    pub last_run: Option<EndedRun>,
    /// The active run's path (for the dashboards' scene).
    #[serde(skip)]
    pub run_path: Option<std::sync::Arc<crate::control::path::Path>>,
}

/// How the last run ended: the dashboards' run-state channel reads it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EndedRun {
    /// Run id.
    pub id: i64,
    /// Its final state.
    pub state: crate::control::run::RunState,
    /// Why, unless completed in tolerance.
    pub reason: Option<String>,
}
