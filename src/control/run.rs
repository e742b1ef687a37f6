//! One run: a path, a reference, a controller and the linearizer, ticked by
//! whoever owns the clock (the daemon's loop, the lockstep twin).
//!
//! How it ends is [`super::ending`]'s business, the same for every
//! controller: **completed** in tolerance, or stalled within the arrival
//! radius; **failed** on a stall farther away, or on a timeout while still
//! moving or oscillating; it can be **aborted** at any
//! time. Once it has an outcome it commands zero, and its metrics carry the
//! final error and how it settled.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::bounds::{self, SettingError};
use super::controller::lag_plus::LagPlusGains;
use super::controller::{ControlInput, ControlOutput, Controller, ControllerKind, Gains};
pub use super::ending::Outcome;
use super::ending::{Ending, EndingConfig};
use super::final_turn::{FinalTurn, TurnInput};
use super::linearizer::Linearizer;
use super::metrics::TrackingMetrics;
use super::path::Path;
use super::profile::{ProfileLimits, SpeedProfile};
use super::reference::{DEFAULT_MAX_LEAD_MM, RefPoint, Reference, ReferenceKind};
use crate::geometry::{Pose, Vec2, wrap_deg_180};
use crate::robot::{RobotDescription, WheelGeometry};

/// How a run is driven: `POST /api/runs` takes these fields (each
/// optional, the rest from `/api/config`), `/api/config` is this shape, and
/// a run's record carries the configuration it ran with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// Controller. Default `lag`.
    pub controller: ControllerKind,
    /// Reference. Default `auto`: `profile` for a path that turns the robot
    /// or is smooth, `ramp` otherwise; the run records the one it used.
    pub reference: ReferenceKind,
    /// Ramp speed, mm/s; at most the active calibration's `v_max_mm_s`
    /// (409 above it). Default 20.
    #[schema(exclusive_minimum = 0.0, maximum = 1000.0)]
    pub speed_mm_s: f64,
    /// Position P gain, 1/s (mm/s of command per mm of error). Default the paper's 2.0.
    #[schema(exclusive_minimum = 0.0, maximum = 20.0)]
    pub pos_kp: f64,
    /// Heading P gain, mm/s of wheel command per degree of error. Default the paper's 1.0.
    #[schema(minimum = 0.0, maximum = 20.0)]
    pub head_kp: f64,
    /// Arrival tolerance at the end point, mm. Default 3.
    #[schema(exclusive_minimum = 0.0, maximum = 100.0)]
    pub tolerance_mm: f64,
    /// How long the robot must stay arrived and stopped, s. Default 0.3.
    #[schema(exclusive_minimum = 0.0, maximum = 60.0)]
    pub settle_s: f64,
    /// After the reference ends, no motion beyond noise for this long (while
    /// the commands stop growing) is a stall, s. Default 2.
    #[schema(exclusive_minimum = 0.0, maximum = 600.0)]
    pub stall_s: f64,
    /// The arrival radius for a stall, mm: a stall within the larger of
    /// this and `tolerance_mm` of the end is `completed` with `settled:
    /// stalled`; farther away it is `failed`. Default 5.
    #[schema(exclusive_minimum = 0.0, maximum = 1000.0)]
    pub stall_accept_mm: f64,
    /// Give up after this long, s; `null` = derived from the path's length. Default `null`.
    #[schema(exclusive_minimum = 0.0, maximum = 86400.0)]
    pub timeout_s: Option<f64>,
    /// Leash of the ramp target, mm. Default 25.
    #[schema(exclusive_minimum = 0.0, maximum = 1000.0)]
    pub max_lead_mm: f64,
    /// Scale the commands by the calibration's battery voltage over the
    /// voltage now (when the calibration recorded one). Default true.
    pub battery_compensation: bool,
    /// `lag_plus`'s own gains (the other controllers ignore them).
    pub lag_plus: LagPlusGains,
    /// When set, arriving also needs the heading within this many degrees
    /// of the path's heading at its end (a go-to sets 1). Default `null`:
    /// the position alone.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(exclusive_minimum = 0.0, maximum = 45.0)]
    pub heading_tolerance_deg: Option<f64>,
}

