//! The bring-up's motion test as a state machine: stand still, drive each
//! wheel alone forward and back, wait for a hand turn, then for a measured
//! push. Sans-IO: it is
//! ticked with the robot's time and the mice's raw counts, and answers with
//! the wheel duties to apply.
//!
//! Each wheel is driven *alone* because a diagonal pair cannot tell its two
//! wheels apart (swap wheels 1 and 4 and the pair still drives the same
//! diagonal). Alone, each wheel moves the robot along its own diagonal and
//! turns it its own way: the eight signed single-wheel motions are eight
//! different sign patterns of (x, y, turn), so the mice can say which wheel
//! really moved and which way.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::control::bounds::{Bound, SettingError};

/// The bounds of [`DoctorConfig`]'s numbers, in field order: the schema
/// attributes repeat them, and a test holds the two together.
pub const DOCTOR_BOUNDS: [Bound; 4] = [
    Bound::closed("pwm", 40.0, 220.0),
    Bound::closed("drive_s", 0.1, 2.0),
    Bound::closed("coast_s", 0.2, 2.0),
    Bound::closed("hand_turn_timeout_s", 5.0, 3600.0),
];

/// The bounds of a measured push's length, mm: long enough that a ruler's
/// millimetre is a tenth of a percent, short enough for a desk.
pub const PUSH_LENGTH: Bound = Bound::closed("length_mm", 100.0, 5000.0);

/// How the test drives.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct DoctorConfig {
    /// Duty of the driven wheel, 40..=220. Default 150: well out of the
    /// paper's dead zones, a few millimetres of motion per test.
    #[schema(minimum = 40, maximum = 220)]
    pub pwm: u8,
    /// How long each wheel is driven, s (0.1..=2). Default 0.5.
    #[schema(minimum = 0.1, maximum = 2.0)]
    pub drive_s: f64,
    /// Motors off after each drive, for the motion to die out, s (0.2..=2). Default 0.5.
    #[schema(minimum = 0.2, maximum = 2.0)]
    pub coast_s: f64,
    /// Ask for a hand turn (one full turn) to measure the mouse spacing.
    /// Default true.
    pub hand_turn: bool,
    /// How long to wait for each hand step (the turn, the push) before
    /// going on without it, s. Default 180.
    #[schema(minimum = 5.0, maximum = 3600.0)]
    pub hand_turn_timeout_s: f64,
    /// Ask for a measured push (the robot pushed straight along a ruler,
    /// the length entered) to fit each mouse's counts_scale. Default true.
    pub hand_push: bool,
}

impl Default for DoctorConfig {
    fn default() -> Self {
        Self {
            pwm: 150,
            drive_s: 0.5,
            coast_s: 0.5,
            hand_turn: true,
            hand_turn_timeout_s: 180.0,
            hand_push: true,
        }
    }
}

impl DoctorConfig {
    /// Refuses settings that would not test anything or move too much.
    pub fn validate(&self) -> Result<(), SettingError> {
        let [pwm, drive, coast, hand] = DOCTOR_BOUNDS;
        pwm.check(f64::from(self.pwm))?;
        drive.check(self.drive_s)?;
        coast.check(self.coast_s)?;
        hand.check(self.hand_turn_timeout_s)?;
        Ok(())
    }

    /// How long the motion part takes, s.
    pub fn motion_duration_s(&self) -> f64 {
        QUIET_S + MotionTest::ALL.len() as f64 * (self.drive_s + self.coast_s)
    }
}

/// Standing still before the first test, s: the mice's noise floor.
pub const QUIET_S: f64 = 0.5;

/// How long the procedure waits, standing still, for a mouse the MCU does
/// not report yet, s: a PS/2 mouse answers its reset after a self-test of
/// up to half a second, and the firmware brings it up after its own boot —
/// a doctor started right after the board (re)boots would otherwise call a
/// mouse that is still starting silent.
pub const MICE_UP_S: f64 = 3.0;

/// One wheel driven alone, one way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct MotionTest {
    /// The wheel as the description numbers it, 1..=4.
    pub wheel: u8,
    /// Forward (positive duty) or backward.
    pub forward: bool,
}

