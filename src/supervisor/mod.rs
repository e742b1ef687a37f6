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

pub mod link;
pub mod motion;
pub mod reason;
pub mod recording;
pub mod status;

mod jobs;
mod replaying;
#[cfg(test)]
mod tests;

use std::sync::Arc;

use firmware_proto::{FaultCode, Flags, HostMsg, PROTOCOL_VERSION, Sample};

use crate::calibrate::procedure::{CalibrationConfig, Calibrator};
use crate::calibrate::step::StepRecord;
use crate::control::bounds::SettingError;
use crate::control::linearizer::Linearizer;
use crate::control::localization::LocalizerConfig;
use crate::control::metrics::TrackingMetrics;
use crate::control::path::Path;
use crate::control::run::{Run, RunConfig, RunState, RunTick};
use crate::doctor::{BringUp, DoctorConfig};
use crate::geometry::Pose;
use crate::robot::RobotDescription;
use crate::session::{self, Session};
use crate::status::{
    CalJob, CalibrationStatus, DoctorStatus, JobState, LinkStatus, LoopTiming, MiceStatus, MouseStatus,
    PortStatus, RunStatus, Status, Tuning,
};
use crate::telemetry::Tick;
pub use link::LinkPhase;
use link::LinkWatch;
pub use reason::StopReason;
pub use recording::{ReplayStart, RunRecording};
pub use status::DoctorJob;

/// The MCU watchdog the supervisor asks for: six lost 15 ms commands in a
/// row (the firmware's own boot default).
pub const WATCHDOG_MS: u16 = firmware_proto::mcu::DEFAULT_WATCHDOG_MS;
/// The sample period it asks for (the paper's 5 ms mice; the firmware's boot default).
pub const SAMPLE_PERIOD_US: u32 = firmware_proto::mcu::DEFAULT_SAMPLE_PERIOD_US;
/// The control period, ms (the paper's 15 ms).
pub const CONTROL_PERIOD_MS: f64 = 15.0;
/// No sample for this long while the link is ready is a fault, ms: as long
/// as the MCU's own watchdog waits for a command before it stops the
/// motors, so the host calls the link stale no later than the robot acts,
/// and a host that delivers bytes late under load (tens of ms, measured)
/// does not lose the link for it.
pub const STALE_AFTER_MS: f64 = WATCHDOG_MS as f64;

/// Static configuration.
#[derive(Debug, Clone)]
pub struct SupervisorConfig {
    /// Nominal control period, s (ticks far from it count as late).
    pub period_s: f64,
    /// No sample for this long while the link is ready is a fault, s.
    pub stale_after_s: f64,
    /// The robot: geometry, wiring, mice, limits.
    pub robot: RobotDescription,
    /// Localization's tuning (its mouse spacing and mountings come from `robot`).
    pub localizer: LocalizerConfig,
    /// A run whose cross-track error grows this far beyond its closest
    /// approach to the path is stopped as diverging, mm.
    pub abort_error_mm: f64,
    /// Largest change of a wheel's PWM from one tick to the next while a
    /// run drives: a reversal at full duty (510) takes 8 ticks (120 ms) at
    /// the default 64, however a controller or calibration behaves.
    pub max_pwm_step: u16,
    /// A run is stopped when this many samples in a row are lost (their
    /// motion is bridged by the counters, but not its shape): 20 = 100 ms.
    pub max_gap_samples: u32,
    /// Localization counts as *degraded* above this fraction of samples
    /// lost over the last second.
    pub degraded_loss: f64,
    /// Hand each run's start and every sample over as
    /// [`Record::RunStarted`] and [`Record::Sample`] (for the daemon's
    /// recorder); the lockstep harness has no use for them.
    pub record_samples: bool,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            period_s: CONTROL_PERIOD_MS / 1e3,
            stale_after_s: STALE_AFTER_MS / 1e3,
            robot: RobotDescription::default(),
            localizer: LocalizerConfig::default(),
            abort_error_mm: 50.0,
            max_pwm_step: DEFAULT_MAX_PWM_STEP,
            max_gap_samples: 20,
            degraded_loss: 0.10,
            record_samples: false,
        }
    }
}

/// Default of [`SupervisorConfig::max_pwm_step`].
pub const DEFAULT_MAX_PWM_STEP: u16 = 64;

/// `want`, moved from `last` by at most `step` per wheel.
pub fn slew(last: [i16; 4], want: [i16; 4], step: u16) -> [i16; 4] {
    let s = step.min(510) as i16;
    std::array::from_fn(|i| last[i] + (want[i] - last[i]).clamp(-s, s))
}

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