impl RunConfig {
    /// Refuses settings outside [`super::bounds`], or a speed above the
    /// active calibration's `v_max_mm_s`, naming the field.
    pub fn validate(&self, v_max_mm_s: f64) -> Result<(), SettingError> {
        bounds::check_tuning(self.speed_mm_s, self.pos_kp, self.head_kp, v_max_mm_s)?;
        bounds::TOLERANCE_MM.check(self.tolerance_mm)?;
        bounds::SETTLE_S.check(self.settle_s)?;
        bounds::STALL_S.check(self.stall_s)?;
        bounds::STALL_ACCEPT_MM.check(self.stall_accept_mm)?;
        bounds::MAX_LEAD_MM.check(self.max_lead_mm)?;
        if let Some(t) = self.timeout_s {
            bounds::TIMEOUT_S.check(t)?;
        }
        if let Some(t) = self.heading_tolerance_deg {
            bounds::HEADING_TOLERANCE_DEG.check(t)?;
        }
        bounds::check_lag_plus(&self.lag_plus)
    }

    /// The two gains, as the controllers take them.
    pub fn gains(&self) -> Gains {
        Gains { pos_kp: self.pos_kp, head_kp: self.head_kp }
    }
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            controller: ControllerKind::Lag,
            reference: ReferenceKind::Auto,
            speed_mm_s: 20.0,
            pos_kp: Gains::default().pos_kp,
            head_kp: Gains::default().head_kp,
            tolerance_mm: 3.0,
            settle_s: 0.3,
            stall_s: 2.0,
            stall_accept_mm: 5.0,
            timeout_s: None,
            max_lead_mm: DEFAULT_MAX_LEAD_MM,
            battery_compensation: true,
            lag_plus: LagPlusGains::default(),
            heading_tolerance_deg: None,
        }
    }
}

/// Where a run stands, as storage and the API name it.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, utoipa::ToSchema, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum RunState {
    /// Being driven.
    Running,
    /// Reached the end and stopped.
    Completed,
    /// Stopped by request (API, e-stop) or by a fault.
    Aborted,
    /// Did not finish (timeout).
    Failed,
    /// The daemon stopped while it was running (crash, kill or power loss).
    Interrupted,
}

impl RunState {
    /// Every state.
    pub const ALL: [RunState; 5] =
        [RunState::Running, RunState::Completed, RunState::Aborted, RunState::Failed, RunState::Interrupted];

    /// The API (and database) name.
    pub const fn name(self) -> &'static str {
        match self {
            RunState::Running => "running",
            RunState::Completed => "completed",
            RunState::Aborted => "aborted",
            RunState::Failed => "failed",
            RunState::Interrupted => "interrupted",
        }
    }

    /// Parses the API name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

impl Outcome {
    /// The state a run with this outcome ends in, and its reason.
    pub fn state(&self) -> (RunState, Option<&str>) {
        match self {
            Outcome::Completed(s) => (RunState::Completed, Some(s.name())),
            Outcome::Aborted(r) => (RunState::Aborted, Some(r)),
            Outcome::Failed(r) => (RunState::Failed, Some(r)),
        }
    }
}

/// What one tick decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunTick {
    /// Seconds since the run started.
    pub t_s: f64,
    /// The reference point.
    pub target: RefPoint,
    /// Cross-track error of the estimated pose, mm.
    pub error_mm: f64,
    /// Wheel velocity commands, mm/s.
    pub wheel_v_mm_s: [f64; 4],
    /// PWM sent to the motors.
    pub pwm: [i16; 4],
    /// Heading priority active.
    pub rotating: bool,
    /// Heading error from the reference, degrees counter-clockwise.
    pub heading_error_deg: f64,
}

