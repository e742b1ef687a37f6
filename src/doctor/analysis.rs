//! What the mice saw, judged against the robot description: which wheel
//! really turned, which way, how each mouse is really mounted, how far
//! apart the mice are. Sans-IO and deterministic.
//!
//! **The method.** Every test drove one wheel one way. Under a hypothesis —
//! a signed permutation of the wheels (the described wheel `j` is really
//! wheel `π(j)`, turning `σⱼ` = ±1 the commanded way: 384 of them) and, for
//! each mouse, one of the eight axis-aligned corrections to its described
//! mounting (turned by a multiple of 90°, or mirrored) — the kinematics
//! predict the *direction* of each mouse's motion in every test: mouse 1
//! (at the centre) moves with the body, mouse 2 adds the turn times its
//! lever `D`. How *far* each test moved depends on the motor, so each test
//! gets its own non-negative scale, fitted by least squares. The hypothesis
//! with the smallest residual wins; among those that fit about as well, the
//! one that changes the description least. That tie-break matters: a
//! mirror-image robot (left and right wheels swapped, both mice mirrored)
//! predicts exactly the same motion as the described one.
//!
//! The hand turn measures `D` directly: turning by 2π, mouse 2 travels
//! `2πD` across the robot's forward axis relative to mouse 1 whatever
//! point the robot is turned about. The measured push fits each mouse's
//! scale against a ruler (`scale`); the hand turn then uses those scales.

use serde::Serialize;
use utoipa::ToSchema;

pub use super::finding::{Finding, Severity};
use super::fix::{mount_finding, remount, rewire, wiring_findings};
use super::hypothesis::{D4, Mat, Wiring, mul, transpose};
use super::procedure::Evidence;
use super::scale::{Push, SCALE_TOLERANCE};
use crate::geometry::Vec2;
use crate::robot::RobotDescription;
use crate::robot::wheel_name;

/// The result of a bring-up.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct Diagnosis {
    /// What was found, faults first.
    pub findings: Vec<Finding>,
    /// The description that matches what the mice saw.
    pub proposed: RobotDescription,
    /// Whether `proposed` differs from the description in use.
    pub changed: bool,
    /// The proposal against the description in use, as TOML lines.
    pub diff: String,
    /// The winning hypothesis's residual, relative to the motion measured
    /// (0 = a perfect fit); `None` if nothing moved.
    pub fit_residual: Option<f64>,
    /// Mouse spacing measured by the hand turn, mm.
    pub measured_spacing_mm: Option<f64>,
    /// Each mouse's `counts_scale` fitted from the measured push.
    pub measured_counts_scale: Option<[f64; 2]>,
}

/// One full hypothesis and how well it fits.
#[derive(Debug, Clone, Copy)]
struct Fit {
    wiring: Wiring,
    mice: [usize; 2],
    residual: f64,
    changes: usize,
}

/// A test reduced to what the search needs.
struct Observed {
    wheel: usize,
    sign: f64,
    m: [Vec2; 2],
}

/// Robot-frame motion of each mouse (as described) per unit of one wheel's
/// surface travel, for real wheel `a` turning forward.
fn signature(a: usize, lever_mm: f64, spacing_mm: f64) -> [Vec2; 2] {
    let t = match a {
        0 | 3 => Vec2::new(-0.25, 0.25),
        _ => Vec2::new(0.25, 0.25),
    };
    let turn = if a.is_multiple_of(2) { 1.0 } else { -1.0 } / (4.0 * lever_mm);
    [t, Vec2::new(t.x - turn * spacing_mm, t.y)]
}

