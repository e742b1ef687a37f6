//! The daemon's published state, declared once: `/api/status` serves it,
//! the Foxglove server publishes it as `/mwr/status`, and every run's
//! recording holds it, with the same fields and the same values.
//!
//! The supervisor builds it ([`Supervisor::status`](crate::supervisor::Supervisor::status))
//! from what it owns and the two parts only the loop knows — the port's
//! counters ([`PortStatus`]) and the loop's timing ([`LoopTiming`]).
//!
//! The shape is one the dashboard apps can read: an object of objects,
//! arrays only of numbers, strings or objects, and a field that has no
//! value now left out rather than `null` (Lichtblick drops a channel whose
//! schema has a union of types). Its JSON Schema is derived from these
//! types (`schemars`), its OpenAPI schema too (`utoipa`).

use std::sync::Arc;
use std::time::Instant;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::calibrate::procedure::Progress;
use crate::control::controller::{ControllerKind, Gains};
use crate::control::metrics::MetricsJson;
use crate::control::run::RunState;
use crate::geometry::Pose;
use crate::telemetry::LinkPhase;
use crate::telemetry::Tick;

/// Everything the daemon says about itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, JsonSchema)]
pub struct Status {
    /// The link to the robot.
    pub link: LinkStatus,
    /// The control loop's timing.
    #[serde(rename = "loop")]
    pub control_loop: LoopTiming,
    /// The estimated pose.
    pub pose: PoseJson,
    /// The two mice.
    pub mice: MiceStatus,
    /// The run: the one driving, else how the last one ended.
    pub run: RunStatus,
    /// Driving by hand: the session now, or how the last one ended.
    pub teleop: TeleopStatus,
    /// The linearizer and the calibration procedure.
    pub calibration: CalibrationStatus,
    /// The bring-up (`GET /api/doctor` has its findings).
    pub doctor: DoctorStatus,
    /// The e-stop is latched.
    pub estop: bool,
    /// Every fault that keeps runs and calibrations from starting, in words.
    pub faults: Vec<String>,
}

/// The link to the robot: the protocol's phase and counters, and the port's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, JsonSchema)]
pub struct LinkStatus {
    /// Phase.
    pub state: LinkPhase,
    /// Device path.
    pub port: String,
    /// Handshakes completed since the daemon started.
    pub handshakes: u64,
    /// Sessions re-established after the first (handshakes or port reopens).
    pub reconnects: u64,
    /// Times the link went stale and came back in the same session: the
    /// robot kept running but its bytes arrived late (a busy host).
    pub late_deliveries: u64,
    /// Frames decoded.
    pub frames_ok: u64,
    /// Frames rejected (CRC, COBS, oversize, unknown).
    pub frames_bad: u64,
    /// Bytes read.
    pub bytes_in: u64,
    /// Bytes written.
    pub bytes_out: u64,
    /// Samples received.
    pub samples: u64,
    /// Samples missing from the sequence (their motion is bridged).
    pub samples_lost: u64,
    /// Commands dropped at a busy port.
    pub writes_dropped: u64,
    /// Fraction of the last second's samples lost on the line.
    pub loss_fraction: f64,
    /// Localization is degraded: too many samples lost lately.
    pub degraded: bool,
    /// The last port error.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_error: Option<String>,
    /// Battery voltage in the latest sample, mV.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub battery_mv: Option<u16>,
    /// Firmware version, `major.minor.patch`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub firmware: Option<String>,
    /// The MCU's protocol version, when it differs from ours.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robot_protocol: Option<u16>,
}

/// The port's side of the link, counted by the loop's I/O.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PortStatus {
    /// Device path.
    pub port: String,
    /// Bytes read.
    pub bytes_in: u64,
    /// Bytes written.
    pub bytes_out: u64,
    /// Reopens after the first open.
    pub reopens: u64,
    /// Commands dropped at a busy port.
    pub writes_dropped: u64,
    /// The last port error.
    pub last_error: Option<String>,
}

/// The control loop's timing over its last ticks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, ToSchema, JsonSchema)]
pub struct LoopTiming {
    /// Ticks handled.
    pub ticks: u64,
    /// Ticks that ran late.
    pub overruns: u64,
    /// Periods that had no tick at all (the timer expired while the loop
    /// was late, or the host paused it).
    pub missed_ticks: u64,
    /// Periods in the window the figures below cover.
    pub window: u64,
    /// Periods, ms.
    pub period_ms: Periods,
    /// Jitter, ms.
    pub jitter_ms: Jitter,
    /// Real-time scheduling granted.
    pub realtime: bool,
}

/// Loop periods over the window, ms.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, ToSchema, JsonSchema)]
pub struct Periods {
    /// Nominal.
    pub nominal: f64,
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// Smallest.
    pub min: f64,
}

