//! One tracking trial on the lockstep twin, measured against the truth.
//!
//! Shared by the closed-loop tests, the calibration checks and
//! `mwr bench paper`: build a twin, drive a run to its end through the
//! [`Harness`] (and so through the daemon's supervisor), and score the
//! cross-track error of both the estimated and the true pose.

use std::sync::Arc;

use serde::Serialize;

use crate::control::linearizer::Linearizer;
use crate::control::metrics::TrackingMetrics;
use crate::control::path::{Path, Preset};
use crate::control::reference::ReferenceKind;
use crate::control::run::{RunConfig, RunState};
use crate::geometry::Vec2;
use crate::harness::{Harness, HarnessError};
use crate::sim::{FaultEvent, TwinConfig};
use crate::supervisor::{RunEnded, RunStart};

/// A trial to run.
#[derive(Debug, Clone)]
pub struct Trial {
    /// The robot (as it really is built: `twin.robot`).
    pub twin: TwinConfig,
    /// The description the supervisor drives it with; `None`: the truth.
    pub described: Option<crate::robot::RobotDescription>,
    /// The path.
    pub path: Arc<Path>,
    /// How to drive it.
    pub run: RunConfig,
    /// Keep every tick (for plots)?
    pub keep_trace: bool,
}

/// One tick of a trace.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TracePoint {
    /// Time since the start of the run, s.
    pub t_s: f64,
    /// Twin time, s (the clock fault schedules use).
    pub twin_t_s: f64,
    /// Estimated position.
    pub est: Vec2,
    /// True position.
    pub truth: Vec2,
    /// True position when the sample behind the estimate was taken.
    pub truth_at_sample: Option<Vec2>,
    /// Reference point.
    pub target: Vec2,
    /// Cross-track error of the estimate, mm.
    pub est_error_mm: f64,
    /// Cross-track error of the truth, mm.
    pub true_error_mm: f64,
    /// Commanded PWM.
    pub pwm: [i16; 4],
    /// True heading, degrees counter-clockwise.
    pub true_heading_deg: f64,
    /// Estimated heading, degrees counter-clockwise.
    pub est_heading_deg: f64,
    /// Heading reference, degrees counter-clockwise (absent without a run).
    pub ref_heading_deg: Option<f64>,
    /// The path's heading where the true robot is (at its projection on
    /// the path), degrees counter-clockwise: what the path asks for there.
    pub path_heading_deg: f64,
    /// Arc length of the true robot's projection on the path, mm.
    pub true_s_mm: f64,
}

/// How a trial went.
#[derive(Debug, Clone)]
pub struct TrialResult {
    /// How the run ended.
    pub end: RunEnded,
    /// Metrics of the estimated pose (what the robot believes).
    pub est: TrackingMetrics,
    /// Metrics of the true pose (what happened); its heading against the
    /// path's heading where the true robot is.
    pub truth: TrackingMetrics,
    /// The largest true heading error from the run's heading reference
    /// (the path's heading where the *estimate* is), once aligned,
    /// degrees: how far off the robot faces while it believes it faces
    /// its reference.
    pub heading_vs_reference_max_deg: f64,
    /// Distance between estimate and truth at the end, mm.
    pub final_drift_mm: f64,
    /// Distance the true robot travelled, mm.
    pub distance_mm: f64,
    /// Every tick, if asked for.
    pub trace: Vec<TracePoint>,
}

impl TrialResult {
    /// Whether the run completed.
    pub fn completed(&self) -> bool {
        self.end.state == RunState::Completed
    }

    /// The reason stored with the run, if it did not complete.
    pub fn reason(&self) -> Option<&str> {
        self.end.reason.as_deref()
    }
}

/// The paper's protocol for a path (`docs/method.md` §5): straight lines
/// tracked with a step reference, complex shapes with a ramp at 20 mm/s.
pub fn paper_run_config(preset: &Preset) -> RunConfig {
    let reference = match preset {
        Preset::Line { .. } => ReferenceKind::Step,
        _ => ReferenceKind::Ramp,
    };
    RunConfig { reference, speed_mm_s: 20.0, ..RunConfig::default() }
}

/// Twin time a trial may take before the harness gives up: far beyond the
/// run's own timeout, which ends it first.
const TRIAL_LIMIT_S: f64 = 3600.0;

/// Runs a trial to its end, under the default supervisor.
pub fn run_trial(trial: &Trial, linearizer: &Linearizer) -> Result<TrialResult, HarnessError> {
    run_trial_with(trial, linearizer, crate::supervisor::SupervisorConfig::default())
}

/// Runs a trial to its end under a supervisor configured as `cfg` (its
/// robot: the trial's description).
pub fn run_trial_with(
    trial: &Trial,
    linearizer: &Linearizer,
    cfg: crate::supervisor::SupervisorConfig,
) -> Result<TrialResult, HarnessError> {
    run_trial_modelled(trial, linearizer, cfg, None)
}

