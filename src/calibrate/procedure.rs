//! The calibration procedure as a sans-IO state machine, ticked like a run.
//!
//! For every PWM of the sweep, the four actuations are stepped in the order
//! W1W4_F, W1W4_B, W2W3_F, W2W3_B: each backward step undoes most of the
//! forward one, so the robot stays near its start. Before every step the
//! robot is **aligned**: the heading is turned back to where it started and,
//! if it has wandered more than `return_tolerance_mm`, the robot drives back.
//! After the sweep each dead zone is narrowed by bisection between the last
//! PWM that did not move and the first that did: ⌈log₂ pwm_step⌉ rounds,
//! planned from the start, so the step count a user is shown never changes
//! (a round that has nothing left to narrow counts as done).

use serde::{Deserialize, Serialize};

use super::step::StepRecord;
use crate::control::bounds::{Bound, SettingError};
use crate::control::heading::rotation_wheels;
use crate::control::linearizer::{Linearizer, PAPER_CUBICS};
use crate::geometry::{Pose, Vec2, wrap_deg_180};
use crate::robot::{Actuation, Pair};

/// The bounds of [`CalibrationConfig`]'s numbers, in field order: the
/// schema attributes below repeat them, and a test holds the two together.
pub const CALIBRATION_BOUNDS: [Bound; 5] = [
    Bound::closed("step_s", 0.5, 20.0),
    Bound::closed("settle_s", 0.0, 10.0),
    Bound::closed("return_tolerance_mm", 1.0, 1000.0),
    Bound::closed("heading_tolerance_deg", 0.05, 45.0),
    Bound::closed("align_timeout_s", 0.5, 600.0),
];

/// What to sweep and how.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationConfig {
    /// First PWM of the sweep. Default 30.
    #[schema(maximum = 255)]
    pub pwm_from: u8,
    /// Last PWM of the regular sweep. Default 250.
    #[schema(maximum = 255)]
    pub pwm_to: u8,
    /// Sweep increment. Default 10.
    #[schema(maximum = 255)]
    pub pwm_step: u8,
    /// Also step at 255 (full duty). Default true.
    pub include_255: bool,
    /// Duration of each open-loop step, s. Default 2.0.
    #[schema(minimum = 0.5, maximum = 20.0)]
    pub step_s: f64,
    /// Zero command after each step before measuring the next, s. Default 0.5.
    #[schema(minimum = 0.0, maximum = 10.0)]
    pub settle_s: f64,
    /// Drive back to the start when farther than this, mm. Default 15.
    #[schema(minimum = 1.0, maximum = 1000.0)]
    pub return_tolerance_mm: f64,
    /// Re-align the heading when off by more than this, degrees. Default 0.5.
    #[schema(minimum = 0.05, maximum = 45.0)]
    pub heading_tolerance_deg: f64,
    /// Give up aligning after this long (the step runs anyway), s. Default 10.
    #[schema(minimum = 0.5, maximum = 600.0)]
    pub align_timeout_s: f64,
    /// Narrow each dead zone by bisection after the sweep. Default true.
    pub refine_dead_zones: bool,
    /// Make the result the active calibration when the sweep completes (a
    /// sweep stopped early is stored, never activated). Default false.
    pub activate: bool,
    /// After the pairs, step each wheel alone, forward and back, over the
    /// same PWMs (and refine its dead zone): each motor's own dead zone and
    /// speed curve, for the twin fitted from the calibration. It adds
    /// about 2.4 times the pairs' time (25 min to their 10 on the realistic
    /// twin). Default false.
    pub single_wheel: bool,
}

/// Default of [`CalibrationConfig::return_tolerance_mm`]: before a step, a
/// robot farther than this from where the sweep began drives back first.
const RETURN_TOLERANCE_MM: f64 = 15.0;

impl Default for CalibrationConfig {
    fn default() -> Self {
        Self {
            pwm_from: 30,
            pwm_to: 250,
            pwm_step: 10,
            include_255: true,
            step_s: 2.0,
            settle_s: 0.5,
            return_tolerance_mm: RETURN_TOLERANCE_MM,
            heading_tolerance_deg: 0.5,
            align_timeout_s: 10.0,
            refine_dead_zones: true,
            activate: false,
            single_wheel: false,
        }
    }
}

