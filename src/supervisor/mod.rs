//! The supervisor: the one place that decides what happens when anything
//! happens — sans-IO.
//!
//! Every loop that moves the robot (the daemon's control loop, the lockstep
//! twin harness, `mwr calibrate`) feeds it the same inputs and carries out
//! what it returns:
//!
//! - [`Supervisor::on_event`]: the port opened or closed, bytes arrived, a
//!   command came (start, stop, e-stop, tune, shutdown …);
//! - [`Supervisor::tick`]: one control period elapsed.
//!
//! Both return [`Actions`]: the messages to send, in order (there is one
//! path that sends `Stop`: every fault, request and ending goes through it),
//! the records to store, the telemetry to publish and, for a command, the
//! answer. No clock (time is passed in), no port, no tokio: the fault
//! reactions are unit-tested here with a fake clock, and the daemon and the
//! twin harness cannot disagree about them.
//!
//! The supervisor owns the protocol [`Session`] (and with it localization)
//! and the [`LinkPhase`]; nothing else keeps a copy of either. `mwr replay`
//! drives a recorded run through it again ([`Supervisor::replaying`]).

pub mod actions;
pub mod config;
pub mod link;
pub mod motion;
pub mod reason;
pub mod recording;

mod commands;
mod inbound;
mod jobs;
mod published;
mod replaying;
mod shadow;
mod teleop;
mod teleop_job;
#[cfg(test)]
mod tests;

use firmware_proto::HostMsg;

use crate::calibrate::procedure::Calibrator;
use crate::control::linearizer::Linearizer;
use crate::control::localization::LocalizerConfig;
use crate::control::run::{Run, RunTick};
use crate::doctor::{BringUp, DoctorJob};
use crate::geometry::Pose;
use crate::robot::RobotDescription;
use crate::session::{self, Session};
use crate::status::{CalJob, RunStatus};
use crate::telemetry::LinkPhase;
pub use actions::{Actions, CalibrationSaved, Command, Event, Record, Refused, RunEnded, RunStart};
pub use config::{
    CONTROL_PERIOD_MS, DEFAULT_MAX_PWM_STEP, SAMPLE_PERIOD_US, STALE_AFTER_MS, SupervisorConfig, WATCHDOG_MS,
    slew,
};
use link::LinkWatch;
pub use reason::StopReason;
pub use recording::{ReplayStart, RunRecording};

/// The active job.
enum Job {
    Run {
        id: i64,
        path_id: i64,
        run: Box<Run>,
        first_seq: u32,
        lost_at_start: u64,
        degraded: bool,
        motion: Box<motion::MotionCheck>,
        last_pose: Pose,
        /// The smallest cross-track error seen in this run, mm.
        closest_mm: f64,
        stall: motion::StallWatch,
    },
    Calibration {
        cal: Box<Calibrator>,
        first_seq: u32,
    },
    Doctor {
        bringup: Box<BringUp>,
        first_seq: u32,
        /// The robot comes back here (each wheel forward then back, one
        /// full turn), while dead reckoning with a possibly wrong
        /// description does not: restored at the end.
        start_pose: Pose,
    },
    /// Driving by hand ([`teleop`]).
    Teleop(Box<teleop_job::TeleopJob>),
}

/// The supervisor.
pub struct Supervisor {
    cfg: SupervisorConfig,
    session: Session,
    link: LinkWatch,
    job: Option<Job>,
    cal_job: Option<CalJob>,
    doctor_job: Option<DoctorJob>,
    last_run: Option<RunStatus>,
    /// How the last teleop session ended.
    last_teleop: Option<String>,
    linearizer: (String, Linearizer),
    estop: bool,
    shutting_down: bool,
    idle_confirmed: bool,
    mouse_timeout: [bool; 2],
    /// The storage's last write failed, and why (cleared when one succeeds).
    storage_fault: Option<String>,
    pwm: [i16; 4],
    last_tick: Option<RunTick>,
    scratch: Vec<session::Event>,
    /// The shadow twin, when a model of the robot was handed in.
    shadow: Option<shadow::Shadow>,
}

impl Supervisor {
    /// A supervisor with no port yet, using `linearizer` (name, curves).
    pub fn new(cfg: SupervisorConfig, linearizer: (String, Linearizer)) -> Self {
        let linearizer = (linearizer.0, linearizer.1.capped(cfg.robot.v_max_mm_s));
        Self {
            session: Session::new(Self::localizer_for(&cfg)),
            cfg,
            link: LinkWatch::default(),
            job: None,
            cal_job: None,
            doctor_job: None,
            last_run: None,
            last_teleop: None,
            linearizer,
            estop: false,
            shutting_down: false,
            idle_confirmed: false,
            mouse_timeout: [false; 2],
            storage_fault: None,
            pwm: [0; 4],
            last_tick: None,
            scratch: Vec::with_capacity(16),
            shadow: None,
        }
    }

    /// The model the shadow twin steps beside every run (the twin fitted
    /// from the active calibration), or none.
    pub fn set_model(&mut self, model: Option<Box<dyn crate::control::model::RobotModel>>) {
        self.shadow = model.map(shadow::Shadow::new);
    }