/// Sum over tests of what a per-test scale ≥ 0 leaves unexplained.
fn residual(obs: &[Observed], sig: &[[Vec2; 2]; 4], w: &Wiring, a: [&Mat; 2], used: [bool; 2]) -> f64 {
    let mut total = 0.0;
    for o in obs {
        let real = w.perm[o.wheel];
        let s = w.sign[o.wheel] * o.sign;
        let (mut qm, mut qq, mut mm) = (0.0_f64, 0.0_f64, 0.0_f64);
        for i in 0..2 {
            if used[i] {
                let q = mul(a[i], sig[real][i]).scale(s);
                qm += q.dot(o.m[i]);
                qq += q.dot(q);
                mm += o.m[i].dot(o.m[i]);
            }
        }
        let c = if qq > 0.0 { (qm / qq).max(0.0) } else { 0.0 };
        total += mm - c * qm.max(0.0);
    }
    total
}

/// Judges `evidence` against `robot`; `um_per_count` is the mice's
/// resolution as the MCU reports it.
///
/// The two mice may also be on each other's pins (or cables): no wiring of
/// wheels or mounting explains that well, but the best of them may still
/// look like a wheel swap, since exchanging the mice mirrors what a turn
/// does to them. So the evidence is judged both ways, and the mice are
/// called swapped when that fits far better.
pub fn diagnose(evidence: &Evidence, robot: &RobotDescription, um_per_count: f64) -> Diagnosis {
    let straight = diagnose_as_wired(evidence, robot, um_per_count);
    let crossed = diagnose_as_wired(&evidence.with_mice_swapped(), robot, um_per_count);
    match (straight.fit_residual, crossed.fit_residual) {
        (Some(a), Some(b)) if 3.0 * b + 0.01 < a => {
            let mut d = crossed;
            d.findings.insert(
                0,
                Finding {
                    severity: Severity::Fault,
                    text: format!(
                        "mouse 1 and mouse 2 are swapped: the MCU's mouse 1 input reads the mouse described as \
                         mouse 2 and the other way round (fit residual {:.1} % swapped, {:.0} % as wired): \
                         exchange their cables or clock/data pins",
                        b * 100.0,
                        a * 100.0
                    ),
                },
            );
            d
        }
        _ => straight,
    }
}

fn diagnose_as_wired(evidence: &Evidence, robot: &RobotDescription, um_per_count: f64) -> Diagnosis {
    let mut j = Judgement {
        robot,
        mm_per_count: um_per_count * 1e-3,
        findings: Vec::new(),
        proposed: robot.clone(),
        direction_fault: false,
    };
    j.mouse_health(evidence);
    let (obs, used) = j.observations(evidence);
    let (mut fit_residual, mut best_mice) = (None, [0usize; 2]);
    if obs.is_empty() {
        if evidence.mouse_silent == [false; 2] && !evidence.tests.is_empty() {
            j.say(
                Severity::Fault,
                "the robot did not move in any test (or neither mouse sees the floor): check the motor \
                 supply, the H-bridge enable pins and that the mice touch the floor"
                    .into(),
            );
        }
    } else {
        let best = j.wiring(&obs, used);
        fit_residual = Some(best.residual);
        best_mice = best.mice;
        // A measured push fits both scales against the ruler instead.
        if used == [true, true] && evidence.hand_push.is_none() {
            j.relative_resolution(&obs, best_mice);
        }
    }
    let measured_counts_scale = j.hand_push(evidence, best_mice);
    let measured_spacing_mm = j.hand_turn(evidence, best_mice);
    let Judgement { mut findings, proposed, .. } = j;
    findings.sort_by_key(|f| match f.severity {
        Severity::Fault => 0,
        Severity::Warning => 1,
        Severity::Ok => 2,
    });
    let diff = crate::robot::toml_diff(robot, &proposed);
    Diagnosis {
        changed: proposed != *robot,
        findings,
        proposed,
        diff,
        fit_residual,
        measured_spacing_mm,
        measured_counts_scale,
    }
}