impl CalibrationConfig {
    /// Refuses settings the procedure cannot run with, naming the field.
    pub fn validate(&self) -> Result<(), SettingError> {
        if self.pwm_step == 0 || self.pwm_from >= self.pwm_to {
            return Err(SettingError::Inconsistent("the sweep needs pwm_from < pwm_to and pwm_step ≥ 1"));
        }
        let [step, settle, ret, head, align] = CALIBRATION_BOUNDS;
        step.check(self.step_s)?;
        settle.check(self.settle_s)?;
        ret.check(self.return_tolerance_mm)?;
        head.check(self.heading_tolerance_deg)?;
        align.check(self.align_timeout_s)?;
        Ok(())
    }

    /// The sweep's PWM values.
    pub fn pwms(&self) -> Vec<u8> {
        let mut v: Vec<u8> = (self.pwm_from..=self.pwm_to).step_by(self.pwm_step.max(1) as usize).collect();
        if self.include_255 && v.last() != Some(&255) {
            v.push(255);
        }
        v
    }

    /// Bisection rounds per dead zone: enough to narrow one sweep step to 1 PWM.
    pub fn refine_rounds(&self) -> u32 {
        if self.refine_dead_zones { (self.pwm_step.max(1) as f64).log2().ceil() as u32 } else { 0 }
    }

    /// Steps of the whole procedure: the sweep over four actuations, then
    /// the refinement rounds; with single wheels, as many again for each of
    /// the eight wheel directions. Fixed when the job starts.
    pub fn planned_steps(&self) -> usize {
        (self.pwms().len() + self.refine_rounds() as usize) * if self.single_wheel { 12 } else { 4 }
    }

    /// Duration of the whole procedure, s: every step, its settle time and
    /// the alignment after it. Aligning is turning back the heading the step
    /// left and, every few steps, driving back to the start; both grow with
    /// how far the step went, which is taken from the paper's curves (the
    /// robot's own are what the procedure is about to measure). The two
    /// constants are measured on the realistic twin, whose 15 ms ticks are a
    /// real-time robot's.
    ///
    /// How long aligning takes depends on the robot (how much each step
    /// turns it): this estimate is within 15 % on three units of the
    /// realistic twin, and the job's [`Progress::remaining_s`], which
    /// corrects it by the time the finished steps really took, within 10 %
    /// from a quarter of the way in (`tests/calibration.rs`).
    pub fn estimated_duration_s(&self) -> f64 {
        let sweep: f64 = self.pwms().into_iter().map(|p| 4.0 * self.prior_step_s(Some(p))).sum();
        let pairs = sweep + 4.0 * self.refine_rounds() as f64 * self.prior_step_s(None);
        // A wheel alone moves the robot half as far as its pair, and turns it.
        let wheels = if self.single_wheel {
            let sweep: f64 = self.pwms().into_iter().map(|p| 8.0 * self.prior_wheel_step_s(p)).sum();
            sweep + 8.0 * self.refine_rounds() as f64 * self.prior_step_s(None)
        } else {
            0.0
        };
        pairs + wheels
    }

    /// Expected duration of one single-wheel step at `pwm`, s: half the
    /// pair's travel, and a turn to align back.
    fn prior_wheel_step_s(&self, pwm: u8) -> f64 {
        (self.prior_step_s(Some(pwm)) + self.prior_step_s(None)) / 2.0 + WHEEL_ALIGN_S
    }

    /// Expected duration of one step at `pwm` (`None`: a dead-zone
    /// refinement step, which barely moves), alignment included, s.
    fn prior_step_s(&self, pwm: Option<u8>) -> f64 {
        let travel_mm = pwm.map_or(0.0, |pwm| {
            PAPER_CUBICS.iter().map(|c| c.solve_v(pwm as f64, 80.0).unwrap_or(0.0)).sum::<f64>() / 4.0
                * self.step_s
        });
        self.step_s + self.settle_s + ALIGN_S + ALIGN_S_PER_MM * travel_mm
    }

