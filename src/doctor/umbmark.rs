//! UMBmark (Borenstein & Feng, 1996): the systematic error of the mice's
//! dead reckoning from a square driven clockwise and counter-clockwise,
//! and the corrections to the description that explain it. Sans-IO: the
//! square is a sequence of go-to targets, the analysis a function of the
//! return errors.
//!
//! **The square.** From its start the robot drives `L` straight ahead,
//! turns 90° on the spot (left counter-clockwise, right clockwise), four
//! times, and stops where its estimate says it began. The return error is
//! where it really is minus where its estimate is, in the start's frame
//! (x to the right of the start heading, y ahead). Each direction's runs
//! give a centroid; E_max,syst is the larger centroid distance. Both
//! directions are needed: an error that turns the robot too far at each
//! corner and one that bends each side add in one direction and cancel in
//! the other.
//!
//! **What the mice can get wrong, and how it shows.** The heading is
//! `dφ = (dx₁ − dx₂)/D` (`docs/method.md` §2), so:
//! - a wrong D, or mouse 2 counting long or short across the robot, scales
//!   every turn the estimate sees by `k = D_true / D_described` (or mouse 2's
//!   described scale over its true one): a 90° turn in the estimate is
//!   `90°/k` on the floor. The square cannot tell the two causes apart; the
//!   doctor's measured push can (it fits the scale), so the correction is
//!   given as the D that makes turns right with the scales in use;
//! - mouse 2 mounted `δ` counter-clockwise from its described angle counts
//!   part of every forward millimetre across the robot, a false turn of
//!   `sin δ / D` per mm that the heading loop cancels by really turning:
//!   every side is an arc of curvature `κ = sin δ / (k·D)`.
//!
//! The model drives its square on the floor with `k` and `κ` and returns
//! the error each direction would show; the two are fitted to the measured
//! centroids (four numbers, two unknowns) by Gauss–Newton. A mouse 1
//! turned by a small angle both bends and skews the path, which this model
//! does not separate; a mouse 1 scale error closes the square anyway.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::bound::{Bound, SettingError};
use crate::control::goto::Target;
use crate::geometry::{Pose, Vec2, wrap_deg_180};
use crate::robot::RobotDescription;

/// The square's side, mm.
pub const SIDE_MM: Bound = Bound::closed("side_mm", 200.0, 5000.0);
/// Runs per direction.
pub const RUNS: Bound = Bound::closed("runs", 1.0, 20.0);

/// Which way the square is driven.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Turning right at each corner.
    Cw,
    /// Turning left at each corner.
    Ccw,
}

impl Direction {
    /// +1 counter-clockwise, −1 clockwise.
    pub fn sign(self) -> f64 {
        match self {
            Direction::Cw => -1.0,
            Direction::Ccw => 1.0,
        }
    }
}

/// One square, leg by leg: a straight leg to the next corner, then a turn
/// on the spot to the next side's heading; eight go-tos.
#[derive(Debug, Clone)]
pub struct Square {
    start: Pose,
    side_mm: f64,
    dir: Direction,
    leg: usize,
}

impl Square {
    /// A square from `start` (the estimate's pose).
    pub fn new(start: Pose, side_mm: f64, dir: Direction) -> Self {
        Self { start, side_mm, dir, leg: 0 }
    }

    /// Where it began.
    pub fn start(&self) -> Pose {
        self.start
    }

    /// The next go-to from the robot's estimated pose `now`, or `None` when
    /// the square is done.
    pub fn next(&mut self, now: Pose) -> Option<Target> {
        if self.leg >= 8 {
            return None;
        }
        let side = self.leg / 2 + 1;
        let s = self.dir.sign();
        // Corners in the start's frame: ahead, then to the turning side.
        let corners = [Vec2::new(0.0, 1.0), Vec2::new(-s, 1.0), Vec2::new(-s, 0.0), Vec2::ZERO];
        let corner = self.start.pos + self.start.to_world(corners[side - 1].scale(self.side_mm));
        let now_deg = now.heading_rad.to_degrees();
        let target = if self.leg.is_multiple_of(2) {
            Target { x_mm: corner.x, y_mm: corner.y, heading_deg: None }
        } else {
            let want = self.start.heading_rad.to_degrees() + s * 90.0 * side as f64;
            Target {
                x_mm: corner.x,
                y_mm: corner.y,
                heading_deg: Some(now_deg + wrap_deg_180(want - now_deg)),
            }
        };
        self.leg += 1;
        Some(target)
    }
}

