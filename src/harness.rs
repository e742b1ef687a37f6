//! The lockstep harness: the twin and the supervisor in one thread, on twin
//! time, as fast as the CPU allows. Deterministic for a given seed.
//!
//! This is how tests, calibration and the benchmarks drive the robot. It is
//! the daemon's control loop with the I/O taken out: the same
//! [`Supervisor`] (so the same fault policy, handshake and job handling),
//! ticked every 15 ms, fed the bytes the twin's firmware core sends over a
//! simulated UART as they arrive.

use firmware_proto::HostMsg;

use crate::calibrate::file::CalibrationFile;
use crate::calibrate::procedure::{CalibrationConfig, Progress};
use crate::calibrate::step::StepRecord;
use crate::calibrate::{CalibrateError, build_file};
use crate::control::linearizer::Linearizer;
use crate::doctor::{DoctorConfig, DoctorJob, Stage};
use crate::geometry::Pose;
use crate::session::encode_into;
use crate::sim::{FaultKind, Truth, Twin, TwinConfig};
use crate::supervisor::{
    Actions, Command, Event, Record, Refused, RunEnded, RunStart, Supervisor, SupervisorConfig,
};
use crate::telemetry::{LinkPhase, Tick};

/// How far [`Harness::doctor`] pushes the twin in the measured push, mm:
/// a ruler's length.
pub const HAND_PUSH_MM: f64 = 300.0;

/// One control tick of a run as the harness saw it.
#[derive(Debug, Clone, Copy)]
pub struct TickRecord {
    /// What the supervisor stored for the tick (decided on the estimate;
    /// the run's fields are there).
    pub tick: Tick,
    /// Ground truth at that instant.
    pub truth: Truth,
    /// The true pose when the MCU stamped the latest sample the estimate
    /// is made from (the estimate's own instant).
    pub truth_at_sample: Option<Pose>,
}