    /// Half-side of the square the robot stays in, mm: the longest step at
    /// `v_max` plus the return tolerance.
    pub fn area_half_side_mm(&self, v_max_mm_s: f64) -> f64 {
        v_max_mm_s * 1.1 * self.step_s + self.return_tolerance_mm + 20.0
    }
}

/// Alignment after a step that did not move, s (the 0.2 s of stillness
/// that ends it, and the ticks around it).
const ALIGN_S: f64 = 0.53;
/// Alignment per mm the step travelled, s/mm.
const ALIGN_S_PER_MM: f64 = 0.067;
/// The turn a single wheel's step leaves to align back, s.
const WHEEL_ALIGN_S: f64 = 1.5;

/// How fast an aligning command that does not move the robot is raised, mm/s per s.
const UNSTICK_MM_S2: f64 = 4.0;
/// The most an aligning command is raised, mm/s.
const UNSTICK_MAX_MM_S: f64 = 15.0;

/// What the robot should do this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CalCommand {
    /// Apply these duties.
    Pwm([i16; 4]),
    /// Finished (or stopped): motors off.
    Done,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Align { since_s: f64, still_s: f64 },
    Step { since_s: f64 },
    Settle { since_s: f64 },
    Done,
}

/// One step of the sweep: an actuation at a PWM.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema, schemars::JsonSchema,
)]
pub struct StepId {
    /// The actuation stepped (a single wheel's step: its pair, its way).
    pub actuation: Actuation,
    /// Its PWM.
    pub pwm: u8,
    /// A single wheel's step: the wheel, 1..=4 (the description's numbering).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wheel: Option<u8>,
}

/// A step waiting in the queue.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Planned {
    actuation: Actuation,
    pwm: u8,
    /// 0-based wheel, for a single wheel's step.
    wheel: Option<usize>,
    /// A dead-zone refinement step (barely moves).
    refine: bool,
}

impl Planned {
    fn id(&self) -> StepId {
        StepId { actuation: self.actuation, pwm: self.pwm, wheel: self.wheel.map(|w| w as u8 + 1) }
    }

    fn duties(&self) -> [i16; 4] {
        let d = self.actuation.duties(self.pwm);
        match self.wheel {
            Some(w) => std::array::from_fn(|j| if j == w { d[j] } else { 0 }),
            None => d,
        }
    }
}

/// Which part of the procedure the queue holds.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Stage {
    Pairs,
    Wheels,
}

/// Progress for a progress bar or the API.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema, schemars::JsonSchema)]
pub struct Progress {
    /// Steps finished.
    pub steps_done: usize,
    /// Steps planned: fixed when the job starts.
    pub steps_total: usize,
    /// What is being stepped now.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub current: Option<StepId>,
    /// Time since the procedure started, s.
    pub elapsed_s: f64,
    /// Time left, s: the plan's estimate for the steps left, scaled by how
    /// long the finished steps took against their estimate (fully from
    /// half-way on).
    pub remaining_s: f64,
}

/// The procedure in progress.
pub struct Calibrator {
    cfg: CalibrationConfig,
    lin: Linearizer,
    queue: std::collections::VecDeque<Planned>,
    refine_rounds_left: u32,
    stage: Stage,
    /// Refinement steps that turned out not to be needed.
    skipped: usize,
    records: Vec<StepRecord>,
    phase: Phase,
    start: Option<Pose>,
    step_origin: Pose,
    trace: Vec<[f64; 3]>,
    last_pos: Vec2,
    last_t: f64,
    speed_ema: f64,
    /// Added to the aligning commands: learned while they did not move the
    /// robot, and kept (it is this robot's dead zone beyond the active
    /// calibration's), mm/s.
    unstick_mm_s: f64,
    /// How long the current alignment has been going on, s.
    aligning_s: f64,
    /// When the procedure started (its first tick), s.
    started_s: Option<f64>,
    /// The plan's estimate of the steps finished and of those left, s.
    prior_done_s: f64,
    prior_left_s: f64,
    /// Battery readings during the current step: sum (mV) and count.
    battery: (f64, u32),
}