/// A diagnosis being built, step by step: what was found so far and the
/// description that would explain it.
struct Judgement<'a> {
    robot: &'a RobotDescription,
    mm_per_count: f64,
    findings: Vec<Finding>,
    proposed: RobotDescription,
    /// A wheel's direction line was found not to work: the wiring search
    /// cannot then call the motors fine.
    direction_fault: bool,
}

impl Judgement<'_> {
    fn say(&mut self, severity: Severity, text: String) {
        self.findings.push(Finding { severity, text });
    }

    /// Counts of both mice in the robot frame, mm, as the mice are described.
    fn to_mm(&self, c: [[i64; 2]; 2]) -> [Vec2; 2] {
        let k = self.mm_per_count;
        std::array::from_fn(|i| self.robot.mouse(i).to_robot(c[i][0] as f64 * k, c[i][1] as f64 * k))
    }

    /// A mouse that sends nothing, or counts while the robot stands still.
    fn mouse_health(&mut self, evidence: &Evidence) {
        for (i, silent) in evidence.mouse_silent.iter().enumerate() {
            if *silent {
                self.say(
                    Severity::Fault,
                    format!(
                        "mouse {} is not reporting (the MCU gets no packets from it): check its cable, its 5 V \
                         supply and its clock/data pins; the motion test needs both mice",
                        i + 1
                    ),
                );
            }
        }
        let quiet = self.to_mm(evidence.quiet);
        for (i, q) in quiet.iter().enumerate() {
            if q.norm() > 0.5 {
                self.say(
                    Severity::Warning,
                    format!(
                        "mouse {} counted {:.1} mm while the robot stood still: a noisy sensor, a loose \
                         mounting, or the robot was touched",
                        i + 1,
                        q.norm()
                    ),
                );
            }
        }
    }

    /// The tests in which the robot moved, and which mice saw the floor; a
    /// mouse that saw nothing and a wheel that moved nothing are findings.
    fn observations(&mut self, evidence: &Evidence) -> (Vec<Observed>, [bool; 2]) {
        let obs: Vec<Observed> = evidence
            .tests
            .iter()
            .map(|r| Observed {
                wheel: (r.test.wheel as usize - 1) & 3,
                sign: r.test.sign(),
                m: self.to_mm(r.counts),
            })
            .collect();
        // A mouse that saw (almost) nothing while the other saw motion does not
        // touch the floor; judge with the other one alone.
        let seen: [f64; 2] = std::array::from_fn(|i| obs.iter().map(|o| o.m[i].norm()).sum());
        let most = seen[0].max(seen[1]);
        let used: [bool; 2] = std::array::from_fn(|i| most > 1.0 && seen[i] > 0.05 * most);
        for i in 0..2 {
            if !used[i] && most > 1.0 {
                self.say(
                    Severity::Fault,
                    format!(
                        "mouse {} saw no motion ({:.1} mm in all tests, the other mouse {:.0} mm): it does not \
                         touch the floor, or its ball or sensor is stuck",
                        i + 1,
                        seen[i],
                        most
                    ),
                );
            }
        }
        // Tests in which the robot did not move say nothing about the wiring.
        let norms: Vec<f64> =
            obs.iter().map(|o| (0..2).filter(|&i| used[i]).map(|i| o.m[i].norm()).sum()).collect();
        let typical = {
            let mut n = norms.clone();
            n.sort_by(f64::total_cmp);
            n.get(n.len() / 2).copied().unwrap_or(0.0)
        };
        let moved: Vec<bool> = norms.iter().map(|n| *n > 0.3_f64.max(0.1 * typical)).collect();
        for wheel in 0..4 {
            let tests: Vec<usize> = (0..obs.len()).filter(|&t| obs[t].wheel == wheel).collect();
            if !tests.is_empty() && tests.iter().all(|&t| !moved[t]) && most > 1.0 {
                self.say(
                    Severity::Fault,
                    format!(
                        "wheel {} ({}) did not move the robot at PWM {}: its motor is not connected or not \
                         powered, its driver channel is dead, or the duty is inside its dead zone",
                        wheel + 1,
                        wheel_name(wheel),
                        evidence.pwm
                    ),
                );
            }
        }
        self.direction_lines(&obs, &moved, used);
        let obs = obs.into_iter().zip(&moved).filter(|(_, m)| **m).map(|(o, _)| o).collect();
        (obs, used)
    }

    /// A wheel that moves the robot the same way when driven forward and
    /// backward: its driver never sees its direction line change. No
    /// wiring of wheels explains that (the search's hypotheses are signed
    /// permutations), so it is said here, by name, as a fault.
    fn direction_lines(&mut self, obs: &[Observed], moved: &[bool], used: [bool; 2]) {
        let motion = |o: &Observed| (0..2).filter(|&i| used[i]).fold(Vec2::ZERO, |a, i| a + o.m[i]);
        for wheel in 0..4 {
            let way = |sign: f64| {
                (0..obs.len())
                    .filter(|&t| moved[t] && obs[t].wheel == wheel && obs[t].sign == sign)
                    .fold(Vec2::ZERO, |a, t| a + motion(&obs[t]))
            };
            let (fwd, back) = (way(1.0), way(-1.0));
            if fwd.norm() > 0.0 && back.norm() > 0.0 && fwd.dot(back) > 0.5 * fwd.norm() * back.norm() {
                self.direction_fault = true;
                self.say(
                    Severity::Fault,
                    format!(
                        "wheel {} ({}) moved the robot the same way when driven forward and backward: its \
                         driver's direction input never changes — its DIR wire is on another channel's pin or \
                         not connected (check the DIR pins against the pin map)",
                        wheel + 1,
                        wheel_name(wheel)
                    ),
                );
            }
        }
    }

    /// The wiring and mountings that explain the motion best (the module's
    /// method), proposed with their findings.
    fn wiring(&mut self, obs: &[Observed], used: [bool; 2]) -> Fit {
        let robot = self.robot;
        let sig: [[Vec2; 2]; 4] =
            std::array::from_fn(|a| signature(a, robot.geometry().lever_mm(), robot.mouse_spacing_mm));
        let total: f64 =
            obs.iter().map(|o| (0..2).filter(|&i| used[i]).map(|i| o.m[i].dot(o.m[i])).sum::<f64>()).sum();
        let mut fits = Vec::with_capacity(384 * 64);
        for w in Wiring::all() {
            for (a1, m1) in D4.iter().enumerate() {
                for (a2, m2) in D4.iter().enumerate() {
                    // A mouse that is not used keeps its described mounting.
                    if (!used[0] && a1 != 0) || (!used[1] && a2 != 0) {
                        continue;
                    }
                    let r = residual(obs, &sig, &w, [m1, m2], used) / total;
                    let changes = w.changes() + (a1 != 0) as usize + (a2 != 0) as usize;
                    fits.push(Fit { wiring: w, mice: [a1, a2], residual: r, changes });
                }
            }
        }
        let r_min = fits.iter().map(|f| f.residual).fold(f64::INFINITY, f64::min);
        let good_enough = 1.5 * r_min + 0.01;
        let best = fits
            .iter()
            .filter(|f| f.residual <= good_enough)
            .min_by(|a, b| a.changes.cmp(&b.changes).then(a.residual.total_cmp(&b.residual)))
            .copied()
            .expect("the best fit is good enough");
        if best.residual > 0.15 {
            self.say(
                Severity::Warning,
                format!(
                    "the motion fits no wiring well (residual {:.0} %): a wheel slipping, a roller jammed, \
                     a mouse not at its described place, or the wheel geometry far off; the proposal is \
                     a best guess",
                    best.residual * 100.0
                ),
            );
        }
        self.proposed.motors = rewire(&robot.motors, &best.wiring);
        wiring_findings(
            &robot.motors,
            &self.proposed.motors,
            &best.wiring,
            self.direction_fault,
            &mut self.findings,
        );
        for i in 0..2 {
            if !used[i] {
                continue;
            }
            let m = remount(&robot.mouse(i), &D4[best.mice[i]]);
            mount_finding(i, &D4[best.mice[i]], &mut self.findings);
            if i == 0 {
                self.proposed.mice.mouse1 = m;
            } else {
                self.proposed.mice.mouse2 = m;
            }
        }
        best
    }

    /// Both mice move alike along the robot's forward axis in any rigid
    /// motion: their ratio there is their relative resolution.
    fn relative_resolution(&mut self, obs: &[Observed], best_mice: [usize; 2]) {
        let corrected: Vec<[Vec2; 2]> =
            obs.iter().map(|o| std::array::from_fn(|i| mul(&transpose(&D4[best_mice[i]]), o.m[i]))).collect();
        let num: f64 = corrected.iter().map(|p| p[0].y * p[1].y).sum();
        let den: f64 = corrected.iter().map(|p| p[0].y * p[0].y).sum();
        let ratio = num / den;
        if den > 1.0 && ratio.is_finite() && (ratio - 1.0).abs() > 0.03 {
            let scale = round_to(self.proposed.mice.mouse2.counts_scale / ratio, 1e-3).clamp(0.5, 2.0);
            self.say(
                Severity::Fault,
                format!(
                    "mouse 2 counts {:+.1} % relative to mouse 1 along the forward axis: its \
                     counts_scale should be {scale} (mouse 1 is the reference; check both against a \
                     ruler)",
                    (ratio - 1.0) * 100.0
                ),
            );
            self.proposed.mice.mouse2.counts_scale = scale;
        }
    }

    /// Each mouse's scale from the measured push (`scale`), if one was made.
    fn hand_push(&mut self, evidence: &Evidence, best_mice: [usize; 2]) -> Option<[f64; 2]> {
        let Some(push) = evidence.hand_push else {
            if !evidence.tests.is_empty() {
                self.say(Severity::Warning, "no measured push: the mice's scale was not checked".into());
            }
            return None;
        };
        let m = self.to_mm(push.counts);
        let travel_mm: [Vec2; 2] = std::array::from_fn(|i| mul(&transpose(&D4[best_mice[i]]), m[i]));
        let described = [self.robot.mice.mouse1.counts_scale, self.robot.mice.mouse2.counts_scale];
        let fit = match (Push { travel_mm, length_mm: push.length_mm, described }).fit() {
            Ok(f) => f,
            Err(e) => {
                self.say(Severity::Warning, format!("the measured push measured nothing: {e}"));
                return None;
            }
        };
        if fit.disagreement_mm > 0.02 * push.length_mm {
            self.say(
                Severity::Warning,
                format!(
                    "during the push the mice's travels differ by {:.1} mm: the robot turned or a mouse \
                     slipped; the scales are a best guess, push it along a straight edge and repeat",
                    fit.disagreement_mm
                ),
            );
        }
        for (i, (&fitted, &was)) in fit.scales.iter().zip(&described).enumerate() {
            // To 0.1 %, written as it reads (0.953, not 0.9530000000000001).
            let rounded = ((fitted * 1000.0).round() / 1000.0).clamp(0.5, 2.0);
            let off = fitted / was - 1.0;
            if off.abs() > SCALE_TOLERANCE {
                self.say(
                    Severity::Fault,
                    format!(
                        "mouse {} counts {:+.1} % of the {:.0} mm pushed: counts_scale = {rounded}",
                        i + 1,
                        (was / fitted - 1.0) * 100.0,
                        push.length_mm
                    ),
                );
                if i == 0 {
                    self.proposed.mice.mouse1.counts_scale = rounded;
                } else {
                    self.proposed.mice.mouse2.counts_scale = rounded;
                }
            } else {
                self.say(
                    Severity::Ok,
                    format!(
                        "mouse {} scale: the push measured {fitted:.3}, the described {was} holds",
                        i + 1
                    ),
                );
            }
        }
        Some(fit.scales)
    }

    /// The mouse spacing from the hand turn (module docs), if one was made
    /// and looks like one full turn.
    fn hand_turn(&mut self, evidence: &Evidence, best_mice: [usize; 2]) -> Option<f64> {
        let Some(c) = evidence.hand_turn else {
            if !evidence.tests.is_empty() {
                self.say(Severity::Warning, "no hand turn: the mouse spacing was not checked".into());
            }
            return None;
        };
        let robot = self.robot;
        let m = self.to_mm(c);
        let p: [Vec2; 2] = std::array::from_fn(|i| mul(&transpose(&D4[best_mice[i]]), m[i]));
        let rel1 = self.proposed.mice.mouse1.counts_scale / robot.mice.mouse1.counts_scale;
        let rel = self.proposed.mice.mouse2.counts_scale / robot.mice.mouse2.counts_scale;
        let across = p[0].x * rel1 - p[1].x * rel;
        let along = p[1].y * rel - p[0].y * rel1;
        let turns = across.abs() / (std::f64::consts::TAU * robot.mouse_spacing_mm);
        if !(0.5..=2.0).contains(&turns) {
            self.say(
                Severity::Warning,
                format!(
                    "the hand turn measured {:.0}° (with the described spacing), not one full turn: \
                     the spacing was not measured; turn the robot exactly once and repeat",
                    turns * 360.0
                ),
            );
            return None;
        }
        let d = across.abs() / std::f64::consts::TAU;
        if along.abs() > 0.1 * across.abs() {
            self.say(
                Severity::Warning,
                format!(
                    "during the hand turn the mice moved {along:.1} mm apart along the forward axis: \
                     mouse 2 may not be straight ahead of mouse 1, or a mouse slipped"
                ),
            );
        }
        let described = robot.mouse_spacing_mm;
        if (d - described).abs() > (0.01 * described).max(0.5) {
            let rounded = round_to(d, 0.1);
            self.say(
                Severity::Fault,
                format!(
                    "the mice are {rounded} mm apart, not {described} mm as described: \
                     mouse_spacing_mm = {rounded}"
                ),
            );
            self.proposed.mouse_spacing_mm = rounded;
        } else {
            self.say(
                Severity::Ok,
                format!("mouse spacing: measured {d:.1} mm, the described {described} mm holds"),
            );
        }
        Some(d)
    }
}