/// A run in progress (or finished).
pub struct Run {
    path: Arc<Path>,
    cfg: RunConfig,
    controller: Box<dyn Controller>,
    reference: Reference,
    start_s: Option<f64>,
    last_s: f64,
    /// The heading metrics count from the first tick the robot faces its
    /// reference (a path that starts facing elsewhere begins with a turn).
    heading_aligned: bool,
    progress_s: f64,
    metrics: TrackingMetrics,
    ending: Ending,
    /// A go-to's last turn (with a heading tolerance only).
    final_turn: FinalTurn,
    last_pos: Vec2,
    outcome: Option<Outcome>,
}

/// What a run needs before its first tick that takes time to build — the
/// speed profile over the whole path (tens of ms for 100,000 vertices) —
/// built by whoever starts the run, off the control loop's thread.
#[derive(Debug, Clone)]
pub struct RunPlan {
    /// The limits it was built for, and the profile.
    profile: Option<(ProfileLimits, Arc<SpeedProfile>)>,
}

impl RunPlan {
    /// The plan of running `path` as `cfg` says on the robot `robot` describes.
    pub fn new(path: &Path, cfg: &RunConfig, robot: &RobotDescription) -> Self {
        let profile = (cfg.reference.resolve(path) == ReferenceKind::Profile).then(|| {
            let limits = profile_limits(cfg, robot);
            (limits, Arc::new(SpeedProfile::new(path, limits, |s| path.heading_at(s, 0.0).1)))
        });
        Self { profile }
    }
}

/// The limits a profiled run of `cfg` respects on `robot`.
fn profile_limits(cfg: &RunConfig, robot: &RobotDescription) -> ProfileLimits {
    ProfileLimits {
        speed_mm_s: cfg.speed_mm_s,
        accel_mm_s2: robot.motion.accel_mm_s2,
        lateral_accel_mm_s2: robot.motion.lateral_accel_mm_s2,
        v_max_mm_s: robot.v_max_mm_s,
        lever_mm: robot.geometry().lever_mm(),
    }
}

impl Run {
    /// A run of `path` by the robot `robot` describes, not yet started
    /// (the first tick starts it); what takes time is built here.
    pub fn new(path: Arc<Path>, cfg: RunConfig, robot: &RobotDescription) -> Self {
        Self::planned(path, cfg, robot, None)
    }

    /// As [`Run::new`], with what `plan` built already (used if it was built
    /// for this robot's limits; built here otherwise).
    pub fn planned(
        path: Arc<Path>,
        cfg: RunConfig,
        robot: &RobotDescription,
        plan: Option<&RunPlan>,
    ) -> Self {
        let geometry = robot.geometry();
        let cfg = RunConfig { reference: cfg.reference.resolve(&path), ..cfg };
        let mut expected_s = match cfg.reference {
            ReferenceKind::Step => path.length_mm() / 10.0,
            _ => path.length_mm() / cfg.speed_mm_s.max(1.0),
        };
        if cfg.heading_tolerance_deg.is_some() {
            // A go-to may be mostly a turn: its time counts too.
            let (from, to) = (path.heading_at(0.0, 0.0).0, path.heading_at(path.length_mm(), 0.0).0);
            expected_s += crate::geometry::wrap_rad_pi(to - from).abs().to_degrees() / GOTO_TURN_DEG_S;
        }
        let mut reference = Reference::new(cfg.reference, cfg.speed_mm_s, cfg.max_lead_mm);
        if cfg.reference == ReferenceKind::Profile {
            let limits = profile_limits(&cfg, robot);
            let built =
                plan.and_then(|p| p.profile.as_ref()).filter(|(l, _)| *l == limits).map(|(_, p)| p.clone());
            let profile = built
                .unwrap_or_else(|| Arc::new(SpeedProfile::new(&path, limits, |s| path.heading_at(s, 0.0).1)));
            reference = reference.with_profile(profile);
        }
        let ending = Ending::new(EndingConfig {
            tolerance_mm: cfg.tolerance_mm,
            settle_s: cfg.settle_s,
            stall_s: cfg.stall_s,
            stall_accept_mm: cfg.stall_accept_mm.max(cfg.tolerance_mm),
            timeout_s: cfg.timeout_s.unwrap_or(3.0 * expected_s + 20.0),
            heading_tolerance_deg: cfg.heading_tolerance_deg,
        });
        Self {
            controller: cfg.controller.build(geometry, cfg.lag_plus),
            reference,
            ending,
            final_turn: FinalTurn::default(),
            path,
            cfg,
            start_s: None,
            last_s: 0.0,
            heading_aligned: false,
            progress_s: 0.0,
            metrics: TrackingMetrics::default(),
            last_pos: Vec2::ZERO,
            outcome: None,
        }
    }

