//! The twin: plant + mice + the real firmware core on simulated peripherals,
//! joined to the host by two simulated UART lines.
//!
//! The host side sees only bytes ([`Twin::host_send`], [`Twin::host_recv`]);
//! the ground truth ([`Twin::truth`]) is for tests and benchmarks.

use firmware_proto::mcu::Firmware;
use firmware_proto::mcu::hal::{Battery, Clock, Pwm, SerialTx};

use super::config::{FaultEvent, FaultKind, TwinConfig};
use super::line::Line;
use super::mice::{MouseCondition, MouseSim};
use super::plant::Plant;
use super::rng::Rng;
use crate::geometry::{Pose, Vec2};
use crate::robot::Twist;

/// The MCU's microsecond timer, driven by the twin's clock.
#[derive(Debug, Clone, Copy, Default)]
pub struct SimClock(pub u32);
impl Clock for SimClock {
    fn now_us(&self) -> u32 {
        self.0
    }
}

/// The four PWM channels, read by the plant.
#[derive(Debug, Clone, Copy, Default)]
pub struct SimPwm(pub [i16; 4]);
impl Pwm for SimPwm {
    fn set_duty(&mut self, duty: [i16; 4]) {
        self.0 = duty;
    }
}

/// The UART transmit queue, drained onto the line after every step.
#[derive(Debug, Clone, Default)]
pub struct SimTx(pub Vec<u8>);
impl SerialTx for SimTx {
    fn write(&mut self, bytes: &[u8]) {
        self.0.extend_from_slice(bytes);
    }
}

/// The battery ADC, fed from the plant.
#[derive(Debug, Clone, Copy, Default)]
pub struct SimBattery(pub u16);
impl Battery for SimBattery {
    fn millivolts(&mut self) -> u16 {
        self.0
    }
}

/// The firmware core on the twin's peripherals.
pub type SimFirmware = Firmware<SimClock, SimPwm, SimTx, SimBattery>;

/// Ground truth at one instant.
#[derive(Debug, Clone, Copy)]
pub struct Truth {
    /// Twin time, s.
    pub t_s: f64,
    /// True pose.
    pub pose: Pose,
    /// True wheel surface speeds, mm/s.
    pub wheel_mm_s: [f64; 4],
    /// True body twist.
    pub twist: Twist,
    /// Duties the MCU is applying.
    pub duty: [i16; 4],
}

#[derive(Debug, Clone)]
struct Scheduled {
    start_us: u64,
    end_us: u64,
    kind: FaultKind,
    fired: bool,
}

/// A whole simulated robot.
pub struct Twin {
    cfg: TwinConfig,
    t_us: u64,
    plant: Plant,
    mice: [MouseSim; 2],
    fw: SimFirmware,
    to_mcu: Line,
    to_host: Line,
    scratch: Vec<u8>,
    faults: Vec<Scheduled>,
    resets: u32,
    travel_mm: [Vec2; 2],
    /// Earliest next report of either mouse (saves polling both every step).
    next_mouse_us: u64,
    /// The true pose after each of the last [`HISTORY`] steps, by step count.
    history: Box<[Pose; HISTORY]>,
    steps: u64,
}

/// Steps of pose history kept for [`Twin::pose_at`] (256 ms at 1 kHz).
const HISTORY: usize = 256;

impl Twin {
    /// A twin at rest at the origin, its MCU just booted.
    pub fn new(cfg: TwinConfig) -> Self {
        let f = &cfg.faults;
        let to_mcu = Line::new(cfg.baud, f.corrupt_byte_rate, f.drop_byte_rate, Rng::derive(cfg.seed, 20));
        let to_host = Line::new(cfg.baud, f.corrupt_byte_rate, f.drop_byte_rate, Rng::derive(cfg.seed, 21));
        let mut twin = Self {
            plant: Plant::new(&cfg),
            mice: [
                MouseSim::new(&cfg.mice, 0, cfg.seed, cfg.robot.mouse(0)),
                MouseSim::new(&cfg.mice, 1, cfg.seed, cfg.robot.mouse(1)),
            ],
            fw: boot(0, cfg.battery.nominal_mv),
            to_mcu,
            to_host,
            scratch: Vec::with_capacity(256),
            faults: Vec::new(),
            resets: 0,
            travel_mm: [Vec2::ZERO; 2],
            next_mouse_us: 0,
            history: Box::new([Pose::ORIGIN; HISTORY]),
            steps: 0,
            t_us: 0,
            cfg,
        };
        for e in twin.cfg.faults.events.clone() {
            twin.schedule(&e);
        }
        twin
    }

    /// The configuration it was built from.
    pub fn config(&self) -> &TwinConfig {
        &self.cfg
    }

    /// Twin time, µs.
    pub fn time_us(&self) -> u64 {
        self.t_us
    }

    /// Physics step, µs.
    pub fn step_us(&self) -> u64 {
        self.cfg.physics_step_us.max(1) as u64
    }

