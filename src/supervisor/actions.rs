//! What goes in and out of the supervisor: events, commands, refusals,
//! records to store, and the actions a loop carries out.

use std::sync::Arc;

use firmware_proto::{HostMsg, Sample};

use super::recording::RunRecording;
use crate::calibrate::procedure::CalibrationConfig;
use crate::calibrate::step::StepRecord;
use crate::control::bounds::SettingError;
use crate::control::linearizer::Linearizer;
use crate::control::metrics::TrackingMetrics;
use crate::control::path::Path;
use crate::control::run::{RunConfig, RunPlan, RunState};
use crate::control::teleop::TeleopCommand;
use crate::doctor::DoctorConfig;
use crate::geometry::Pose;
use crate::robot::RobotDescription;
use crate::status::Tuning;
use crate::telemetry::Tick;

/// Something that happened.
#[derive(Debug)]
pub enum Event<'a> {
    /// The serial port was opened.
    PortOpened,
    /// The serial port closed or failed; the text says how.
    PortClosed(String),
    /// Bytes arrived from the robot.
    Bytes(&'a [u8]),
    /// A request from a user.
    Command(Command),
    /// A telemetry or recording write failed (the cause), or, with `None`,
    /// writes succeed again.
    Storage(Option<String>),
}

/// A run to start.
#[derive(Debug, Clone)]
pub struct RunStart {
    /// Run id (the daemon's loop gives each run it starts the next one).
    pub id: i64,
    /// Path id.
    pub path_id: i64,
    /// The path.
    pub path: Arc<Path>,
    /// How to drive it.
    pub cfg: RunConfig,
    /// What takes time to build, built already by the caller (off the
    /// control loop's thread); `None`: built when the run starts.
    pub plan: Option<Arc<RunPlan>>,
}

/// Requests from users.
#[derive(Debug)]
pub enum Command {
    /// Start a run.
    StartRun(Box<RunStart>),
    /// Whether a run could start now, asked before its plan is built (so a
    /// refusal is answered at once); nothing changes.
    MayStartRun,
    /// Drive by hand: this body velocity until its lease ends (a fresh
    /// command renews it; a session starts with the first).
    Teleop(TeleopCommand),
    /// End the teleop session now (motors stopped); no error without one.
    StopTeleop,
    /// Stop the run with this id.
    StopRun(i64),
    /// Motors off now, job ended, new jobs refused until cleared.
    EStop,
    /// Allow jobs again.
    EStopClear,
    /// Change the controller, gains or speed of the run with this id (refused
    /// unless it is the active one).
    Tune(i64, Tuning),
    /// Use another linearizer from now on.
    SetLinearizer(String, Box<Linearizer>),
    /// Use this model of the robot for the shadow twin beside every run
    /// (the twin fitted from the active calibration), or none.
    SetModel(Option<Box<dyn crate::control::model::RobotModel>>),
    /// Use another robot description from now on (refused while a job runs).
    SetRobot(Box<RobotDescription>),
    /// Start the bring-up (the motion test that checks the wiring).
    StartDoctor(DoctorConfig),
    /// The user turned the robot one full turn by hand (`true`), or skips
    /// that step (`false`).
    DoctorHandTurn(bool),
    /// The user pushed the robot straight by this many mm (measured), or
    /// skips that step (`None`).
    DoctorHandPush(Option<f64>),
    /// Stop the bring-up.
    StopDoctor,
    /// Start the calibration procedure.
    StartCalibration(CalibrationConfig),
    /// Stop the calibration (keeping what was measured).
    StopCalibration,
    /// The calibration's steps were fitted and stored (id, name), or not.
    CalibrationResult(Result<CalibrationSaved, String>),
    /// Restart dead reckoning at a pose.
    ResetPose(Pose),
    /// End every job and stop the motors for good.
    Shutdown,
}

/// Why a command was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refused {
    /// Another job is active.
    #[error("another {0} is active")]
    Busy(&'static str),
    /// The e-stop is latched.
    #[error("the e-stop is latched; clear it first (POST /api/estop/clear)")]
    EStop,
    /// The robot is not connected.
    #[error("the robot link is {0}, not ready")]
    NotReady(&'static str),
    /// A fault persists (the text names it); jobs start again once it clears.
    #[error("{0}")]
    Fault(String),
    /// The run asked about is not the active one.
    #[error("run {0} is not running")]
    NotRunning(i64),
    /// The daemon is shutting down.
    #[error("the daemon is shutting down")]
    ShuttingDown,
    /// The request's settings cannot be used (the text names the field).
    #[error("{0}")]
    Invalid(String),
    /// The request does not fit what is happening now (the text says why).
    #[error("{0}")]
    NotNow(String),
}

impl From<SettingError> for Refused {
    /// Out of its bounds is invalid whatever happens; above the active
    /// calibration's limit is a conflict with the robot's state.
    fn from(e: SettingError) -> Self {
        match e {
            SettingError::OutOfRange { .. } | SettingError::Inconsistent(_) => {
                Refused::Invalid(e.to_string())
            }
            SettingError::AboveCalibration { .. } => Refused::NotNow(e.to_string()),
        }
    }
}

/// Something to store.
#[derive(Debug, Clone)]
pub enum Record {
    /// A run started: what a recording needs to replay it.
    RunStarted(Box<RunRecording>),
    /// A sample arrived during a run (already integrated).
    Sample {
        /// Run id.
        run_id: i64,
        /// The sample as the MCU sent it.
        sample: Sample,
    },
    /// One tick of the active run (its `run_id` says which).
    Telemetry(Tick),
    /// A run ended.
    RunEnded(RunEnded),
    /// The calibration procedure ended: fit and store its steps.
    CalibrationEnded {
        /// The steps measured.
        records: Vec<StepRecord>,
        /// Why it stopped early, if it did.
        stopped_because: Option<String>,
        /// Make the fitted result active (if it completed).
        activate: bool,
    },
}

/// How a run ended: what the supervisor hands storage, and what storage
/// keeps of it.
#[derive(Debug, Clone)]
pub struct RunEnded {
    /// Run id.
    pub id: i64,
    /// Final state.
    pub state: RunState,
    /// Why, unless completed in tolerance.
    pub reason: Option<String>,
    /// Final metrics (estimated pose).
    pub metrics: TrackingMetrics,
    /// Samples lost during the run (bridged by the counters).
    pub samples_lost: u64,
    /// Localization was degraded at some point of the run.
    pub degraded: bool,
    /// The shadow twin's warning, if the model error passed its limit.
    pub model_warning: Option<String>,
}

/// A fitted calibration, stored.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationSaved {
    /// Its id in storage.
    pub id: i64,
    /// Its name.
    pub name: String,
    /// Made active (the job asked for it, and the sweep completed).
    pub active: bool,
}

/// What the caller must do, in this order: send, store, publish, answer.
#[derive(Debug, Default)]
pub struct Actions {
    /// Messages for the MCU, in order.
    pub send: Vec<HostMsg>,
    /// Records for storage.
    pub store: Vec<Record>,
    /// This tick's telemetry (ticks only).
    pub telemetry: Option<Tick>,
    /// The answer to a command (commands only).
    pub answer: Option<Result<(), Refused>>,
}

impl Actions {
    /// Whether `Stop` is among the messages.
    pub fn stops(&self) -> bool {
        self.send.contains(&HostMsg::Stop)
    }
}