/// [`run_trial_with`] with a shadow twin beside the run (`model`): the
/// run's metrics then carry its model error.
pub fn run_trial_modelled(
    trial: &Trial,
    linearizer: &Linearizer,
    cfg: crate::supervisor::SupervisorConfig,
    model: Option<Box<dyn crate::control::model::RobotModel>>,
) -> Result<TrialResult, HarnessError> {
    let robot = trial.described.clone().unwrap_or_else(|| trial.twin.robot.clone());
    let cfg = crate::supervisor::SupervisorConfig { robot, ..cfg };
    let mut h = Harness::new(trial.twin.clone(), cfg, linearizer.clone())?;
    h.command(crate::supervisor::Command::SetModel(model))?;
    let mut truth_m = TrackingMetrics::default();
    let mut trace = Vec::new();
    let mut last_t: Option<f64> = None;
    let mut last_pos = Vec2::ZERO;
    let mut distance = 0.0;
    let mut aligned = false;
    let mut true_s = 0.0;
    let mut vs_reference = 0.0f64;
    let mut start_rad: Option<f64> = None;
    let path = trial.path.clone();
    let start = RunStart { id: 1, path_id: 1, path: trial.path.clone(), cfg: trial.run, plan: None };
    let end = h.run(start, TRIAL_LIMIT_S, |rec| {
        let r = &rec.tick;
        let t_s = r.run_t_s.unwrap_or_default();
        let true_err = path.nearest(rec.truth.pose.pos).distance_mm;
        // The heading the path asks for where the true robot is; a `hold`
        // path asks for the heading the run started with.
        true_s = path.nearest_around(rec.truth.pose.pos, true_s, 40.0).s_mm;
        let start = *start_rad.get_or_insert_with(|| r.ref_heading_deg.unwrap_or_default().to_radians());
        let path_heading_deg = path.heading_at(true_s, start).0.to_degrees();
        let dt = last_t.map_or(0.0, |t| t_s - t);
        last_t = Some(t_s);
        truth_m.add(true_err, dt);
        // The true heading error counts from where the run's own does: the
        // first tick the estimate faced its reference.
        aligned |= r.heading_error_deg.is_some_and(|e| e.abs() <= crate::control::run::ALIGNED_DEG)
            || true_s > crate::control::run::UNDER_WAY_MM;
        if aligned && r.run_id.is_some() {
            truth_m.add_heading(
                crate::geometry::wrap_deg_180(path_heading_deg - rec.truth.pose.heading_deg()),
                dt,
            );
            if let Some(h) = r.ref_heading_deg {
                let e = crate::geometry::wrap_deg_180(h - rec.truth.pose.heading_deg()).abs();
                vs_reference = vs_reference.max(e);
            }
        }
        distance += (rec.truth.pose.pos - last_pos).norm();
        last_pos = rec.truth.pose.pos;
        if trial.keep_trace {
            trace.push(TracePoint {
                t_s,
                twin_t_s: rec.truth.t_s,
                est: Vec2::new(r.x_mm, r.y_mm),
                truth: rec.truth.pose.pos,
                truth_at_sample: rec.truth_at_sample.map(|p| p.pos),
                target: r.reference_mm().map_or(Vec2::ZERO, |[x, y]| Vec2::new(x, y)),
                est_error_mm: r.error_mm.unwrap_or_default(),
                true_error_mm: true_err,
                pwm: r.pwm(),
                true_heading_deg: rec.truth.pose.heading_deg(),
                est_heading_deg: r.heading_deg,
                ref_heading_deg: r.ref_heading_deg,
                path_heading_deg,
                true_s_mm: true_s,
            });
        }
    })?;
    let final_drift_mm = (h.supervisor().pose().pos - h.twin.truth().pose.pos).norm();
    let est = end.metrics;
    Ok(TrialResult {
        end,
        est,
        truth: truth_m,
        heading_vs_reference_max_deg: vs_reference,
        final_drift_mm,
        distance_mm: distance,
        trace,
    })
}

/// The paper's protocol starts with calibrating the robot: the default
/// calibration sweep on `twin` (its faults left out), from the paper's
/// curves, fitted into the linearizer the runs then use.
pub fn calibrated(twin: &TwinConfig) -> Result<Linearizer, HarnessError> {
    let mut clean = twin.clone();
    clean.faults = Default::default();
    let cfg = crate::calibrate::procedure::CalibrationConfig::default();
    let file = crate::harness::calibrate_twin(clean, cfg, Linearizer::paper(), |_| {})?;
    Ok(file.linearizer().map_err(crate::calibrate::CalibrateError::from)?)
}

/// Convenience: a trial of a preset with the paper's protocol.
pub fn paper_trial(preset: &Preset, run: RunConfig, seed: u64, faults: Vec<FaultEvent>) -> Trial {
    let mut twin = TwinConfig { seed, ..TwinConfig::default() };
    twin.faults.events = faults;
    Trial {
        twin,
        described: None,
        path: Arc::new(preset.build().expect("valid preset")),
        run,
        keep_trace: false,
    }
}