/// A run to start (already stored under `id`).
#[derive(Debug, Clone)]
pub struct RunStart {
    /// Run id.
    pub id: i64,
    /// Path id.
    pub path_id: i64,
    /// The path.
    pub path: Arc<Path>,
    /// How to drive it.
    pub cfg: RunConfig,
}

/// Requests from users.
#[derive(Debug)]
pub enum Command {
    /// Start a run.
    StartRun(Box<RunStart>),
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
    /// Use another robot description from now on (refused while a job runs).
    SetRobot(Box<RobotDescription>),
    /// Start the bring-up (the motion test that checks the wiring).
    StartDoctor(DoctorConfig),
    /// The user turned the robot one full turn by hand (`true`), or skips
    /// that step (`false`).
    DoctorHandTurn(bool),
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
    RunEnded {
        /// Run id.
        id: i64,
        /// Final state.
        state: RunState,
        /// Why, unless completed.
        reason: Option<String>,
        /// Final metrics (estimated pose).
        metrics: TrackingMetrics,
        /// Samples lost during the run (bridged by the counters).
        samples_lost: u64,
        /// Localization was degraded at some point of the run.
        degraded: bool,
    },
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
}

/// What one sample says is wrong for a job whose first command was
/// `first_seq` — the first reason the supervisor stops the job for, in
/// the order it judges them. `mice_matter` is false for the bring-up,
/// which reports a silent mouse as a finding instead.
fn sample_fault(
    s: &Sample,
    gap: u32,
    max_gap_samples: u32,
    first_seq: u32,
    mice_matter: bool,
) -> Option<StopReason> {
    if let Some(m) = (0..2).find(|&m| mice_matter && s.flags.contains(Flags::mouse_timeout(m))) {
        return Some(StopReason::MouseTimeout(m));
    }
    if gap > max_gap_samples {
        return Some(localization_gap(gap));
    }
    // The flag persists until a SetPwm re-arms the watchdog: only a trip
    // after this job's first command counts.
    if s.flags.contains(Flags::WATCHDOG_TRIPPED) && s.applied_cmd_seq.wrapping_sub(first_seq) < u32::MAX / 2 {
        return Some(StopReason::WatchdogTripped);
    }
    None
}