fn round_to(v: f64, step: f64) -> f64 {
    (v / step).round() * step
}

/// The description's wiring corrected by what was found.
#[cfg(test)]
mod tests {
    use super::*;
    use crate::doctor::procedure::{HandPush, MotionTest, TestRecord};
    use crate::robot::description::MotorWiring;

    /// What the mice of a robot built as `truth` would count in each test
    /// when it is driven as `described` says (1 mm of surface travel per test).
    fn evidence(described: &RobotDescription, truth: &RobotDescription, hand_turn: bool) -> Evidence {
        let lever = truth.geometry().lever_mm();
        let counts = |d: [Vec2; 2]| -> [[i64; 2]; 2] {
            std::array::from_fn(|i| {
                let (sx, sy) = truth.mouse(i).to_sensor(d[i]);
                [(sx * 100.0).round() as i64, (sy * 100.0).round() as i64]
            })
        };
        let tests = MotionTest::ALL
            .iter()
            .map(|&test| {
                let channels = described.to_channels(test.duties(100));
                let wheels = truth.to_wheels(channels).map(|d| d as f64 * 0.05);
                let t = truth.geometry().forward(wheels);
                let _ = lever;
                let m1 = t.v_mm_s;
                let m2 = Vec2::new(m1.x - t.omega_rad_s * truth.mouse_spacing_mm, m1.y);
                TestRecord { test, counts: counts([m1, m2]) }
            })
            .collect();
        let turn = std::f64::consts::TAU;
        Evidence {
            tests,
            hand_turn: hand_turn
                .then(|| counts([Vec2::ZERO, Vec2::new(-turn * truth.mouse_spacing_mm, 0.0)])),
            hand_push: Some(HandPush { counts: counts([Vec2::new(0.0, 300.0); 2]), length_mm: 300.0 }),
            ..Evidence::default()
        }
    }