    fn localizer_for(cfg: &SupervisorConfig) -> LocalizerConfig {
        cfg.localizer.with_robot(&cfg.robot)
    }

    pub(crate) fn localizer_config(&self) -> LocalizerConfig {
        Self::localizer_for(&self.cfg)
    }

    /// The robot description in use.
    pub fn robot(&self) -> &RobotDescription {
        &self.cfg.robot
    }

    /// The link phase.
    pub fn phase(&self) -> LinkPhase {
        self.link.phase
    }

    /// The protocol session (localization, counters).
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// The estimated pose.
    pub fn pose(&self) -> Pose {
        self.session.pose()
    }

    /// The active linearizer.
    pub fn linearizer(&self) -> &(String, Linearizer) {
        &self.linearizer
    }

    /// Whether a run or calibration is active.
    pub fn busy(&self) -> bool {
        self.job.is_some()
    }

    /// The bring-up's state, if one ran.
    pub fn doctor_job(&self) -> Option<&DoctorJob> {
        self.doctor_job.as_ref()
    }

    /// The calibration procedure's state, if one ran.
    pub fn calibration_job(&self) -> Option<&CalJob> {
        self.cal_job.as_ref()
    }

    /// After [`Command::Shutdown`]: a sample has confirmed the motors idle.
    pub fn idle_confirmed(&self) -> bool {
        self.idle_confirmed
    }

    /// Handles one event at host time `now_s`.
    pub fn on_event(&mut self, now_s: f64, event: Event<'_>) -> Actions {
        let mut out = Actions::default();
        match event {
            Event::PortOpened => {
                self.link.enter(LinkPhase::Handshaking);
                self.hello(now_s, &mut out);
            }
            Event::PortClosed(why) => {
                self.session.forget_link();
                // Nothing can be sent any more: the stop below is for the record.
                if self.link.phase != LinkPhase::Disconnected {
                    tracing::warn!("robot link lost: {why}; reopening the port");
                }
                self.link.enter(LinkPhase::Disconnected);
                self.halt(StopReason::LinkLost(why), &mut out);
            }
            Event::Bytes(bytes) => self.on_bytes(now_s, bytes, &mut out),
            Event::Command(c) => {
                let answer = self.command(now_s, c, &mut out);
                out.answer = Some(answer);
            }
            Event::Storage(fault) => {
                if let Some(why) = &fault
                    && matches!(self.job, Some(Job::Run { .. }))
                {
                    self.halt(StopReason::Storage(why.clone()), &mut out);
                }
                self.storage_fault = fault;
            }
        }
        out
    }

    /// One control tick at host time `now_s`: keep the link, drive the job,
    /// publish the telemetry.
    pub fn tick(&mut self, now_s: f64) -> Actions {
        let mut out = Actions::default();
        let on_time = self.link.tick(now_s, self.cfg.period_s);
        if self.link.hello_due(now_s) {
            self.hello(now_s, &mut out);
        }
        if self.link.phase == LinkPhase::Ready {
            let age = self.session.sample_age_s(now_s).unwrap_or(f64::INFINITY);
            if self.link.judge_stale(age, self.cfg.stale_after_s, on_time) {
                self.link.enter(LinkPhase::Stale);
                self.link.stale_since_s = Some(now_s - age.min(now_s));
                let ms = age.is_finite().then_some(age * 1e3);
                tracing::warn!(
                    "robot link stale: no sample for {} (limit {:.0} ms); waiting for samples",
                    ms.map_or("ever".into(), |ms| format!("{ms:.0} ms")),
                    self.cfg.stale_after_s * 1e3
                );
                self.halt(StopReason::LinkStale(ms), &mut out);
            }
        }
        if let Some(s) = &mut self.shadow {
            let run = match (&self.job, self.last_tick) {
                (Some(Job::Run { id, .. }), k) => Some((*id, k.map_or(0.0, |k| k.t_s))),
                _ => None,
            };
            s.tick(now_s, run, self.pwm, self.cfg.period_s, self.session.pose());
        }
        self.last_tick = None;
        if self.estop || self.shutting_down {
            // Repeated every tick: a lost `Stop` frame must not leave a motor on.
            self.stop_motors(&mut out);
        } else if self.link.phase == LinkPhase::Ready {
            self.drive(now_s, &mut out);
        }
        let tick = self.tick_now(now_s);
        if tick.run_id.is_some() {
            out.store.push(Record::Telemetry(tick));
        }
        out.telemetry = Some(tick);
        out
    }

    fn hello(&mut self, now_s: f64, out: &mut Actions) {
        out.send.push(self.session.hello());
        self.link.last_hello_s = Some(now_s);
    }

    /// The one path that sends `Stop`.
    fn stop_motors(&mut self, out: &mut Actions) {
        if self.link.phase != LinkPhase::Disconnected && !out.stops() {
            out.send.push(HostMsg::Stop);
        }
        self.pwm = [0; 4];
    }

    /// Anything that makes driving unsafe or unwanted: motors stopped, the
    /// job (if any) ended with `reason`.
    fn halt(&mut self, reason: StopReason, out: &mut Actions) {
        if self.job.is_some() {
            tracing::warn!(reason = %reason, "motors stopped");
        }
        self.stop_motors(out);
        self.end_job(Some(reason), out);
    }
}