impl MotionTest {
    /// Every wheel forward then back: the robot ends near where it began.
    pub const ALL: [MotionTest; 8] = {
        const fn t(wheel: u8, forward: bool) -> MotionTest {
            MotionTest { wheel, forward }
        }
        [t(1, true), t(1, false), t(2, true), t(2, false), t(3, true), t(3, false), t(4, true), t(4, false)]
    };

    /// Wheel duties (wheel 1 first) for this test at `pwm`.
    pub fn duties(self, pwm: u8) -> [i16; 4] {
        let mut d = [0; 4];
        d[(self.wheel as usize - 1) & 3] = if self.forward { pwm as i16 } else { -(pwm as i16) };
        d
    }

    /// +1 forward, −1 backward.
    pub fn sign(self) -> f64 {
        if self.forward { 1.0 } else { -1.0 }
    }

    /// E.g. "wheel 3 (rear-right) backward".
    pub fn label(self) -> String {
        format!(
            "wheel {} ({}) {}",
            self.wheel,
            crate::robot::wheel_name(self.wheel as usize - 1),
            if self.forward { "forward" } else { "backward" }
        )
    }
}

/// What one test saw: each mouse's counts in its own axes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TestRecord {
    /// The test.
    pub test: MotionTest,
    /// Counts from the start of the drive to the end of the coast,
    /// `[[x1, y1], [x2, y2]]`.
    pub counts: [[i64; 2]; 2],
}

/// The robot pushed straight by a measured length: what the mice counted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct HandPush {
    /// Counts over the push, `[[x1, y1], [x2, y2]]`.
    pub counts: [[i64; 2]; 2],
    /// The length the user measured, mm.
    pub length_mm: f64,
}

/// Everything the motion test gathered, for the analysis.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Evidence {
    /// The duty each wheel was driven at.
    pub pwm: u8,
    /// Counts while standing still for [`QUIET_S`].
    pub quiet: [[i64; 2]; 2],
    /// The tests, in order.
    pub tests: Vec<TestRecord>,
    /// Counts over the hand turn, if one was made.
    pub hand_turn: Option<[[i64; 2]; 2]>,
    /// Counts over the measured push and its length, if one was made.
    pub hand_push: Option<HandPush>,
    /// Which mice stopped reporting (the MCU's timeout flag) during the test.
    pub mouse_silent: [bool; 2],
}

impl Evidence {
    /// The same evidence as if the two mice's inputs were exchanged.
    pub fn with_mice_swapped(&self) -> Self {
        let swap = |c: [[i64; 2]; 2]| [c[1], c[0]];
        Self {
            pwm: self.pwm,
            quiet: swap(self.quiet),
            tests: self.tests.iter().map(|t| TestRecord { counts: swap(t.counts), ..*t }).collect(),
            hand_turn: self.hand_turn.map(swap),
            hand_push: self.hand_push.map(|p| HandPush { counts: swap(p.counts), ..p }),
            mouse_silent: [self.mouse_silent[1], self.mouse_silent[0]],
        }
    }
}

/// Where the procedure is, for the status.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
#[serde(tag = "step", rename_all = "snake_case")]
pub enum Stage {
    /// Standing still, measuring the mice's noise.
    Quiet,
    /// Driving one wheel.
    Motion {
        /// 1-based.
        test: usize,
        /// Of how many.
        of: usize,
        /// What is driven.
        label: String,
    },
    /// Waiting for the user to turn the robot one full turn by hand and say so.
    HandTurn {
        /// Seconds left before going on without it.
        timeout_in_s: f64,
    },
    /// Waiting for the user to push the robot straight along a measured
    /// length and enter it.
    HandPush {
        /// Seconds left before going on without it.
        timeout_in_s: f64,
    },
    /// Finished: the evidence is complete.
    Done,
}

impl Stage {
    /// The stage in words, as `mwr doctor` prints it and the status says it.
    pub fn label(&self) -> String {
        match self {
            Stage::Quiet => "standing still: measuring the mice".to_string(),
            Stage::Motion { test, of, label } => format!("test {test}/{of}: {label}"),
            Stage::HandTurn { .. } => "hand turn".to_string(),
            Stage::HandPush { .. } => "measured push".to_string(),
            Stage::Done => "analysing".to_string(),
        }
    }
}