impl Calibrator {
    /// A procedure that aligns and returns using `lin` (the active linearizer).
    pub fn new(cfg: CalibrationConfig, lin: Linearizer) -> Self {
        let mut queue = std::collections::VecDeque::new();
        let refine_rounds = cfg.refine_rounds();
        let cfg_estimate = cfg.estimated_duration_s();
        for pwm in cfg.pwms() {
            for a in Actuation::ALL {
                queue.push_back(Planned { actuation: a, pwm, wheel: None, refine: false });
            }
        }
        Self {
            cfg,
            lin,
            queue,
            refine_rounds_left: refine_rounds,
            stage: Stage::Pairs,
            skipped: 0,
            records: Vec::new(),
            phase: Phase::Align { since_s: f64::NAN, still_s: 0.0 },
            start: None,
            step_origin: Pose::ORIGIN,
            trace: Vec::new(),
            last_pos: Vec2::ZERO,
            last_t: f64::NAN,
            speed_ema: 0.0,
            unstick_mm_s: 0.0,
            aligning_s: 0.0,
            started_s: None,
            prior_done_s: 0.0,
            prior_left_s: cfg_estimate,
            battery: (0.0, 0),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &CalibrationConfig {
        &self.cfg
    }

    /// The battery voltage the robot reports now, mV: kept with the step
    /// running (a calibration holds at the voltage it was made at).
    pub fn note_battery(&mut self, mv: f64) {
        if matches!(self.phase, Phase::Step { .. }) && mv.is_finite() && mv > 0.0 {
            self.battery.0 += mv;
            self.battery.1 += 1;
        }
    }

    /// Steps measured so far.
    pub fn records(&self) -> &[StepRecord] {
        &self.records
    }

    /// Whether the procedure has finished.
    pub fn is_done(&self) -> bool {
        self.phase == Phase::Done
    }

    /// Stops now; what was measured is kept.
    pub fn stop(&mut self) {
        self.phase = Phase::Done;
    }

    /// Progress.
    pub fn progress(&self) -> Progress {
        let current = match self.phase {
            Phase::Done => None,
            _ => self.queue.front().map(Planned::id),
        };
        let steps_total = self.cfg.planned_steps();
        let steps_done = match self.phase {
            Phase::Done => steps_total,
            _ => (self.records.len() + self.skipped).min(steps_total),
        };
        let (left, done) = (self.prior_left_s.max(0.0), self.prior_done_s);
        let elapsed = match (self.started_s, self.last_t) {
            (Some(s), t) if t.is_finite() => t - s,
            _ => 0.0,
        };
        // The measured pace, trusted more as more of the sweep is in: the
        // first steps (low PWMs, where the dead zones slow the aligning
        // most) say little of the later ones.
        let measured = if self.records.len() >= 4 && done > 0.0 { elapsed / done } else { 1.0 };
        let weight = (2.0 * done / (done + left).max(1e-9)).min(1.0);
        let pace = 1.0 + (measured - 1.0) * weight;
        let remaining_s = if self.phase == Phase::Done { 0.0 } else { left * pace };
        Progress { steps_done, steps_total, current, elapsed_s: elapsed, remaining_s }
    }

    /// One tick at `now_s` with the estimated pose.
    pub fn tick(&mut self, now_s: f64, pose: Pose) -> CalCommand {
        let start = *self.start.get_or_insert(pose);
        self.started_s.get_or_insert(now_s);
        let dt = if self.last_t.is_nan() { 0.0 } else { (now_s - self.last_t).max(0.0) };
        if dt > 0.0 {
            let v = (pose.pos - self.last_pos).norm() / dt;
            self.speed_ema += (v - self.speed_ema) * (dt / 0.1).min(1.0);
        }
        self.last_t = now_s;
        self.last_pos = pose.pos;

        match self.phase {
            Phase::Done => CalCommand::Done,
            Phase::Align { since_s, still_s } => {
                let since_s = if since_s.is_nan() { now_s } else { since_s };
                self.aligning_s = now_s - since_s;
                let cmd = self.align(start, pose);
                let still_s = if cmd.is_none() && self.speed_ema < 0.5 { still_s + dt } else { 0.0 };
                if cmd.is_some() && self.speed_ema < 0.3 && self.aligning_s > 0.3 {
                    self.unstick_mm_s = (self.unstick_mm_s + UNSTICK_MM_S2 * dt).min(UNSTICK_MAX_MM_S);
                }
                let timed_out = now_s - since_s > self.cfg.align_timeout_s;
                if (still_s >= 0.2 || timed_out) && self.begin_step(now_s, pose) {
                    return self.step_command();
                }
                if self.phase == Phase::Done {
                    return CalCommand::Done;
                }
                self.phase = Phase::Align { since_s, still_s };
                CalCommand::Pwm(cmd.unwrap_or([0; 4]))
            }
            Phase::Step { since_s } => {
                let t = now_s - since_s;
                self.record(t, pose);
                if t >= self.cfg.step_s {
                    self.phase = Phase::Settle { since_s: now_s };
                    return CalCommand::Pwm([0; 4]);
                }
                self.step_command()
            }
            Phase::Settle { since_s } => {
                let t = now_s - since_s;
                self.record(t + self.cfg.step_s, pose);
                if t >= self.cfg.settle_s {
                    let p = self.queue.pop_front().expect("a step was running");
                    let prior = match (p.refine, p.wheel) {
                        (true, _) => self.cfg.prior_step_s(None),
                        (false, None) => self.cfg.prior_step_s(Some(p.pwm)),
                        (false, Some(_)) => self.cfg.prior_wheel_step_s(p.pwm),
                    };
                    self.step_finished_s(prior);
                    let trace = std::mem::take(&mut self.trace);
                    let mut record = StepRecord::new(p.actuation, p.pwm, self.cfg.step_s, trace);
                    record.wheel = p.wheel.map(|w| w as u8 + 1);
                    let (sum, n) = std::mem::take(&mut self.battery);
                    record.battery_mv = (n > 0).then(|| sum / n as f64);
                    self.records.push(record);
                    self.phase = Phase::Align { since_s: f64::NAN, still_s: 0.0 };
                }
                CalCommand::Pwm([0; 4])
            }
        }
    }

    fn record(&mut self, t: f64, pose: Pose) {
        let d = self.step_origin.to_robot(pose.pos - self.step_origin.pos);
        // 0.1 ms and 1 µm: finer than the clock and the mice (10 µm), and it
        // keeps a full sweep's file a few hundred kB instead of megabytes.
        let r = |v: f64, k: f64| (v * k).round() / k;
        self.trace.push([r(t, 1e4), r(d.x, 1e3), r(d.y, 1e3)]);
    }

    fn step_command(&self) -> CalCommand {
        match self.queue.front() {
            Some(p) => CalCommand::Pwm(p.duties()),
            None => CalCommand::Done,
        }
    }

    /// Starts the next step, planning dead-zone refinement when the sweep is
    /// over; `false` (and `Done`) when nothing is left.
    fn begin_step(&mut self, now_s: f64, pose: Pose) -> bool {
        while self.queue.is_empty() && self.refine_rounds_left > 0 {
            self.plan_refinement();
        }
        if self.queue.is_empty() && self.stage == Stage::Pairs && self.cfg.single_wheel {
            self.stage = Stage::Wheels;
            self.refine_rounds_left = self.cfg.refine_rounds();
            for pwm in self.cfg.pwms() {
                for wheel in 0..4 {
                    for forward in [1.0, -1.0] {
                        let actuation = Actuation::of_wheel(wheel, forward);
                        self.queue.push_back(Planned { actuation, pwm, wheel: Some(wheel), refine: false });
                    }
                }
            }
        }
        while self.queue.is_empty() && self.refine_rounds_left > 0 {
            self.plan_refinement();
        }
        if self.queue.is_empty() {
            self.phase = Phase::Done;
            return false;
        }
        self.step_origin = pose;
        self.trace.clear();
        self.record(0.0, pose);
        self.phase = Phase::Step { since_s: now_s };
        true
    }

    /// Moves a finished (or skipped) step's estimate, `p` s, from "left" to "done".
    fn step_finished_s(&mut self, p: f64) {
        self.prior_done_s += p;
        self.prior_left_s -= p;
    }

    /// One bisection round per actuation (per wheel direction in the
    /// single-wheel stage): between the highest PWM that did not move below
    /// the lowest that did.
    fn plan_refinement(&mut self) {
        self.refine_rounds_left -= 1;
        let targets: Vec<(Actuation, Option<usize>)> = match self.stage {
            Stage::Pairs => Actuation::ALL.into_iter().map(|a| (a, None)).collect(),
            Stage::Wheels => {
                (0..4).flat_map(|w| [1.0, -1.0].map(|f| (Actuation::of_wheel(w, f), Some(w)))).collect()
            }
        };
        for (a, wheel) in targets {
            let tag = wheel.map(|w| w as u8 + 1);
            let steps: Vec<&StepRecord> =
                self.records.iter().filter(|r| r.actuation == a && r.wheel == tag).collect();
            let hi = steps.iter().filter(|r| r.moved).map(|r| r.pwm).min();
            let lo = |hi| steps.iter().filter(|r| !r.moved && r.pwm < hi).map(|r| r.pwm).max().unwrap_or(0);
            match hi.map(|hi| (lo(hi), hi)) {
                Some((lo, hi)) if hi - lo > 1 => {
                    let pwm = lo + (hi - lo) / 2;
                    self.queue.push_back(Planned { actuation: a, pwm, wheel, refine: true });
                }
                _ => {
                    self.skipped += 1;
                    self.step_finished_s(self.cfg.prior_step_s(None));
                }
            }
        }
    }

    /// Heading first, then position; `None` once both are within tolerance.
    ///
    /// The commands sit just above the active linearizer's dead zones —
    /// which, before this robot is calibrated, may be narrower than its
    /// real ones (static friction makes them wider still from rest). While
    /// a command does not move the robot it is raised by [`UNSTICK_MM_S2`]
    /// per second, and the raise is kept. A command that moves the robot
    /// that fast can overshoot a tight tolerance, so the heading tolerance
    /// widens by its own value every 2 s of aligning (the step is measured
    /// in its own frame; alignment only keeps the robot in its area).
    fn align(&self, start: Pose, pose: Pose) -> Option<[i16; 4]> {
        let v_floor = Actuation::ALL.into_iter().map(|a| self.lin.v_min_mm_s(a)).fold(0.0, f64::max)
            + 0.3
            + self.unstick_mm_s;
        let err_deg = wrap_deg_180((start.heading_rad - pose.heading_rad).to_degrees());
        let tolerance_deg = self.cfg.heading_tolerance_deg * (1.0 + self.aligning_s.max(0.0) / 2.0);
        if err_deg.abs() > tolerance_deg {
            let h = err_deg.signum() * err_deg.abs().clamp(v_floor, v_floor.max(8.0));
            return Some(self.lin.pwm4(rotation_wheels(h)));
        }
        let to_start = start.pos - pose.pos;
        if to_start.norm() > self.cfg.return_tolerance_mm * 0.3 && self.returning(to_start) {
            let speed = (2.0 * to_start.norm()).clamp(v_floor, v_floor.max(20.0));
            let u = pose.to_robot(to_start.scale(speed / to_start.norm()));
            let m14 = u.dot(Pair::W1W4.forward_dir());
            let m23 = u.dot(Pair::W2W3.forward_dir());
            let bump = |v: f64| if v.abs() < 0.5 { 0.0 } else { v.signum() * v.abs().max(v_floor) };
            return Some(self.lin.pwm4([bump(m14), bump(m23), bump(m23), bump(m14)]));
        }
        None
    }

    /// Returning starts beyond the tolerance and, once started, goes on until
    /// close (hysteresis, so the robot does not stop right at the edge).
    fn returning(&self, to_start: Vec2) -> bool {
        let far = to_start.norm() > self.cfg.return_tolerance_mm;
        let started =
            matches!(self.phase, Phase::Align { still_s, .. } if still_s == 0.0) && self.speed_ema > 0.5;
        far || started
    }
}