/// Where the robot really went minus where its estimate went, from the
/// start, in the start's frame (x right, y ahead), mm.
pub fn return_error(est_start: Pose, est_end: Pose, true_start: Pose, true_end: Pose) -> Vec2 {
    true_start.to_robot(true_end.pos - true_start.pos) - est_start.to_robot(est_end.pos - est_start.pos)
}

/// The runs of one direction.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct DirectionResult {
    /// Each run's return error `[x, y]`, mm.
    pub errors_mm: Vec<[f64; 2]>,
    /// Their centroid `[x, y]`, mm.
    pub centroid_mm: [f64; 2],
    /// The centroid's distance from the start, mm.
    pub r_cg_mm: f64,
}

impl DirectionResult {
    fn of(errors: &[Vec2]) -> Self {
        let n = errors.len().max(1) as f64;
        let c = errors.iter().fold(Vec2::ZERO, |a, e| a + *e).scale(1.0 / n);
        Self {
            errors_mm: errors.iter().map(|e| [e.x, e.y]).collect(),
            centroid_mm: [c.x, c.y],
            r_cg_mm: c.norm(),
        }
    }
}

/// The systematic errors the model fitted, and the description that
/// removes them.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct Corrections {
    /// `k`: the estimate's turn over the true turn (1 = right).
    pub turn_scale: f64,
    /// `κ`: how much each side bends on the floor, ° per metre (positive
    /// counter-clockwise).
    pub bend_deg_per_m: f64,
    /// The mouse spacing that makes the turns right, mm (D × k).
    pub mouse_spacing_mm: f64,
    /// Mouse 2's mount angle that removes the bend, degrees.
    pub mouse2_rotation_deg: f64,
    /// E_max,syst the fitted model predicts with these corrections' values
    /// rounded as proposed, mm (what the model cannot explain is left).
    pub unexplained_mm: f64,
}

/// What a bidirectional square says.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct Umbmark {
    /// The side, mm.
    pub side_mm: f64,
    /// Clockwise runs.
    pub cw: DirectionResult,
    /// Counter-clockwise runs.
    pub ccw: DirectionResult,
    /// max(r_cg,cw, r_cg,ccw), mm: UMBmark's measure of systematic error.
    pub e_max_syst_mm: f64,
    /// The fitted errors and their corrections.
    pub corrections: Corrections,
    /// The description with the corrections applied.
    pub proposed: RobotDescription,
    /// `proposed` against the description in use, as TOML lines.
    pub diff: String,
}