    /// The path being driven.
    pub fn path(&self) -> &Arc<Path> {
        &self.path
    }

    /// The configuration (with live changes applied).
    pub fn config(&self) -> &RunConfig {
        &self.cfg
    }

    /// Metrics of the estimated pose so far.
    pub fn metrics(&self) -> &TrackingMetrics {
        &self.metrics
    }

    /// The outcome, once there is one.
    pub fn outcome(&self) -> Option<&Outcome> {
        self.outcome.as_ref()
    }

    /// Live tuning: gains.
    pub fn set_gains(&mut self, gains: Gains) {
        self.cfg.pos_kp = gains.pos_kp;
        self.cfg.head_kp = gains.head_kp;
    }

    /// Live tuning: switch controller (a fresh one; no-op if unchanged).
    pub fn set_controller(&mut self, kind: ControllerKind, geometry: WheelGeometry) {
        if kind != self.cfg.controller {
            self.cfg.controller = kind;
            self.controller = kind.build(geometry, self.cfg.lag_plus);
        }
    }

    /// Live tuning: ramp speed.
    pub fn set_speed(&mut self, speed_mm_s: f64) {
        self.cfg.speed_mm_s = speed_mm_s;
        self.reference.set_speed(speed_mm_s);
    }

    /// Ends the run now (no effect if it already ended).
    pub fn abort(&mut self, reason: impl Into<String>) {
        if self.outcome.is_none() {
            self.finish(Outcome::Aborted(reason.into()));
        }
    }

    /// Ends it as failed — it could not do its work (its data cannot be
    /// stored) — unless it has already ended.
    pub fn fail(&mut self, reason: impl Into<String>) {
        if self.outcome.is_none() {
            self.finish(Outcome::Failed(reason.into()));
        }
    }

    /// Every ending short of completion says where the robot stopped, in
    /// the same words wherever the reason is shown (`docs/method.md` §6).
    fn finish(&mut self, outcome: Outcome) {
        let from_end_mm = (self.last_pos - self.path.end()).norm();
        self.metrics.final_error_mm = Some(from_end_mm);
        self.metrics.settled = match outcome {
            Outcome::Completed(s) => Some(s),
            _ => None,
        };
        let at = where_stopped(from_end_mm, self.progress_s, self.path.length_mm());
        self.outcome = Some(match outcome {
            Outcome::Aborted(r) => Outcome::Aborted(format!("{r}; {at}")),
            Outcome::Failed(r) => Outcome::Failed(format!("{r}; {at}")),
            done => done,
        });
    }