    fn check(truth: RobotDescription, words: &str) {
        let described = RobotDescription::default();
        let d = diagnose(&evidence(&described, &truth, true), &described, 10.0);
        let text: Vec<&str> = d.findings.iter().map(|f| f.text.as_str()).collect();
        assert!(text.iter().any(|t| t.contains(words)), "{words:?} not in {text:#?}");
        assert_eq!(d.proposed.motors, truth.motors, "{text:#?}");
        for i in 0..2 {
            let (a, b) = (d.proposed.mouse(i).axes(), truth.mouse(i).axes());
            assert!((a.0 - b.0).norm() < 1e-9 && (a.1 - b.1).norm() < 1e-9, "mouse {i}: {text:#?}");
        }
        assert!((d.proposed.mouse_spacing_mm - truth.mouse_spacing_mm).abs() < 0.2);
        // The search predicts with the described spacing: a wrong one leaves a little.
        assert!(d.changed && d.fit_residual.unwrap() < 0.01, "{:?}", d.fit_residual);
    }

    #[test]
    fn a_robot_as_described_passes_with_no_change() {
        let r = RobotDescription::default();
        let d = diagnose(&evidence(&r, &r, true), &r, 10.0);
        assert!(!d.changed, "{:#?}", d.findings);
        assert!(d.findings.iter().all(|f| f.severity == Severity::Ok), "{:#?}", d.findings);
        assert!(d.diff.is_empty());
        assert!((d.measured_spacing_mm.unwrap() - 100.0).abs() < 0.1);
    }

