//! Lockstep: the twin and the host session in one thread, on twin time, as
//! fast as the CPU allows. Deterministic for a given seed.
//!
//! This is how tests, calibration and benchmarks drive the robot: the same
//! session, run and linearizer code as the daemon, the same firmware core as
//! the robot, bytes crossing a simulated UART in between.

use firmware_proto::HostMsg;

use super::config::TwinConfig;
use super::twin::{Truth, Twin};
use crate::control::linearizer::Linearizer;
use crate::control::localization::LocalizerConfig;
use crate::control::run::{Outcome, Run, RunTick};
use crate::geometry::Pose;
use crate::session::{Event, Phase, Session, encode_into};

/// Control period of the daemon, µs (15 ms, the paper's).
pub const CONTROL_PERIOD_US: u64 = 15_000;

/// One control tick as recorded by a lockstep run.
#[derive(Debug, Clone, Copy)]
pub struct TickRecord {
    /// What the run decided.
    pub tick: RunTick,
    /// The estimated pose it decided on.
    pub est: Pose,
    /// Ground truth at that instant.
    pub truth: Truth,
}

/// Why a lockstep session could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum LockstepError {
    /// No handshake reply within the deadline.
    #[error("the twin did not answer the handshake within {0} ms")]
    NoHandshake(u64),
}

/// A twin with a host session attached.
pub struct Lockstep {
    /// The simulated robot.
    pub twin: Twin,
    /// The host side.
    pub session: Session,
    /// Every event seen, drained by [`Lockstep::take_events`].
    events: Vec<Event>,
    rx: Vec<u8>,
    tx: Vec<u8>,
}

impl Lockstep {
    /// Boots a twin and completes the handshake.
    pub fn new(cfg: TwinConfig) -> Result<Self, LockstepError> {
        let localizer = LocalizerConfig { mouse_spacing_mm: cfg.mouse_spacing_mm, ..Default::default() };
        let mut ls = Self {
            twin: Twin::new(cfg),
            session: Session::new(localizer),
            events: Vec::new(),
            rx: Vec::with_capacity(512),
            tx: Vec::with_capacity(64),
        };
        let hello = ls.session.hello();
        ls.send(&hello);
        for _ in 0..200 {
            ls.step();
            if ls.session.phase() == Phase::Ready {
                ls.session.localizer_mut().reset(Pose::ORIGIN);
                ls.events.clear();
                return Ok(ls);
            }
        }
        Err(LockstepError::NoHandshake(200))
    }

    /// Twin time, s.
    pub fn time_s(&self) -> f64 {
        self.twin.time_us() as f64 * 1e-6
    }

    /// Sends a message to the MCU now.
    pub fn send(&mut self, msg: &HostMsg) {
        self.tx.clear();
        encode_into(msg, &mut self.tx);
        self.twin.host_send(&self.tx);
    }

    /// One physics step, then whatever reached the host goes to the session.
    pub fn step(&mut self) {
        self.twin.step();
        self.rx.clear();
        self.twin.host_recv(&mut self.rx);
        if !self.rx.is_empty() {
            let now = self.time_s();
            self.session.on_bytes(&self.rx, now, &mut self.events);
        }
    }

    /// Steps for `duration_us`.
    pub fn run_for_us(&mut self, duration_us: u64) {
        let end = self.twin.time_us() + duration_us;
        while self.twin.time_us() < end {
            self.step();
        }
    }

    /// Holds `duty` open-loop for `duration_us`, re-sending it every control
    /// period as the daemon would (so the watchdog stays fed), calling
    /// `each_tick` with the truth and estimate at every period.
    pub fn hold_pwm(&mut self, duty: [i16; 4], duration_us: u64, mut each_tick: impl FnMut(&Truth, Pose)) {
        let end = self.twin.time_us() + duration_us;
        while self.twin.time_us() < end {
            let msg = self.session.set_pwm(duty);
            self.send(&msg);
            self.run_for_us(CONTROL_PERIOD_US.min(end - self.twin.time_us()));
            each_tick(&self.twin.truth(), self.session.pose());
        }
    }

    /// Drives `run` to its outcome, one control tick every 15 ms of twin time;
    /// the motors are stopped at the end. `observe` sees every tick.
    pub fn drive(
        &mut self,
        run: &mut Run,
        lin: &Linearizer,
        mut observe: impl FnMut(&TickRecord),
    ) -> Outcome {
        loop {
            let est = self.session.pose();
            let tick = run.tick(self.time_s(), est, lin);
            observe(&TickRecord { tick, est, truth: self.twin.truth() });
            if let Some(outcome) = run.outcome().cloned() {
                self.send(&HostMsg::Stop);
                self.run_for_us(CONTROL_PERIOD_US);
                return outcome;
            }
            let msg = self.session.set_pwm(tick.pwm);
            self.send(&msg);
            self.run_for_us(CONTROL_PERIOD_US);
            if self.session.localizer().mouse_fault() {
                run.abort("mouse fault: the two mice disagree (one lifted or slipping)");
            }
        }
    }

    /// Events seen since the last call.
    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }
}