/// `gap` samples lost in a row, with the time they cover.
fn localization_gap(gap: u32) -> StopReason {
    StopReason::LocalizationGap(gap, gap as f64 * SAMPLE_PERIOD_US as f64 * 1e-3)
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
            linearizer,
            estop: false,
            shutting_down: false,
            idle_confirmed: false,
            mouse_timeout: [false; 2],
            storage_fault: None,
            pwm: [0; 4],
            last_tick: None,
            scratch: Vec::with_capacity(16),
        }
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
        self.last_tick = None;
        if self.estop || self.shutting_down {
            // Repeated every tick: a lost `Stop` frame must not leave a motor on.
            self.stop_motors(&mut out);
        } else if self.link.phase == LinkPhase::Ready {
            self.drive(&mut out);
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

    fn on_bytes(&mut self, now_s: f64, bytes: &[u8], out: &mut Actions) {
        let mut events = std::mem::take(&mut self.scratch);
        self.session.on_bytes(bytes, now_s, &mut events);
        for e in events.drain(..) {
            match e {
                session::Event::HelloReply(r) => self.on_hello_reply(r, out),
                session::Event::Sample(s) => self.on_sample(now_s, &s, out),
                session::Event::McuFault { code: FaultCode::WatchdogTripped, .. } if self.job.is_some() => {
                    self.halt(StopReason::WatchdogTripped, out);
                }
                session::Event::McuFault { code, detail } => tracing::warn!(?code, detail, "robot fault"),
                session::Event::Configured { watchdog_ms, sample_period_us } => {
                    tracing::info!(watchdog_ms, sample_period_us, "robot configured");
                }
                session::Event::Pong(_) => {}
            }
        }
        self.scratch = events;
        // The bring-up is there to find out why the mice disagree.
        if self.session.localizer().mouse_fault()
            && matches!(self.job, Some(Job::Run { .. } | Job::Calibration { .. }))
        {
            self.halt(StopReason::MiceDisagree, out);
        }
    }

    fn on_hello_reply(&mut self, r: firmware_proto::HelloReply, out: &mut Actions) {
        if !matches!(self.link.phase, LinkPhase::Handshaking | LinkPhase::Mismatch) {
            return; // a late reply to a repeated Hello
        }
        if r.protocol_version != PROTOCOL_VERSION {
            if self.link.phase != LinkPhase::Mismatch {
                tracing::error!(
                    robot = r.protocol_version,
                    ours = PROTOCOL_VERSION,
                    "protocol version mismatch: the robot speaks version {}, this daemon version {}; \
                     nothing will be driven until the firmware or the daemon is updated",
                    r.protocol_version,
                    PROTOCOL_VERSION
                );
            }
            self.link.enter(LinkPhase::Mismatch);
            self.link.robot_version = Some(r.protocol_version);
            return;
        }
        self.link.enter(LinkPhase::Ready);
        self.link.handshakes += 1;
        self.session.localizer_mut().set_um_per_count(r.um_per_count as f64);
        let [a, b, c] = r.firmware_version;
        tracing::info!(
            "robot ready: firmware {a}.{b}.{c}, {} µm per count (handshake {})",
            r.um_per_count,
            self.link.handshakes
        );
        // Whatever the firmware booted with, run with the settings the stale
        // check and the tests assume.
        if (r.watchdog_ms, r.sample_period_us) != (WATCHDOG_MS, SAMPLE_PERIOD_US) {
            out.send
                .push(HostMsg::Configure { watchdog_ms: WATCHDOG_MS, sample_period_us: SAMPLE_PERIOD_US });
        }
    }

    fn on_sample(&mut self, now_s: f64, s: &Sample, out: &mut Actions) {
        if let Some(Job::Run { id, .. }) = &self.job
            && self.cfg.record_samples
        {
            out.store.push(Record::Sample { run_id: *id, sample: *s });
        }
        if self.shutting_down && s.flags.contains(Flags::MOTORS_IDLE) {
            self.idle_confirmed = true;
        }
        match self.link.phase {
            LinkPhase::Stale => self.resume(now_s, s, out),
            LinkPhase::Ready if s.flags.contains(Flags::RESET) => {
                tracing::warn!("the robot's MCU reset (it boots with the motors off); handshaking again");
                self.link.enter(LinkPhase::Handshaking);
                self.halt(StopReason::McuReset, out);
                self.hello(now_s, out);
                return;
            }
            _ => {}
        }
        for m in 0..2 {
            let timed_out = s.flags.contains(Flags::mouse_timeout(m));
            if timed_out && !self.mouse_timeout[m] {
                tracing::warn!(mouse = m + 1, "mouse stopped reporting");
            }
            self.mouse_timeout[m] = timed_out;
        }
        if let Some(Job::Run { degraded, .. }) = &mut self.job {
            *degraded |= self.session.loss_fraction() > self.cfg.degraded_loss;
        }
        let gap = self.session.last_gap();
        let judged = match &self.job {
            Some(Job::Run { first_seq, .. } | Job::Calibration { first_seq, .. }) => Some((*first_seq, true)),
            // The bring-up reports a silent mouse as a finding.
            Some(Job::Doctor { first_seq, .. }) => Some((*first_seq, false)),
            None => None,
        };
        if let Some((first_seq, mice_matter)) = judged
            && let Some(reason) = sample_fault(s, gap, self.cfg.max_gap_samples, first_seq, mice_matter)
        {
            self.halt(reason, out);
        }
        self.outage_while_ready(now_s, gap, out);
    }

    /// A sample that ends a gap longer than a job may bridge, arriving
    /// while the link is ready: the line was out (cut, unplugged, a
    /// reflash) and the stale check did not see it — the loop was late
    /// while the robot was silent, or late bytes made the link ready again
    /// before the outage showed. An outage means a new handshake, whether
    /// or not the stale check saw it.
    fn outage_while_ready(&mut self, now_s: f64, gap: u32, out: &mut Actions) {
        if self.link.phase != LinkPhase::Ready || !self.session.continued() || gap <= self.cfg.max_gap_samples
        {
            return;
        }
        let reason = localization_gap(gap);
        tracing::warn!("{reason}: the link was out; handshaking again");
        self.link.enter(LinkPhase::Handshaking);
        self.halt(reason, out);
        self.hello(now_s, out);
    }

    /// Samples arrived again after the link was called stale.
    ///
    /// If the next one continues the sequence with none missing, the robot
    /// never stopped and nothing was lost: its bytes were late. That is
    /// what a loaded host does — the kernel moves serial bytes to the
    /// reader in a worker thread (a pty's and a USB adapter's alike) and,
    /// with every core busy, that worker can wait tens of milliseconds
    /// (measured: 66 ms with two busy loops on two cores). The session is
    /// intact, so the link is ready again at once, without a new
    /// handshake. Samples missing (a cut line) or a new sequence (a reboot)
    /// mean an outage: handshake again.
    fn resume(&mut self, now_s: f64, s: &Sample, out: &mut Actions) {
        let silent_ms = self.link.stale_since_s.take().map_or(0.0, |t| (now_s - t) * 1e3);
        let lost = self.session.last_gap();
        if self.session.continued() && lost == 0 && !s.flags.contains(Flags::RESET) {
            tracing::info!(
                "robot link back after {silent_ms:.0} ms without samples, none lost: the robot kept running \
                 and its bytes arrived late (a busy host?)"
            );
            self.link.enter(LinkPhase::Ready);
            self.link.late_deliveries += 1;
        } else {
            let why = if self.session.continued() {
                format!("{lost} samples lost")
            } else {
                "a new session".into()
            };
            tracing::info!("robot link back after {silent_ms:.0} ms ({why}); handshaking again");
            self.link.enter(LinkPhase::Handshaking);
            self.hello(now_s, out);
        }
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

    /// The published state ([`Status`]), with the two parts only the
    /// loop's I/O knows: the port's counters and the loop's timing.
    pub fn status(&self, port: &PortStatus, control_loop: LoopTiming) -> Status {
        let stats = self.session.stats();
        let sample = self.session.last_sample();
        let loc = self.session.localizer();
        let counts = self.session.mouse_counts();
        let mouse = |m: usize| MouseStatus {
            counts_x: counts[m][0],
            counts_y: counts[m][1],
            timeout: self.mouse_timeout[m],
        };
        Status {
            link: LinkStatus {
                state: self.link.phase,
                port: port.port.clone(),
                handshakes: self.link.handshakes,
                reconnects: self.link.handshakes.saturating_sub(1).max(port.reopens),
                late_deliveries: self.link.late_deliveries,
                frames_ok: stats.decoder.frames_ok,
                frames_bad: stats.decoder.frames_bad(),
                bytes_in: port.bytes_in,
                bytes_out: port.bytes_out,
                samples: stats.samples,
                samples_lost: stats.samples_lost,
                writes_dropped: port.writes_dropped,
                loss_fraction: self.session.loss_fraction(),
                degraded: self.degraded(),
                last_error: port.last_error.clone(),
                battery_mv: sample.map(|s| s.battery_mv),
                firmware: self.session.hello_reply().map(|h| {
                    let [a, b, c] = h.firmware_version;
                    format!("{a}.{b}.{c}")
                }),
                robot_protocol: self.link.robot_version,
            },
            control_loop,
            pose: self.session.pose().into(),
            mice: MiceStatus {
                residual_mm: loc.residual_mm(),
                disagree: loc.mouse_fault(),
                um_per_count: loc.config().um_per_count,
                mouse1: mouse(0),
                mouse2: mouse(1),
            },
            run: self.run_status(),
            calibration: CalibrationStatus {
                name: self.linearizer.0.clone(),
                v_max_mm_s: self.linearizer.1.v_max_mm_s(),
                job: self.cal_job.clone(),
            },
            doctor: self.doctor_status(),
            estop: self.estop,
            faults: self.faults(),
        }
    }

    /// The bring-up in brief.
    fn doctor_status(&self) -> DoctorStatus {
        let at = |state| DoctorStatus { state, stage: None, faults: None, reason: None };
        match &self.doctor_job {
            None => at(JobState::Idle),
            Some(DoctorJob::Running { stage }) => {
                DoctorStatus { stage: Some(stage.label()), ..at(JobState::Running) }
            }
            Some(DoctorJob::Done { diagnosis }) => {
                let faults =
                    diagnosis.findings.iter().filter(|f| f.severity == crate::doctor::Severity::Fault);
                DoctorStatus { faults: Some(faults.count() as u32), ..at(JobState::Done) }
            }
            Some(DoctorJob::Failed { reason }) => {
                DoctorStatus { reason: Some(reason.clone()), ..at(JobState::Failed) }
            }
        }
    }

    /// The running run's path.
    pub fn run_path(&self) -> Option<&Arc<Path>> {
        match &self.job {
            Some(Job::Run { run, .. }) => Some(run.path()),
            _ => None,
        }
    }

    /// The PWM commanded now, wheel 1 first (0 after any stop).
    pub fn pwm(&self) -> [i16; 4] {
        self.pwm
    }

    /// Whether localization is degraded: too many samples lost lately.
    pub fn degraded(&self) -> bool {
        self.session.loss_fraction() > self.cfg.degraded_loss
    }

    /// Every fault that keeps a job from starting, in words.
    pub fn faults(&self) -> Vec<String> {
        let mut f = Vec::new();
        if self.link.phase != LinkPhase::Ready {
            f.push(format!("the robot link is {}", self.link.phase.name()));
        }
        if self.estop {
            f.push("the e-stop is latched".into());
        }
        for m in 0..2 {
            if self.mouse_timeout[m] {
                f.push(format!("mouse {} is not reporting", m + 1));
            }
        }
        if self.session.localizer().mouse_fault() {
            f.push("the two mice disagree (one lifted or slipping)".into());
        }
        if let Some(why) = &self.storage_fault {
            f.push(format!("storage: {why}"));
        }
        f
    }
}