    #[test]
    fn the_push_proposes_each_mouse_scale_and_the_turn_uses_them() {
        let described = RobotDescription::default();
        let mut truth = described.clone();
        truth.mice.mouse1.counts_scale = 1.05;
        truth.mice.mouse2.counts_scale = 1.05;
        let d = diagnose(&evidence(&described, &truth, true), &described, 10.0);
        assert_eq!(d.measured_counts_scale.map(|s| s.map(|k| (k * 1e3).round() / 1e3)), Some([1.05, 1.05]));
        assert_eq!((d.proposed.mice.mouse1.counts_scale, d.proposed.mice.mouse2.counts_scale), (1.05, 1.05));
        assert!(d.diff.contains("+counts_scale = 1.05"), "{}", d.diff);
        // Both mice alike: the relative check saw nothing; only the ruler can.
        assert!((d.measured_spacing_mm.unwrap() - 100.0).abs() < 0.1, "{:?}", d.measured_spacing_mm);
        let without = Evidence { hand_push: None, ..evidence(&described, &truth, true) };
        let d = diagnose(&without, &described, 10.0);
        assert_eq!(d.proposed.mice.mouse1.counts_scale, 1.0);
        assert!(d.findings.iter().any(|f| f.text.contains("no measured push")));
        let d_mm = d.measured_spacing_mm.unwrap();
        assert!((d_mm - 100.0 / 1.05).abs() < 0.2, "a 5 % scale is a 5 % spacing: {d_mm}");
    }