    /// One control tick at time `now_s` with the estimated `pose` and the
    /// battery voltage the robot reports, mV.
    pub fn tick(
        &mut self,
        now_s: f64,
        pose: Pose,
        linearizer: &Linearizer,
        battery_mv: Option<f64>,
    ) -> RunTick {
        let start = *self.start_s.get_or_insert_with(|| {
            self.last_s = now_s;
            self.last_pos = pose.pos;
            now_s
        });
        let t = now_s - start;
        let dt = (now_s - self.last_s).max(0.0);
        self.last_s = now_s;

        let progress = self.path.nearest_around(pose.pos, self.progress_s, 40.0);
        self.progress_s = progress.s_mm;
        let mut target = self.reference.update(&self.path, t, pose, progress.s_mm);
        if self.cfg.heading_tolerance_deg.is_some() && target.at_end {
            // A go-to promises the heading at the end, not the one where
            // the robot's projection falls a few mm short of it.
            let start = self.reference.start_heading_rad().unwrap_or(pose.heading_rad);
            target.heading_rad = self.path.heading_at(self.path.length_mm(), start).0;
            target.heading_rate_rad_s = 0.0;
        }
        let error_mm = self.path.nearest(pose.pos).distance_mm;
        let heading_error_deg = wrap_deg_180((target.heading_rad - pose.heading_rad).to_degrees());

        let mut out = ControlOutput::default();
        if self.outcome.is_none() {
            self.metrics.add(error_mm, dt);
            self.heading_aligned |= heading_error_deg.abs() <= ALIGNED_DEG || progress.s_mm > UNDER_WAY_MM;
            if self.heading_aligned {
                self.metrics.add_heading(heading_error_deg, dt);
            }
            self.last_pos = pose.pos;
            let end = self.path.end();
            self.ending.set_heading_error(heading_error_deg);
            if self.ending.hold(pose.pos, end, target.at_end) {
                self.controller.hold();
            } else {
                let input = ControlInput {
                    dt_s: dt,
                    pose,
                    target,
                    path: &self.path,
                    progress,
                    linearizer,
                    gains: self.cfg.gains(),
                };
                out = self.controller.update(&input);
                if let Some(tol) = self.cfg.heading_tolerance_deg {
                    let in_position = target.at_end && (pose.pos - end).norm() <= self.cfg.tolerance_mm;
                    let turn = TurnInput {
                        error_deg: heading_error_deg,
                        tolerance_deg: tol,
                        head_kp: self.cfg.head_kp,
                        v_min_mm_s: input.v_min_all(),
                        v_max_mm_s: input.v_max(),
                        dt_s: dt,
                    };
                    if let Some(w) = self.final_turn.update(in_position, turn) {
                        out = ControlOutput { wheel_v_mm_s: w, rotating: true };
                    }
                }
            }
            if let Some(o) = self.ending.update(t, dt, pose.pos, end, target.at_end, out.wheel_v_mm_s) {
                self.finish(o);
            }
        }
        if self.outcome.is_some() {
            out = ControlOutput::default();
        }
        RunTick {
            t_s: t,
            target,
            error_mm,
            wheel_v_mm_s: out.wheel_v_mm_s,
            pwm: if self.cfg.battery_compensation {
                linearizer.pwm4_at(out.wheel_v_mm_s, battery_mv)
            } else {
                linearizer.pwm4(out.wheel_v_mm_s)
            },
            rotating: out.rotating,
            heading_error_deg,
        }
    }
}

/// The turn rate a go-to's time limit allows for, degrees/s (slow: a turn
/// ends with the last degree worked through the dead zones).
const GOTO_TURN_DEG_S: f64 = 5.0;

/// Where a run that did not complete stopped, as its reason ends:
/// `187.3 mm from the end, 112.7 of 300.0 mm along the path`.
pub fn where_stopped(from_end_mm: f64, along_mm: f64, length_mm: f64) -> String {
    format!("{from_end_mm:.1} mm from the end, {along_mm:.1} of {length_mm:.1} mm along the path")
}

/// A robot this far along its path is under way: its heading metrics count
/// from here even if it never faced its reference within
/// [`ALIGNED_DEG`] (a heading that lags all the way round is an error,
/// not an excuse), mm.
pub const UNDER_WAY_MM: f64 = 5.0;

/// The heading counts as facing its reference within this, degrees (the
/// heading priority's deadband entry).
pub const ALIGNED_DEG: f64 = 1.0;