/// Jitter over the window, ms.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, ToSchema, JsonSchema)]
pub struct Jitter {
    /// 99th percentile of |period − nominal|.
    pub p99: f64,
}

/// A pose as the API speaks it: millimetres, degrees counter-clockwise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema, JsonSchema)]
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

/// The two mice.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema, JsonSchema)]
pub struct MiceStatus {
    /// Along-axis disagreement summed over the fault window, mm.
    pub residual_mm: f64,
    /// The mice disagree: one is lifted or slipping.
    pub disagree: bool,
    /// Their resolution as the MCU reports it, µm per count.
    pub um_per_count: f64,
    /// Mouse 1 (at the centre).
    pub mouse1: MouseStatus,
    /// Mouse 2 (ahead of mouse 1 by the mouse spacing).
    pub mouse2: MouseStatus,
}

/// One mouse.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, ToSchema, JsonSchema)]
pub struct MouseStatus {
    /// Raw counts since the link came up, along the sensor's own x axis.
    pub counts_x: i64,
    /// Raw counts since the link came up, along the sensor's own y axis.
    pub counts_y: i64,
    /// It stopped reporting.
    pub timeout: bool,
}

impl MiceStatus {
    /// Both mice's counts, `[[x1, y1], [x2, y2]]`.
    pub fn counts(&self) -> [[i64; 2]; 2] {
        [[self.mouse1.counts_x, self.mouse1.counts_y], [self.mouse2.counts_x, self.mouse2.counts_y]]
    }

    /// Which mice stopped reporting.
    pub fn timeouts(&self) -> [bool; 2] {
        [self.mouse1.timeout, self.mouse2.timeout]
    }
}

/// Where runs stand: `running` while one drives (with its figures so far),
/// else how the last one since the daemon started ended, else `idle`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RunPhase {
    /// No run since the daemon started.
    Idle,
    /// Being driven.
    Running,
    /// The last run reached the end.
    Completed,
    /// The last run was stopped.
    Aborted,
    /// The last run did not finish.
    Failed,
    /// The last run was cut short by the daemon stopping.
    Interrupted,
}

impl From<RunState> for RunPhase {
    fn from(s: RunState) -> Self {
        match s {
            RunState::Running => RunPhase::Running,
            RunState::Completed => RunPhase::Completed,
            RunState::Aborted => RunPhase::Aborted,
            RunState::Failed => RunPhase::Failed,
            RunState::Interrupted => RunPhase::Interrupted,
        }
    }
}

/// A body velocity in the robot frame (x to the robot's right, y forward).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, ToSchema, JsonSchema)]
pub struct BodyVelocity {
    /// To the robot's right, mm/s.
    pub vx_mm_s: f64,
    /// Forward, mm/s.
    pub vy_mm_s: f64,
    /// Turn rate, degrees/s, counter-clockwise positive.
    pub omega_deg_s: f64,
}

impl From<crate::robot::Twist> for BodyVelocity {
    fn from(t: crate::robot::Twist) -> Self {
        Self { vx_mm_s: t.v_mm_s.x, vy_mm_s: t.v_mm_s.y, omega_deg_s: t.omega_rad_s.to_degrees() }
    }
}

/// Driving by hand.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema, JsonSchema)]
pub struct TeleopStatus {
    /// A teleop session is driving.
    pub active: bool,
    /// The velocity driven now, after the robot's limits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub commanded: Option<BodyVelocity>,
    /// The velocity the mice measure (smoothed over 0.1 s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured: Option<BodyVelocity>,
    /// When the last command's lease ends, on the loop's clock (the ticks' `t_s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lease_until_s: Option<f64>,
    /// How the last session ended.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ended: Option<String>,
}

/// The run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, JsonSchema)]
pub struct RunStatus {
    /// Where it stands.
    pub state: RunPhase,
    /// Its id (absent while `idle`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub id: Option<i64>,
    /// The path it drives or drove.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path_id: Option<i64>,
    /// Why it ended (an ended run's reason).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Seconds since it started (an ended run's: how long it ran).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub t_s: Option<f64>,
    /// Its metrics so far (an ended run's: its final figures), of the estimated pose.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub metrics: Option<MetricsJson>,
    /// The shadow twin's warning: the model error passed its limit
    /// (never a stop by itself).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_warning: Option<String>,
    /// Its live tuning (while running).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tuning: Option<Tuning>,
}