    #[test]
    fn each_wiring_fault_is_named_and_fixed() {
        let mut t = RobotDescription::default();
        t.motors.wheel3.inverted = true;
        check(t, "wheel 3 (rear-right) turns the wrong way");

        let mut t = RobotDescription::default();
        t.motors.wheel1.channel = 1;
        t.motors.wheel2.channel = 0;
        check(t, "wheels 1 (front-right) and 2 (front-left) are swapped");

        let mut t = RobotDescription::default();
        t.mice.mouse2.rotation_deg = 90.0;
        check(t, "mouse 2 is turned");

        let mut t = RobotDescription::default();
        t.mice.mouse1.mirror_x = true;
        check(t, "mouse 1 is mirrored");

        check(RobotDescription { mouse_spacing_mm: 80.0, ..Default::default() }, "80 mm apart, not 100 mm");

        let mut t = RobotDescription::default();
        t.motors.wheel4 = MotorWiring { channel: 1, inverted: true };
        t.motors.wheel2 = MotorWiring { channel: 3, inverted: false };
        t.mice.mouse1.rotation_deg = -90.0;
        check(t, "wheels 2 (front-left) and 4 (rear-left) are swapped");
    }

    #[test]
    fn a_dead_wheel_and_a_lifted_mouse_are_reported() {
        let r = RobotDescription::default();
        let mut e = evidence(&r, &r, false);
        for t in e.tests.iter_mut().filter(|t| t.test.wheel == 2) {
            t.counts = [[0; 2]; 2];
        }
        let d = diagnose(&e, &r, 10.0);
        assert!(
            d.findings.iter().any(|f| f.text.starts_with("wheel 2 (front-left) did not move")),
            "{:#?}",
            d.findings
        );
        assert_eq!(d.proposed.motors, r.motors, "an unmoved wheel keeps its wiring");

        let mut e = evidence(&r, &r, false);
        for t in &mut e.tests {
            t.counts[1] = [0, 0];
        }
        let d = diagnose(&e, &r, 10.0);
        assert!(d.findings.iter().any(|f| f.text.starts_with("mouse 2 saw no motion")), "{:#?}", d.findings);
    }