/// Why the runs cannot be analysed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UmbmarkError {
    /// A setting out of its bounds.
    #[error(transparent)]
    Setting(#[from] SettingError),
    /// No runs in a direction.
    #[error("no {0} runs: UMBmark needs both directions")]
    NoRuns(&'static str),
    /// A return error that is not a number.
    #[error("a {0} return error is not a finite number")]
    NotFinite(&'static str),
}

/// Where a square driven perfectly in the estimate ends on the floor, with
/// every turn `1/k` of the estimate's and each side bent by `kappa` (rad
/// per mm): the return error the model predicts.
pub fn predict(k: f64, kappa: f64, side_mm: f64, dir: Direction) -> Vec2 {
    let (mut pos, mut h) = (Vec2::ZERO, 0.0f64);
    for _ in 0..4 {
        let turn = kappa * side_mm;
        pos += if turn.abs() < 1e-12 {
            Vec2::new(-h.sin(), h.cos()).scale(side_mm)
        } else {
            Vec2::new((h + turn).cos() - h.cos(), (h + turn).sin() - h.sin()).scale(1.0 / kappa)
        };
        h += turn + dir.sign() * std::f64::consts::FRAC_PI_2 / k;
    }
    pos
}

/// Fits `(k, κ)` to the two centroids by Gauss–Newton from `(1, 0)`.
fn fit(side_mm: f64, cw: Vec2, ccw: Vec2) -> (f64, f64) {
    let residual = |p: [f64; 2]| -> [f64; 4] {
        let (a, b) =
            (predict(p[0], p[1], side_mm, Direction::Cw), predict(p[0], p[1], side_mm, Direction::Ccw));
        [a.x - cw.x, a.y - cw.y, b.x - ccw.x, b.y - ccw.y]
    };
    let cost = |r: [f64; 4]| r.iter().map(|v| v * v).sum::<f64>();
    // κ in rad per mm is tiny; fit it as rad per metre.
    let to_model = |p: [f64; 2]| [p[0], p[1] * 1e-3];
    let mut p = [1.0, 0.0];
    let mut r = residual(to_model(p));
    for _ in 0..50 {
        let h = [1e-7, 1e-7];
        let mut j = [[0.0; 2]; 4];
        for c in 0..2 {
            let mut q = p;
            q[c] += h[c];
            let rq = residual(to_model(q));
            for i in 0..4 {
                j[i][c] = (rq[i] - r[i]) / h[c];
            }
        }
        // Normal equations, 2×2.
        let (mut a, mut g) = ([[0.0; 2]; 2], [0.0; 2]);
        for i in 0..4 {
            for c in 0..2 {
                g[c] += j[i][c] * r[i];
                for d in 0..2 {
                    a[c][d] += j[i][c] * j[i][d];
                }
            }
        }
        let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
        if det.abs() < 1e-18 {
            break;
        }
        let step = [(a[1][1] * g[0] - a[0][1] * g[1]) / det, (a[0][0] * g[1] - a[1][0] * g[0]) / det];
        let mut t = 1.0;
        let mut improved = false;
        while t > 1e-4 {
            let q = [p[0] - t * step[0], p[1] - t * step[1]];
            let rq = residual(to_model(q));
            if cost(rq) < cost(r) {
                (p, r, improved) = (q, rq, true);
                break;
            }
            t *= 0.5;
        }
        if !improved || step[0].abs() < 1e-12 {
            break;
        }
    }
    (p[0], p[1] * 1e-3)
}

/// The analysis of the runs of both directions on a square of `side_mm`,
/// for a robot described as `robot`.
pub fn analyse(
    side_mm: f64,
    cw: &[Vec2],
    ccw: &[Vec2],
    robot: &RobotDescription,
) -> Result<Umbmark, UmbmarkError> {
    SIDE_MM.check(side_mm)?;
    for (runs, name) in [(cw, "clockwise"), (ccw, "counter-clockwise")] {
        if runs.is_empty() {
            return Err(UmbmarkError::NoRuns(name));
        }
        if runs.iter().any(|e| !(e.x.is_finite() && e.y.is_finite())) {
            return Err(UmbmarkError::NotFinite(name));
        }
    }
    let (cw, ccw) = (DirectionResult::of(cw), DirectionResult::of(ccw));
    let centroid = |d: &DirectionResult| Vec2::new(d.centroid_mm[0], d.centroid_mm[1]);
    let (k, kappa) = fit(side_mm, centroid(&cw), centroid(&ccw));
    let d = robot.mouse_spacing_mm;
    // D to 0.1 mm, the angle to 0.01° (a bend of 0.3°/m is 0.03° at D = 100
    // mm); `+ 0.0` writes −0.0 as 0.0.
    let spacing = ((d * k * 10.0).round() / 10.0).clamp(10.0, 2000.0) + 0.0;
    let sin_delta = (kappa * k * d).clamp(-1.0, 1.0);
    let described_deg = robot.mice.mouse2.rotation_deg;
    let rotation = ((described_deg + sin_delta.asin().to_degrees()) * 100.0).round() / 100.0 + 0.0;
    // What is left once the rounded corrections are in: the model's turn
    // scale and bend with the proposed values, against the centroids.
    let k_left = k * d / spacing;
    let delta_left = sin_delta.asin() - (rotation - described_deg).to_radians();
    let kappa_left = delta_left.sin() / (k_left * spacing);
    let unexplained = |dir, c: Vec2| {
        (c - predict(k, kappa, side_mm, dir) + predict(k_left, kappa_left, side_mm, dir)).norm()
    };
    let unexplained_mm =
        unexplained(Direction::Cw, centroid(&cw)).max(unexplained(Direction::Ccw, centroid(&ccw)));
    let mut proposed = robot.clone();
    proposed.mouse_spacing_mm = spacing;
    proposed.mice.mouse2.rotation_deg = rotation;
    Ok(Umbmark {
        side_mm,
        e_max_syst_mm: cw.r_cg_mm.max(ccw.r_cg_mm),
        cw,
        ccw,
        corrections: Corrections {
            turn_scale: k,
            bend_deg_per_m: (kappa * 1e3).to_degrees(),
            mouse_spacing_mm: spacing,
            mouse2_rotation_deg: rotation,
            unexplained_mm,
        },
        diff: crate::robot::toml_diff(robot, &proposed),
        proposed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_perfect_robot_returns_and_a_wrong_turn_shows_opposite_ways() {
        for dir in [Direction::Cw, Direction::Ccw] {
            assert!(predict(1.0, 0.0, 1000.0, dir).norm() < 1e-9);
        }
        // Turns 5 % short (k = 1.05): the square does not close, and the
        // two directions err mirror-wise across the start's forward axis.
        let (a, b) = (predict(1.05, 0.0, 1000.0, Direction::Cw), predict(1.05, 0.0, 1000.0, Direction::Ccw));
        assert!(a.norm() > 100.0, "{a:?}");
        assert!((a.x + b.x).abs() < 1e-6 && (a.y - b.y).abs() < 1e-6, "{a:?} {b:?}");
        // A bend alone errs to the same side in both directions, mirrored
        // along the start's forward axis: what tells it from a wrong turn.
        let (a, b) = (predict(1.0, 1e-5, 1000.0, Direction::Cw), predict(1.0, 1e-5, 1000.0, Direction::Ccw));
        assert!(a.norm() > 10.0, "{a:?}");
        assert!((a.x - b.x).abs() < 0.1 * a.norm() && (a.y + b.y).abs() < 0.1 * a.norm(), "{a:?} {b:?}");
    }

    #[test]
    fn the_fit_recovers_a_turn_scale_and_a_bend_and_proposes_the_fix() {
        let robot = RobotDescription::default();
        // D really 95 mm (k = 0.95) and mouse 2 turned 2°.
        let k = 0.95;
        let kappa = 2f64.to_radians().sin() / (k * robot.mouse_spacing_mm);
        let cw = [predict(k, kappa, 1000.0, Direction::Cw)];
        let ccw = [predict(k, kappa, 1000.0, Direction::Ccw)];
        let u = analyse(1000.0, &cw, &ccw, &robot).unwrap();
        assert!((u.corrections.turn_scale - k).abs() < 1e-6, "{:?}", u.corrections);
        assert!((u.corrections.mouse_spacing_mm - 95.0).abs() < 1e-9, "{:?}", u.corrections);
        assert!((u.corrections.mouse2_rotation_deg - 2.0).abs() < 1e-9, "{:?}", u.corrections);
        assert!(u.corrections.unexplained_mm < 1.0, "{:?}", u.corrections);
        assert!(u.e_max_syst_mm > 100.0);
        assert!(
            u.diff.contains("+mouse_spacing_mm = 95.0") && u.diff.contains("+rotation_deg = 2.0"),
            "{}",
            u.diff
        );
    }

    #[test]
    fn the_square_is_eight_go_tos_that_end_where_it_began() {
        let start = Pose { pos: Vec2::new(10.0, 20.0), heading_rad: 90f64.to_radians() };
        let mut sq = Square::new(start, 500.0, Direction::Cw);
        let mut now = start;
        let mut targets = Vec::new();
        while let Some(t) = sq.next(now) {
            now = Pose {
                pos: Vec2::new(t.x_mm, t.y_mm),
                heading_rad: t.heading_deg.map_or(now.heading_rad, f64::to_radians),
            };
            targets.push(t);
        }
        assert_eq!(targets.len(), 8);
        // Facing −x (90° counter-clockwise from +y), 500 mm ahead is (−490, 20).
        assert!((targets[0].x_mm + 490.0).abs() < 1e-9 && (targets[0].y_mm - 20.0).abs() < 1e-9);
        assert_eq!(targets[1].heading_deg, Some(0.0), "a right turn from 90° faces +y");
        assert!((now.pos - start.pos).norm() < 1e-9);
        assert!(
            (now.heading_rad.to_degrees() - (90.0 - 360.0)).abs() < 1e-9,
            "{}",
            now.heading_rad.to_degrees()
        );
    }

    #[test]
    fn return_errors_are_taken_in_the_start_frame_and_bad_input_is_named() {
        let facing_x = Pose { pos: Vec2::ZERO, heading_rad: (-90f64).to_radians() };
        let end_true = Pose { pos: Vec2::new(3.0, 0.0), ..facing_x };
        let e = return_error(facing_x, facing_x, facing_x, end_true);
        assert!((e.y - 3.0).abs() < 1e-9 && e.x.abs() < 1e-9, "3 mm ahead of a start facing +x: {e:?}");
        let r = RobotDescription::default();
        assert_eq!(analyse(1000.0, &[], &[Vec2::ZERO], &r).unwrap_err(), UmbmarkError::NoRuns("clockwise"));
        assert!(analyse(50.0, &[Vec2::ZERO], &[Vec2::ZERO], &r).unwrap_err().to_string().contains("side_mm"));
        let nan = [Vec2::new(f64::NAN, 0.0)];
        assert!(
            analyse(1000.0, &[Vec2::ZERO], &nan, &r).unwrap_err().to_string().contains("counter-clockwise")
        );
    }
}