impl RunPhase {
    /// The stored state this phase is (`None` for `idle`).
    pub fn state(self) -> Option<RunState> {
        Some(match self {
            RunPhase::Idle => return None,
            RunPhase::Running => RunState::Running,
            RunPhase::Completed => RunState::Completed,
            RunPhase::Aborted => RunState::Aborted,
            RunPhase::Failed => RunState::Failed,
            RunPhase::Interrupted => RunState::Interrupted,
        })
    }
}

impl RunStatus {
    /// The run driving now, if one is.
    pub fn active(&self) -> Option<i64> {
        (self.state == RunPhase::Running).then_some(self.id).flatten()
    }
}

/// Live tuning of the running run: the part of its configuration that can
/// change while it drives (the same names as in its `config`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema, JsonSchema)]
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

    /// Refuses what a run's configuration would refuse for these fields.
    pub fn validate(&self, v_max_mm_s: f64) -> Result<(), crate::control::bounds::SettingError> {
        crate::control::bounds::check_tuning(self.speed_mm_s, self.pos_kp, self.head_kp, v_max_mm_s)
    }
}

/// The linearizer in use, and the calibration procedure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, JsonSchema)]
pub struct CalibrationStatus {
    /// Name of the active calibration.
    pub name: String,
    /// Its velocity limit, mm/s.
    pub v_max_mm_s: f64,
    /// The procedure run from the API, if one ran since the daemon started.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub job: Option<CalJob>,
}

/// Where a job started from the API stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum JobState {
    /// Not run since the daemon started.
    Idle,
    /// Running.
    Running,
    /// Its measurements are being fitted and stored.
    Fitting,
    /// Finished.
    Done,
    /// Stopped without a usable result.
    Failed,
}

/// The calibration procedure run from the API, as it stands: `state`, and
/// what belongs to that state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, JsonSchema)]
pub struct CalJob {
    /// `running`, `fitting`, `done` or `failed`.
    pub state: JobState,
    /// How far it is (running).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub progress: Option<Progress>,
    /// The stored calibration's id (done).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration_id: Option<i64>,
    /// Its name (done).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Whether it was made the active calibration (done).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub active: Option<bool>,
    /// Why there is no usable result (failed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

impl CalJob {
    fn at(state: JobState) -> Self {
        CalJob { state, progress: None, calibration_id: None, name: None, active: None, reason: None }
    }

    /// Stepping.
    pub fn running(progress: Progress) -> Self {
        CalJob { progress: Some(progress), ..Self::at(JobState::Running) }
    }

    /// Fitting and storing.
    pub fn fitting() -> Self {
        Self::at(JobState::Fitting)
    }

    /// Stored as `id`, `name`; made active or not.
    pub fn done(id: i64, name: String, active: bool) -> Self {
        CalJob {
            calibration_id: Some(id),
            name: Some(name),
            active: Some(active),
            ..Self::at(JobState::Done)
        }
    }

    /// No usable result.
    pub fn failed(reason: String) -> Self {
        CalJob { reason: Some(reason), ..Self::at(JobState::Failed) }
    }
}

/// The bring-up, in brief (`GET /api/doctor` has the findings and the
/// proposed description).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema, JsonSchema)]
pub struct DoctorStatus {
    /// `idle`, `running`, `done` or `failed`.
    pub state: JobState,
    /// What it is doing (running), e.g. `test 3/8: wheel 2 forward`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stage: Option<String>,
    /// How many findings are faults (done).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub faults: Option<u32>,
    /// Why it stopped (failed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// One tick's telemetry as the loop published it: when, the tick, and its
/// JSON (serialized once for every `/api/ws` client).
#[derive(Debug, Clone)]
pub struct Published {
    /// When the loop published it.
    pub at: Instant,
    /// The tick.
    pub tick: Tick,
    /// `tick` as JSON.
    pub json: bytes::Bytes,
}

/// Everything the control loop publishes about itself, after every event:
/// what `/api/status` serves, and what only the daemon's parts need.
#[derive(Debug, Clone)]
pub struct LoopStatus {
    /// The published state.
    pub status: Status,
    /// The robot description in use (for drawing it).
    pub robot: crate::robot::RobotDescription,
    /// The running run's path (for the dashboards' scene).
    pub run_path: Option<Arc<crate::control::path::Path>>,
    /// The bring-up's whole state (`GET /api/doctor`).
    pub doctor: Option<crate::doctor::DoctorJob>,
    /// The last loop periods, ms (refreshed about once a second).
    pub periods_ms: Arc<Vec<f32>>,
    /// The loop's jitter histogram, per bucket.
    pub jitter_buckets: Vec<u64>,
    /// Periods recorded in it (its `+Inf` bucket).
    pub jitter_count: u64,
    /// The sum of their jitter, ms.
    pub jitter_sum_ms: f64,
    /// Whether the loop is still running.
    pub alive: bool,
}