    #[test]
    fn mice_on_each_others_pins_are_named_not_taken_for_a_wheel_swap() {
        let r = RobotDescription::default();
        let d = diagnose(&evidence(&r, &r, false).with_mice_swapped(), &r, 10.0);
        assert!(d.findings[0].text.starts_with("mouse 1 and mouse 2 are swapped"), "{:#?}", d.findings);
        let faults = d.findings.iter().filter(|f| f.severity == Severity::Fault).count();
        assert_eq!(faults, 1, "nothing else is wrong: {:#?}", d.findings);
        assert!(!d.changed, "the description is right; the cables are not: {}", d.diff);
    }

    #[test]
    fn a_wheel_whose_direction_never_changes_is_a_fault() {
        let r = RobotDescription::default();
        let mut e = evidence(&r, &r, false);
        let forward = e.tests.iter().find(|t| t.test.wheel == 1 && t.test.sign() > 0.0).unwrap().counts;
        for t in e.tests.iter_mut().filter(|t| t.test.wheel == 1) {
            t.counts = forward;
        }
        let d = diagnose(&e, &r, 10.0);
        let said = |d: &Diagnosis| {
            d.findings.iter().any(|f| f.severity == Severity::Fault && f.text.contains("the same way"))
        };
        assert!(said(&d), "{:#?}", d.findings);
        assert!(
            d.findings[0].text.starts_with("wheel 1 (front-right) moved the robot the same way"),
            "{:#?}",
            d.findings
        );
        assert!(
            !d.findings.iter().any(|f| f.text.starts_with("motors:")),
            "the motors are not fine: {:#?}",
            d.findings
        );
        assert!(
            !said(&diagnose(&evidence(&r, &r, false), &r, 10.0)),
            "a robot as described has no such fault"
        );
    }

    #[test]
    fn the_diff_shows_only_what_changes() {
        let mut t = RobotDescription::default();
        t.motors.wheel3.inverted = true;
        let r = RobotDescription::default();
        let d = diagnose(&evidence(&r, &t, false), &r, 10.0);
        assert_eq!(d.diff, "[motors.wheel3]\n-inverted = false\n+inverted = true\n");
    }
}
