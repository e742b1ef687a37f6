//! What a run's recording needs from the supervisor to be replayed.

use std::sync::Arc;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::control::linearizer::ActuationCurve;
use crate::control::localization::{LocalizerConfig, LocalizerState};
use crate::control::path::Path;
use crate::control::run::RunConfig;
use crate::robot::RobotDescription;
use crate::wire::SampleJson;

/// The start of a run, as a recording keeps it.
#[derive(Debug, Clone)]
pub struct RunRecording {
    /// Run id.
    pub id: i64,
    /// Path id.
    pub path_id: i64,
    /// The path.
    pub path: Arc<Path>,
    /// How it is driven.
    pub cfg: RunConfig,
    /// The robot description in use.
    pub robot: RobotDescription,
    /// Where localization and the fault judgement start from.
    pub replay: ReplayStart,
    /// The active calibration's name.
    pub calibration: String,
    /// Its curves, as the run uses them.
    pub curves: [ActuationCurve; 4],
    /// Its velocity limit, mm/s.
    pub v_max_mm_s: f64,
    /// The battery voltage its curves were measured at, mV.
    pub battery_ref_mv: Option<f64>,
    /// The shadow twin's model, as JSON ([`crate::control::model::RobotModel::to_json`]).
    pub model: Option<String>,
}

/// What localization and the supervisor's fault judgement start a run
/// from: with the localizer's state and the sample its next one is
/// differenced against, localization can be re-run over the recorded
/// samples and land on the same poses (`mwr replay`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ReplayStart {
    /// Run id.
    pub run_id: i64,
    /// The localizer's configuration, with the MCU's resolution.
    pub localizer: LocalizerConfig,
    /// Its state when the run started.
    pub state: LocalizerState,
    /// The sample before the run: the first of the run is differenced
    /// against it (absent when the run began with the first sample).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prev_sample: Option<SampleJson>,
    /// The run's first `SetPwm` sequence number (for the watchdog judgement).
    pub first_seq: u32,
    /// [`SupervisorConfig::max_gap_samples`](super::config::SupervisorConfig::max_gap_samples) in effect.
    pub max_gap_samples: u32,
    /// The session's robot clock when the run started, µs (runs are timed
    /// by it); recordings without it start it at 0.
    #[serde(default)]
    pub robot_time_us: u64,
    /// [`SupervisorConfig::abort_error_mm`](super::config::SupervisorConfig::abort_error_mm) in effect.
    #[serde(default = "default_abort_error_mm")]
    pub abort_error_mm: f64,
    /// [`SupervisorConfig::max_pwm_step`](super::config::SupervisorConfig::max_pwm_step) in effect.
    #[serde(default = "default_max_pwm_step")]
    pub max_pwm_step: u16,
    /// [`SupervisorConfig::degraded_loss`](super::config::SupervisorConfig::degraded_loss) in effect.
    #[serde(default = "default_degraded_loss")]
    pub degraded_loss: f64,
    /// [`SupervisorConfig::motion_margin_pwm`](super::config::SupervisorConfig::motion_margin_pwm)
    /// in effect; recordings without it judged every command (0).
    #[serde(default)]
    pub motion_margin_pwm: i16,
    /// The control period, s.
    #[serde(default = "default_period_s")]
    pub period_s: f64,
    /// No sample for this long was a stale link, s.
    #[serde(default = "default_stale_after_s")]
    pub stale_after_s: f64,
}

/// Recordings older than the `period_s` field ran at the default period.
fn default_period_s() -> f64 {
    super::config::CONTROL_PERIOD_MS / 1e3
}

/// Recordings older than the `stale_after_s` field were made with the stale
/// limit of that time, 50 ms.
fn default_stale_after_s() -> f64 {
    0.05
}

/// Recordings without these fields were made with the defaults of that time.
fn default_abort_error_mm() -> f64 {
    super::config::SupervisorConfig::default().abort_error_mm
}

fn default_max_pwm_step() -> u16 {
    super::config::DEFAULT_MAX_PWM_STEP
}

fn default_degraded_loss() -> f64 {
    super::config::SupervisorConfig::default().degraded_loss
}