/// What the procedure asks for this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    /// Apply these wheel duties (wheel 1 first).
    Drive([i16; 4]),
    /// Finished: analyse the evidence.
    Done,
}

#[derive(Debug, Clone, Copy)]
enum Phase {
    MiceUp { until_s: f64 },
    Quiet { until_s: f64 },
    Drive { i: usize, until_s: f64 },
    Coast { i: usize, until_s: f64 },
    HandTurn { until_s: f64 },
    HandPush { until_s: f64 },
    Done,
}

/// The procedure.
#[derive(Debug, Clone)]
pub struct BringUp {
    cfg: DoctorConfig,
    phase: Option<Phase>,
    mark: [[i64; 2]; 2],
    last_t_s: f64,
    evidence: Evidence,
}

fn minus(a: [[i64; 2]; 2], b: [[i64; 2]; 2]) -> [[i64; 2]; 2] {
    [[a[0][0] - b[0][0], a[0][1] - b[0][1]], [a[1][0] - b[1][0], a[1][1] - b[1][1]]]
}

impl BringUp {
    /// Not yet started; the first tick starts it.
    pub fn new(cfg: DoctorConfig) -> Self {
        let evidence = Evidence { pwm: cfg.pwm, ..Evidence::default() };
        Self { cfg, phase: None, mark: [[0; 2]; 2], last_t_s: 0.0, evidence }
    }

    /// The configuration.
    pub fn config(&self) -> &DoctorConfig {
        &self.cfg
    }

    /// One tick at robot time `t_s` with the session's cumulative counts;
    /// `silent` says which mice the MCU reports as timed out.
    pub fn tick(&mut self, t_s: f64, counts: [[i64; 2]; 2], silent: [bool; 2]) -> Step {
        self.last_t_s = t_s;
        let phase = match self.phase {
            None => Phase::MiceUp { until_s: t_s + MICE_UP_S },
            Some(p) => p,
        };
        let up = silent == [false; 2];
        let starting = matches!(phase, Phase::MiceUp { until_s } if !up && t_s < until_s);
        if !starting {
            for (s, now) in self.evidence.mouse_silent.iter_mut().zip(silent) {
                *s |= now;
            }
        }
        let next = match phase {
            Phase::MiceUp { .. } if starting => phase,
            Phase::MiceUp { .. } => {
                self.mark = counts;
                Phase::Quiet { until_s: t_s + QUIET_S }
            }
            Phase::Quiet { until_s } if t_s >= until_s => {
                self.evidence.quiet = minus(counts, self.mark);
                if silent.iter().any(|s| *s) {
                    // Nothing to judge the wiring with; say so.
                    Phase::Done
                } else {
                    self.mark = counts;
                    Phase::Drive { i: 0, until_s: t_s + self.cfg.drive_s }
                }
            }
            Phase::Drive { i, until_s } if t_s >= until_s => {
                Phase::Coast { i, until_s: t_s + self.cfg.coast_s }
            }
            Phase::Coast { i, until_s } if t_s >= until_s => {
                let test = MotionTest::ALL[i];
                self.evidence.tests.push(TestRecord { test, counts: minus(counts, self.mark) });
                self.mark = counts;
                if i + 1 < MotionTest::ALL.len() {
                    Phase::Drive { i: i + 1, until_s: t_s + self.cfg.drive_s }
                } else if self.cfg.hand_turn {
                    Phase::HandTurn { until_s: t_s + self.cfg.hand_turn_timeout_s }
                } else {
                    self.after_turn(t_s, counts)
                }
            }
            Phase::HandTurn { until_s } if t_s >= until_s => self.after_turn(t_s, counts),
            Phase::HandPush { until_s } if t_s >= until_s => Phase::Done,
            p => p,
        };
        self.phase = Some(next);
        match next {
            Phase::Drive { i, .. } => Step::Drive(MotionTest::ALL[i].duties(self.cfg.pwm)),
            Phase::Done => Step::Done,
            _ => Step::Drive([0; 4]),
        }
    }

    /// Whether it waits for the hand turn.
    pub fn awaiting_hand_turn(&self) -> bool {
        matches!(self.phase, Some(Phase::HandTurn { .. }))
    }