/// Why the harness could not do what was asked.
#[derive(Debug, thiserror::Error)]
pub enum HarnessError {
    /// No handshake within the deadline.
    #[error("the twin did not complete the handshake within {0} ms")]
    NoHandshake(u64),
    /// The supervisor refused.
    #[error(transparent)]
    Refused(#[from] Refused),
    /// A job did not end within the time allowed.
    #[error("the job did not end within {0} s of twin time")]
    Timeout(f64),
    /// The calibration's steps did not make a calibration file.
    #[error(transparent)]
    Calibration(#[from] CalibrateError),
}

/// Runs the calibration procedure on a lockstep twin, through the daemon's
/// supervisor, and fits its file; `progress` is called after each step.
pub fn calibrate_twin(
    twin: TwinConfig,
    cfg: CalibrationConfig,
    active: Linearizer,
    progress: impl FnMut(&Progress),
) -> Result<CalibrationFile, HarnessError> {
    let name = format!("twin seed {}", twin.seed);
    let mut h = Harness::with_defaults(twin, active)?;
    let (records, stopped) = h.calibrate(cfg, progress)?;
    Ok(build_file(&name, records, stopped.is_none())?)
}

/// A twin under a supervisor.
pub struct Harness {
    /// The simulated robot (ground truth, fault injection).
    pub twin: Twin,
    sup: Supervisor,
    rx: Vec<u8>,
    tx: Vec<u8>,
    next_tick_us: u64,
    /// The supervisor's control period, µs: the ticks come this often.
    period_us: u64,
}

impl Harness {
    /// Boots a twin, opens the "port" and completes the handshake; the pose
    /// is reset to the origin.
    pub fn new(
        twin: TwinConfig,
        cfg: SupervisorConfig,
        linearizer: Linearizer,
    ) -> Result<Self, HarnessError> {
        let period_us = (cfg.period_s * 1e6).round().max(1.0) as u64;
        let mut h = Self {
            twin: Twin::new(twin),
            sup: Supervisor::new(cfg, ("harness".into(), linearizer)),
            rx: Vec::with_capacity(512),
            tx: Vec::with_capacity(64),
            next_tick_us: period_us,
            period_us,
        };
        let a = h.sup.on_event(0.0, Event::PortOpened);
        h.apply(&a);
        // Long enough for a few repeated Hellos on a noisy line.
        let deadline_us = 2_000_000;
        while h.sup.phase() != LinkPhase::Ready {
            if h.twin.time_us() > deadline_us {
                return Err(HarnessError::NoHandshake(deadline_us / 1000));
            }
            h.step();
        }
        h.command(Command::ResetPose(Pose::ORIGIN))?;
        Ok(h)
    }

    /// A harness on the twin `twin` with the daemon's defaults.
    pub fn with_defaults(twin: TwinConfig, linearizer: Linearizer) -> Result<Self, HarnessError> {
        let cfg = SupervisorConfig { robot: twin.robot.clone(), ..SupervisorConfig::default() };
        Self::new(twin, cfg, linearizer)
    }

    /// Twin time, s.
    pub fn time_s(&self) -> f64 {
        self.twin.time_us() as f64 * 1e-6
    }

    /// The twin's ground truth now.
    pub fn truth(&self) -> crate::sim::Truth {
        self.twin.truth()
    }

    /// The supervisor.
    pub fn supervisor(&self) -> &Supervisor {
        &self.sup
    }

    fn apply(&mut self, a: &Actions) {
        for m in &a.send {
            self.send(m);
        }
    }

    fn send(&mut self, msg: &HostMsg) {
        self.tx.clear();
        encode_into(msg, &mut self.tx);
        self.twin.host_send(&self.tx);
    }

    /// One physics step; bytes that reached the host go to the supervisor,
    /// and a control tick runs when one is due. Returns the tick's actions
    /// (empty between ticks) after carrying them out.
    pub fn step(&mut self) -> Actions {
        self.twin.step();
        self.rx.clear();
        self.twin.host_recv(&mut self.rx);
        let now = self.time_s();
        let mut out = Actions::default();
        if !self.rx.is_empty() {
            let rx = std::mem::take(&mut self.rx);
            let a = self.sup.on_event(now, Event::Bytes(&rx));
            self.rx = rx;
            self.apply(&a);
            out.store.extend(a.store);
        }
        if self.twin.time_us() >= self.next_tick_us {
            self.next_tick_us += self.period_us;
            let a = self.sup.tick(now);
            self.apply(&a);
            out.send = a.send;
            out.store.extend(a.store);
            out.telemetry = a.telemetry;
        }
        out
    }

    /// Steps for `duration_us` of twin time; returns everything stored.
    pub fn run_for_us(&mut self, duration_us: u64) -> Vec<Record> {
        let end = self.twin.time_us() + duration_us;
        let mut stored = Vec::new();
        while self.twin.time_us() < end {
            stored.extend(self.step().store);
        }
        stored
    }

    /// Sends a command now and carries out what it asks.
    pub fn command(&mut self, c: Command) -> Result<(), Refused> {
        let now = self.time_s();
        let a = self.sup.on_event(now, Event::Command(c));
        self.apply(&a);
        a.answer.unwrap_or(Ok(()))
    }

    /// Injects a twin fault now.
    pub fn inject(&mut self, kind: FaultKind, duration_s: f64) {
        self.twin.inject(kind, duration_s);
    }

    /// Starts `run` and steps until it ends (or `limit_s` of twin time
    /// passes); `observe` sees every tick of the run.
    pub fn run(
        &mut self,
        run: RunStart,
        limit_s: f64,
        mut observe: impl FnMut(&TickRecord),
    ) -> Result<RunEnded, HarnessError> {
        let id = run.id;
        self.command(Command::StartRun(Box::new(run)))?;
        let end_us = self.twin.time_us() + (limit_s * 1e6) as u64;
        while self.twin.time_us() < end_us {
            let a = self.step();
            for r in a.store {
                match r {
                    Record::Telemetry(tick) if tick.run_id == Some(id) => {
                        let at = self.sup.session().last_sample().map(|s| s.t_us as u64);
                        let truth_at_sample = at.and_then(|t| self.twin.pose_at(t));
                        observe(&TickRecord { tick, truth: self.twin.truth(), truth_at_sample });
                    }
                    Record::RunEnded(end) if end.id == id => {
                        // One more period for the Stop to reach the motors.
                        self.run_for_us(self.period_us);
                        return Ok(end);
                    }
                    _ => {}
                }
            }
        }
        Err(HarnessError::Timeout(limit_s))
    }

    /// Runs the bring-up to its end. When it asks for the hand turn, the
    /// twin is turned one full turn over `hand_s` (as a person would); when
    /// it asks for the measured push, it is pushed [`HAND_PUSH_MM`] straight
    /// ahead over `hand_s`. With `None` both steps are skipped.
    pub fn doctor(&mut self, cfg: DoctorConfig, hand_s: Option<f64>) -> Result<DoctorJob, HarnessError> {
        let limit_s = cfg.motion_duration_s() + 2.0 * (hand_s.unwrap_or(0.0) + 0.3) + 10.0;
        self.command(Command::StartDoctor(cfg))?;
        let end_us = self.twin.time_us() + (limit_s * 1e6) as u64;
        let (mut turned, mut pushed) = (false, false);
        while self.twin.time_us() < end_us {
            self.step();
            match self.sup.doctor_job() {
                Some(DoctorJob::Running { stage: Stage::HandTurn { .. } }) if !turned => {
                    turned = true;
                    if let Some(s) = hand_s {
                        self.inject(FaultKind::HandTurn { turns: 1.0 }, s);
                        // A moment after the turn ends, the user says so.
                        self.run_for_us(((s + 0.3) * 1e6) as u64);
                    }
                    self.command(Command::DoctorHandTurn(hand_s.is_some()))?;
                }
                Some(DoctorJob::Running { stage: Stage::HandPush { .. } }) if !pushed => {
                    pushed = true;
                    if let Some(s) = hand_s {
                        self.inject(FaultKind::HandPush { forward_mm: HAND_PUSH_MM }, s);
                        self.run_for_us(((s + 0.3) * 1e6) as u64);
                    }
                    self.command(Command::DoctorHandPush(hand_s.map(|_| HAND_PUSH_MM)))?;
                }
                Some(DoctorJob::Running { .. }) => {}
                Some(done) => return Ok(done.clone()),
                None => {}
            }
        }
        Err(HarnessError::Timeout(limit_s))
    }

    /// Runs the calibration procedure to its end; `progress` is called
    /// after each step. Returns the steps and why it stopped early, if it did.
    pub fn calibrate(
        &mut self,
        cfg: CalibrationConfig,
        mut progress: impl FnMut(&Progress),
    ) -> Result<(Vec<StepRecord>, Option<String>), HarnessError> {
        let limit_s = cfg.estimated_duration_s() * 5.0 + 60.0;
        self.command(Command::StartCalibration(cfg))?;
        let end_us = self.twin.time_us() + (limit_s * 1e6) as u64;
        let mut done = usize::MAX;
        while self.twin.time_us() < end_us {
            for r in self.step().store {
                if let Record::CalibrationEnded { records, stopped_because, .. } = r {
                    self.run_for_us(self.period_us);
                    return Ok((records, stopped_because));
                }
            }
            if let Some(p) = self.sup.calibration_job().and_then(|j| j.progress.as_ref())
                && p.steps_done != done
            {
                done = p.steps_done;
                progress(p);
            }
        }
        Err(HarnessError::Timeout(limit_s))
    }
}