    /// One physics step.
    pub fn step(&mut self) {
        self.t_us += self.step_us();
        let now = self.t_us;
        if !self.faults.is_empty() {
            self.apply_faults(now);
        }
        self.fw.clock_mut().0 = now as u32;

        self.scratch.clear();
        self.to_mcu.receive(now, &mut self.scratch);
        for i in 0..self.scratch.len() {
            self.fw.on_uart_byte(self.scratch[i]);
        }

        let motion = self.plant.step(self.fw.pwm().0);
        self.mice[0].roll(motion.mouse1_mm);
        self.mice[1].roll(motion.mouse2_mm);
        self.travel_mm[0] += motion.mouse1_mm;
        self.travel_mm[1] += motion.mouse2_mm;
        self.steps += 1;
        self.history[(self.steps % HISTORY as u64) as usize] = self.plant.pose();
        if now >= self.next_mouse_us {
            for m in 0..2 {
                if let Some(p) = self.mice[m].poll(now) {
                    for b in p.to_bytes() {
                        self.fw.on_mouse_byte(m, b);
                    }
                }
            }
            self.next_mouse_us = self.mice[0].next_report_us().min(self.mice[1].next_report_us());
        }
        let mv = self.plant.battery_mv().clamp(0.0, 65_535.0) as u16;
        if self.fw.battery_mut().0 != mv {
            self.fw.battery_mut().0 = mv;
        }
        self.fw.poll();

        let tx = &mut self.fw.tx_mut().0;
        if !tx.is_empty() {
            self.to_host.send(tx, now);
            tx.clear();
        }
    }

    /// Steps until twin time reaches `t_us`.
    pub fn advance_to(&mut self, t_us: u64) {
        while self.t_us + self.step_us() <= t_us {
            self.step();
        }
    }

    /// The host writes bytes now.
    pub fn host_send(&mut self, bytes: &[u8]) {
        self.to_mcu.send(bytes, self.t_us);
    }

    /// Appends to `out` the bytes that have reached the host by now.
    pub fn host_recv(&mut self, out: &mut Vec<u8>) {
        self.to_host.receive(self.t_us, out);
    }

    /// Ground truth now.
    pub fn truth(&self) -> Truth {
        Truth {
            t_s: self.t_us as f64 * 1e-6,
            pose: self.plant.pose(),
            wheel_mm_s: self.plant.wheel_mm_s(),
            twist: self.plant.twist(),
            duty: self.fw.pwm().0,
        }
    }

    /// The true pose at twin time `t_us` (the MCU's clock), if it is among
    /// the last 256 ms: for judging an estimate made from a sample stamped
    /// `t_us` without the sample's age in the error.
    pub fn pose_at(&self, t_us: u64) -> Option<Pose> {
        let step = t_us / self.step_us();
        (step <= self.steps && self.steps - step < HISTORY as u64 && step > 0)
            .then(|| self.history[(step % HISTORY as u64) as usize])
    }

    /// Total floor travel under each mouse in its own frame, mm: what a
    /// perfect mouse would have counted since boot.
    pub fn mouse_travel_mm(&self) -> [Vec2; 2] {
        self.travel_mm
    }

    /// The plant, for tests that need its hidden parameters.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// How many times the MCU has been reset by a fault.
    pub fn resets(&self) -> u32 {
        self.resets
    }

    /// Injects a fault starting now.
    pub fn inject(&mut self, kind: FaultKind, duration_s: f64) {
        let at_s = self.t_us as f64 * 1e-6;
        self.schedule(&FaultEvent { at_s, duration_s, kind });
    }

    /// Ends every fault now (the scheduled ones too).
    pub fn clear_faults(&mut self) {
        self.faults.clear();
        self.apply_faults(self.t_us);
    }

    fn schedule(&mut self, e: &FaultEvent) {
        let start_us = (e.at_s.max(0.0) * 1e6) as u64;
        let end_us = start_us + (e.duration_s.max(0.0) * 1e6) as u64;
        self.faults.push(Scheduled { start_us, end_us, kind: e.kind, fired: false });
    }

    fn apply_faults(&mut self, now: u64) {
        let mut cut = false;
        let mut mice = [MouseCondition::default(); 2];
        let mut reset = false;
        let mut hand_omega = 0.0;
        let mut hand_v_mm_s = 0.0;
        for f in &mut self.faults {
            let active = now >= f.start_us && now < f.end_us;
            match f.kind {
                FaultKind::McuReset => {
                    if now >= f.start_us && !f.fired {
                        f.fired = true;
                        reset = true;
                    }
                }
                _ if !active => {}
                FaultKind::LinkCut => cut = true,
                FaultKind::MouseLifted { mouse } => {
                    if let Some(m) = mice.get_mut(mouse) {
                        m.follow = 0.0;
                    }
                }
                FaultKind::MouseSlip { mouse, factor } => {
                    if let Some(m) = mice.get_mut(mouse) {
                        m.follow = factor.clamp(0.0, 1.0);
                    }
                }
                FaultKind::MouseUnplugged { mouse } => {
                    if let Some(m) = mice.get_mut(mouse) {
                        m.unplugged = true;
                    }
                }
                FaultKind::HandTurn { turns } => {
                    let span_s = (f.end_us - f.start_us) as f64 * 1e-6;
                    hand_omega += std::f64::consts::TAU * turns / span_s;
                }
                FaultKind::HandPush { forward_mm } => {
                    let span_s = (f.end_us - f.start_us) as f64 * 1e-6;
                    hand_v_mm_s += forward_mm / span_s;
                }
            }
        }
        self.faults.retain(|f| now < f.end_us || (f.kind == FaultKind::McuReset && !f.fired));
        self.plant.push_turn(hand_omega);
        self.plant.push_slide(Vec2::new(0.0, hand_v_mm_s));
        self.to_mcu.cut = cut;
        self.to_host.cut = cut;
        for (m, c) in self.mice.iter_mut().zip(mice) {
            m.condition = c;
        }
        if reset {
            self.resets += 1;
            self.fw = boot(now as u32, self.plant.battery_mv());
        }
    }
}

fn boot(now_us: u32, battery_mv: f64) -> SimFirmware {
    Firmware::new(
        SimClock(now_us),
        SimPwm::default(),
        SimTx::default(),
        SimBattery(battery_mv.clamp(0.0, 65_535.0) as u16),
    )
}