    /// The user has turned the robot one full turn since the hand-turn step
    /// began (`counts` now), or skips it (`None`).
    pub fn hand_turn_done(&mut self, counts: Option<[[i64; 2]; 2]>) -> Result<(), &'static str> {
        if !self.awaiting_hand_turn() {
            return Err("the bring-up is not waiting for a hand turn");
        }
        self.evidence.hand_turn = counts.map(|c| minus(c, self.mark));
        let now = counts.unwrap_or(self.mark);
        self.phase = Some(self.after_turn(self.last_t_s, now));
        Ok(())
    }

    /// The push if asked for (counting from `counts`), else the end.
    fn after_turn(&mut self, t_s: f64, counts: [[i64; 2]; 2]) -> Phase {
        if self.cfg.hand_push {
            self.mark = counts;
            Phase::HandPush { until_s: t_s + self.cfg.hand_turn_timeout_s }
        } else {
            Phase::Done
        }
    }

    /// Whether it waits for the measured push.
    pub fn awaiting_hand_push(&self) -> bool {
        matches!(self.phase, Some(Phase::HandPush { .. }))
    }

    /// The user has pushed the robot straight by `length_mm` since the push
    /// step began (`counts` now), or skips it (`None`).
    pub fn hand_push_done(&mut self, pushed: Option<([[i64; 2]; 2], f64)>) -> Result<(), String> {
        if !self.awaiting_hand_push() {
            return Err("the bring-up is not waiting for a measured push".into());
        }
        if let Some((_, length_mm)) = pushed {
            PUSH_LENGTH.check(length_mm).map_err(|e| e.to_string())?;
        }
        self.evidence.hand_push =
            pushed.map(|(c, length_mm)| HandPush { counts: minus(c, self.mark), length_mm });
        self.phase = Some(Phase::Done);
        Ok(())
    }

    /// Where it is.
    pub fn stage(&self) -> Stage {
        match self.phase {
            None | Some(Phase::MiceUp { .. } | Phase::Quiet { .. }) => Stage::Quiet,
            Some(Phase::Drive { i, .. } | Phase::Coast { i, .. }) => {
                Stage::Motion { test: i + 1, of: MotionTest::ALL.len(), label: MotionTest::ALL[i].label() }
            }
            Some(Phase::HandTurn { until_s }) => {
                Stage::HandTurn { timeout_in_s: (until_s - self.last_t_s).max(0.0) }
            }
            Some(Phase::HandPush { until_s }) => {
                Stage::HandPush { timeout_in_s: (until_s - self.last_t_s).max(0.0) }
            }
            Some(Phase::Done) => Stage::Done,
        }
    }

    /// What it gathered so far.
    pub fn evidence(&self) -> &Evidence {
        &self.evidence
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drives_each_wheel_alone_both_ways_then_waits_for_the_hand_turn() {
        let cfg = DoctorConfig { drive_s: 0.1, coast_s: 0.2, ..DoctorConfig::default() };
        let mut b = BringUp::new(cfg);
        let mut t = 0.0;
        let mut counts = [[0i64; 2]; 2];
        let mut driven = Vec::new();
        while !b.awaiting_hand_turn() {
            match b.tick(t, counts, [false; 2]) {
                Step::Drive(d) if d != [0; 4] => {
                    if driven.last() != Some(&d) {
                        driven.push(d);
                    }
                    counts[0][1] += 1;
                }
                Step::Drive(_) => {}
                Step::Done => panic!("done before the hand turn"),
            }
            t += 0.015;
            assert!(t < 10.0);
        }
        assert_eq!(driven.len(), 8);
        assert_eq!(driven[0], [150, 0, 0, 0]);
        assert_eq!(driven[5], [0, 0, -150, 0]);
        let ev = b.evidence();
        assert_eq!(ev.tests.len(), 8);
        assert!(ev.tests.iter().all(|r| r.counts[0][1] > 0), "each test kept its own counts");
        assert_eq!(ev.tests.iter().map(|r| r.counts[0][1]).sum::<i64>(), counts[0][1]);
        counts[1][0] += 628;
        b.hand_turn_done(Some(counts)).unwrap();
        assert!(b.awaiting_hand_push(), "the push follows the turn");
        assert_eq!(b.tick(t, counts, [false; 2]), Step::Drive([0; 4]));
        assert!(b.hand_turn_done(None).is_err(), "only once");
        counts[0][1] += 2000;
        counts[1][1] += 1990;
        let e = b.hand_push_done(Some((counts, 20.0))).unwrap_err();
        assert!(e.contains("`length_mm`"), "{e}");
        b.hand_push_done(Some((counts, 500.0))).unwrap();
        assert_eq!(b.tick(t, counts, [false; 2]), Step::Done);
        assert_eq!(b.evidence().hand_turn, Some([[0, 0], [628, 0]]));
        assert_eq!(
            b.evidence().hand_push,
            Some(HandPush { counts: [[0, 2000], [0, 1990]], length_mm: 500.0 })
        );
    }

    #[test]
    fn a_silent_mouse_ends_it_before_anything_moves() {
        let mut b = BringUp::new(DoctorConfig::default());
        assert_eq!(b.tick(0.0, [[0; 2]; 2], [false, true]), Step::Drive([0; 4]));
        assert_eq!(b.tick(1.0, [[0; 2]; 2], [false, true]), Step::Drive([0; 4]), "still waiting for it");
        assert_eq!(b.evidence().mouse_silent, [false, false]);
        assert_eq!(b.tick(MICE_UP_S, [[0; 2]; 2], [false, true]), Step::Drive([0; 4]));
        assert_eq!(b.tick(MICE_UP_S + 1.0, [[0; 2]; 2], [false, true]), Step::Done);
        assert!(b.evidence().tests.is_empty());
        assert_eq!(b.evidence().mouse_silent, [false, true]);
    }

    #[test]
    fn a_mouse_still_starting_is_waited_for() {
        let mut b = BringUp::new(DoctorConfig::default());
        assert_eq!(b.tick(0.0, [[0; 2]; 2], [true, true]), Step::Drive([0; 4]));
        assert_eq!(b.tick(0.6, [[0; 2]; 2], [false, true]), Step::Drive([0; 4]));
        // Up at 0.9 s: the quiet phase starts then, and the tests after it.
        assert_eq!(b.tick(0.9, [[0; 2]; 2], [false, false]), Step::Drive([0; 4]));
        assert_eq!(
            b.tick(0.9 + QUIET_S, [[0; 2]; 2], [false, false]),
            Step::Drive(MotionTest::ALL[0].duties(150))
        );
        assert_eq!(b.evidence().mouse_silent, [false, false], "not silent: starting");
        // Silence after that is a fault.
        b.tick(1.5, [[0; 2]; 2], [true, false]);
        assert_eq!(b.evidence().mouse_silent, [true, false]);
    }

    #[test]
    fn the_hand_turn_times_out_into_done() {
        let cfg = DoctorConfig { hand_turn_timeout_s: 5.0, ..DoctorConfig::default() };
        let mut b = BringUp::new(cfg);
        let mut t = 0.0;
        while !b.awaiting_hand_turn() {
            b.tick(t, [[0; 2]; 2], [false; 2]);
            t += 0.015;
        }
        assert!(matches!(b.stage(), Stage::HandTurn { .. }));
        b.tick(t + 6.0, [[0; 2]; 2], [false; 2]);
        assert!(matches!(b.stage(), Stage::HandPush { .. }), "then the push is asked for");
        assert_eq!(b.tick(t + 12.0, [[0; 2]; 2], [false; 2]), Step::Done);
        assert_eq!(b.evidence().hand_turn, None);
        assert_eq!(b.evidence().hand_push, None);
    }

    #[test]
    fn settings_are_checked() {
        assert!(DoctorConfig::default().validate().is_ok());
        assert!(
            DoctorConfig { pwm: 255, ..DoctorConfig::default() }
                .validate()
                .unwrap_err()
                .to_string()
                .contains("`pwm`")
        );
        let e = DoctorConfig { drive_s: f64::NAN, ..DoctorConfig::default() }.validate().unwrap_err();
        assert!(e.to_string().contains("`drive_s`"), "{e}");
    }
}
