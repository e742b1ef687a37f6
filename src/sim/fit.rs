//! A twin of *your* robot, fitted from a calibration's step responses.
//!
//! The calibration already fits each actuation's PWM(v) curve and dead
//! zone; the same steps also say how the drivetrain moves in time and how a
//! diagonal drive turns:
//!
//! - **dead time and motor lag**: each step's displacement along its
//!   actuation's direction is fitted, over all moving steps at once, by the
//!   twin's own model — nothing for a dead time `d`, then a first-order lag
//!   `τ` toward a steady speed `v`: `s(t) = v·(t′ − τ·(1 − e^(−t′/τ)))`,
//!   `t′ = t − d` — by a grid search over (d, τ) with each step's `v` solved
//!   in closed form. What is observed also holds the command's trip to the
//!   MCU and the age of the latest mouse sample ([`PIPELINE_S`]), which the
//!   twin adds again, so it is taken off `d`;
//! - **pair imbalance**: only one pair drives in a step, and both of its
//!   wheels push along the same diagonal, so a speed difference between them
//!   only turns the robot. Turning at a steady ω while moving bends the path
//!   so that its chord points ω·T/2 off the diagonal; from ω and the pair's
//!   speed follows the imbalance ε (one wheel at 1 + ε, its partner at 1 − ε).
//!
//! - **the measured speeds themselves**: the linearizer inverts the cubic
//!   fitted through the steps, and on the robot it meets the motors'
//!   departures from that cubic. A twin built from the cubic alone would be
//!   inverted perfectly (and predicted `lag_plus`'s IAE at a third of the
//!   robot's), so the twin runs at each step's measured speed, interpolated
//!   between the PWMs measured. (Each motor's own dead zone, which a pair's
//!   steps cannot separate, is what it still lacks: `docs/twin.md`.)
//!
//! The result is an ideal-preset twin (no effects beyond those it measured)
//! with the calibrated curves, the measured speeds, lag, dead time and imbalance.

use serde::Serialize;

use super::config::TwinConfig;
use crate::calibrate::file::CalibrationFile;
use crate::calibrate::step::StepRecord;
use crate::geometry::Vec2;
use crate::robot::{Actuation, Pair, RobotDescription, SQRT_2};

/// Command to MCU plus the mean age of the latest mouse sample, s: part of
/// what a step's trace shows as dead time, and added by the twin itself.
pub const PIPELINE_S: f64 = 0.0035;

/// What was fitted, with the twin built from it.
#[derive(Debug, Clone, Serialize)]
pub struct PlantFit {
    /// Dead time of the drivetrain, ms.
    pub dead_time_ms: f64,
    /// First-order motor time constant, ms.
    pub motor_tau_ms: f64,
    /// RMS residual of the time-response fit, mm.
    pub response_rms_mm: f64,
    /// Within-pair imbalance `[W1W4, W2W3]` (wheel 1 resp. 2 at 1 + ε).
    pub pair_imbalance: [f64; 2],
    /// Steps the fit used.
    pub steps: usize,
    /// The twin.
    #[serde(skip)]
    pub twin: TwinConfig,
}

/// Why a plant could not be fitted.
#[derive(Debug, thiserror::Error)]
pub enum PlantFitError {
    /// Too few steps that moved.
    #[error("the calibration holds {0} moving steps with their traces; at least 8 are needed")]
    TooFewSteps(usize),
    /// The curves do not make a linearizer.
    #[error(transparent)]
    File(#[from] crate::calibrate::file::CalibrationError),
}

/// Fits the plant of the robot described by `robot` from `file`'s steps.
pub fn fit_plant(file: &CalibrationFile, robot: &RobotDescription) -> Result<PlantFit, PlantFitError> {
    file.linearizer()?;
    let usable: Vec<&StepRecord> = file
        .steps
        .iter()
        .filter(|s| s.wheel.is_none() && s.moved && !s.outlier && s.v_mm_s > 3.0 && s.trace.len() > 10)
        .collect();
    if usable.len() < 8 {
        return Err(PlantFitError::TooFewSteps(usable.len()));
    }
    let curves: Vec<Vec<(f64, f64)>> = usable
        .iter()
        .map(|s| {
            let dir = s.actuation.direction();
            s.trace
                .iter()
                .filter(|p| p[0] <= s.step_s + 1e-9)
                .map(|p| (p[0], Vec2::new(p[1], p[2]).dot(dir)))
                .collect()
        })
        .collect();
    let (d, tau, sse, n) = fit_response(&curves);
    let lever = robot.geometry().lever_mm();
    let pair_imbalance = [Pair::W1W4, Pair::W2W3].map(|pair| {
        let mut eps: Vec<f64> = usable
            .iter()
            .filter(|s| s.actuation.pair() == pair && s.t_s.is_some())
            .filter_map(|s| imbalance(s, lever))
            .collect();
        median(&mut eps).unwrap_or(0.0)
    });

    // Only what the steps show: adding the realistic preset's magnitudes
    // for what they cannot (roller friction, acceleration slip, sag) made
    // the predictions worse, not better (see `tests/calibration.rs`).
    let mut twin = TwinConfig::ideal();
    twin.robot = robot.clone();
    for a in Actuation::ALL {
        let e = file.actuations.get(a);
        twin.actuators.cubics[a.index()] = crate::control::linearizer::Cubic::new(e.coeffs);
        twin.actuators.dead_zone_pwm[a.index()] = e.dead_zone_pwm;
    }
    let dead_time_ms = ((d - PIPELINE_S) * 1e3).max(0.0);
    twin.actuators.dead_time_ms = dead_time_ms;
    twin.actuators.motor_tau_ms = tau * 1e3;
    twin.actuators.pair_imbalance_fixed = Some(pair_imbalance);
    twin.actuators.measured_v_mm_s = Some(measured_speeds(file));
    // Single-wheel steps say what each motor does: its own dead zone each
    // way and its speeds, imbalance included.
    if let Some(w) = wheel_speeds(file) {
        twin.actuators.wheel_v_mm_s = Some(w);
        twin.actuators.pair_imbalance_fixed = Some([0.0, 0.0]);
        twin.actuators.roller_breakaway_mm_s = roller_breakaway(file).unwrap_or(0.0);
    }
    if let Some(mv) = file.battery_mv {
        twin.battery.nominal_mv = mv;
    }
    Ok(PlantFit {
        dead_time_ms,
        motor_tau_ms: tau * 1e3,
        response_rms_mm: (sse / n.max(1) as f64).sqrt(),
        pair_imbalance,
        steps: usable.len(),
        twin,
    })
}

/// Per actuation, the mean steady speed of the moving steps at each PWM,
/// sorted by PWM (the refinement repeats some PWMs).
fn measured_speeds(file: &CalibrationFile) -> [Vec<[f64; 2]>; 4] {
    Actuation::ALL.map(|a| {
        let mut by_pwm: std::collections::BTreeMap<u8, (f64, usize)> = Default::default();
        for s in file
            .steps
            .iter()
            .filter(|s| s.actuation == a && s.wheel.is_none() && s.moved && !s.outlier && s.v_mm_s > 0.0)
        {
            let e = by_pwm.entry(s.pwm).or_default();
            e.0 += s.v_mm_s;
            e.1 += 1;
        }
        by_pwm.into_iter().map(|(p, (v, n))| [f64::from(p), v / n as f64]).collect()
    })
}

/// Per wheel and direction, from the single-wheel steps: `[pwm, v]` with
/// `v` the 45° speed its pair would have with both wheels at this one's
/// speed, 0 where it did not move; the mean of repeated PWMs. `None` unless
/// every wheel direction has a step that moved.
///
/// A wheel alone at surface speed `g` moves the robot forward at `g/4`
/// (and sideways as much, and turns it); its pair at `g` moves it along
/// the diagonal at `g/√2`. Sideways, though, the rollers stick at low
/// speed (the robot then only moves forward and turns), so the speed is
/// taken from the forward motion alone: `v = 2√2 · v_forward`, the slope
/// of the forward displacement over the step's second half.
fn wheel_speeds(file: &CalibrationFile) -> Option<[[Vec<[f64; 2]>; 2]; 4]> {
    let mut out: [[Vec<[f64; 2]>; 2]; 4] = Default::default();
    for (w, per_dir) in out.iter_mut().enumerate() {
        for (d, points) in per_dir.iter_mut().enumerate() {
            let a = Actuation::of_wheel(w, if d == 0 { 1.0 } else { -1.0 });
            let mut by_pwm: std::collections::BTreeMap<u8, (f64, usize)> = Default::default();
            let steps =
                file.steps.iter().filter(|s| s.actuation == a && s.wheel == Some(w as u8 + 1) && !s.outlier);
            for s in steps {
                let e = by_pwm.entry(s.pwm).or_default();
                e.0 += if s.moved { 2.0 * SQRT_2 * forward_speed(s).unwrap_or(0.0).abs() } else { 0.0 };
                e.1 += 1;
            }
            *points = by_pwm.into_iter().map(|(p, (v, n))| [f64::from(p), v / n as f64]).collect();
            if !points.iter().any(|p| p[1] > 0.0) {
                return None;
            }
        }
    }
    Some(out)
}

/// The sideways speed below which the rollers stick, mm/s, from the
/// single-wheel steps: a wheel alone asks the robot to move sideways as
/// fast as forward; where it moved forward but hardly sideways the rollers
/// held. Midway between the fastest step that stuck and the slowest that
/// slid; `None` without both.
fn roller_breakaway(file: &CalibrationFile) -> Option<f64> {
    let (mut stuck, mut slid) = (0.0f64, f64::INFINITY);
    for s in file.steps.iter().filter(|s| s.wheel.is_some() && s.moved) {
        let (Some(vy), Some(vx)) = (forward_speed(s), slope(s, 1)) else { continue };
        let vy = vy.abs();
        if vy < 0.5 {
            continue;
        }
        if vx.abs() < 0.3 * vy {
            stuck = stuck.max(vy);
        } else if vx.abs() > 0.7 * vy {
            slid = slid.min(vy);
        }
    }
    (stuck > 0.0 && slid.is_finite()).then(|| 0.5 * (stuck + slid.max(stuck)))
}

/// The slope of a step's forward displacement over its second half, mm/s.
fn forward_speed(s: &StepRecord) -> Option<f64> {
    slope(s, 2)
}

/// The slope of trace column `col` (1: x, 2: y) over the step's second half, mm/s.
fn slope(s: &StepRecord, col: usize) -> Option<f64> {
    let pts: Vec<(f64, f64)> = s
        .trace
        .iter()
        .filter(|p| p[0] >= 0.5 * s.step_s && p[0] <= s.step_s + 1e-9)
        .map(|p| (p[0], p[col]))
        .collect();
    if pts.len() < 5 {
        return None;
    }
    let n = pts.len() as f64;
    let (mt, my) = pts.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0 / n, b + p.1 / n));
    let (stt, sty) =
        pts.iter().fold((0.0, 0.0), |(a, b), p| (a + (p.0 - mt).powi(2), b + (p.0 - mt) * (p.1 - my)));
    (stt > 0.0).then(|| sty / stt)
}

/// The model's response to a unit speed.
fn unit_response(t: f64, d: f64, tau: f64) -> f64 {
    let t1 = t - d;
    if t1 <= 0.0 { 0.0 } else { t1 - tau * (1.0 - (-t1 / tau).exp()) }
}

/// Sum of squared residuals over every curve, each with its best speed.
fn sse(curves: &[Vec<(f64, f64)>], d: f64, tau: f64) -> (f64, usize) {
    let mut total = 0.0;
    let mut n = 0;
    for c in curves {
        let (mut sg, mut gg, mut ss) = (0.0, 0.0, 0.0);
        for &(t, s) in c {
            let g = unit_response(t, d, tau);
            sg += s * g;
            gg += g * g;
            ss += s * s;
        }
        // min over v of Σ(s − v·g)² = Σs² − (Σs·g)² / Σg²
        total += if gg > 0.0 { ss - sg * sg / gg } else { ss };
        n += c.len();
    }
    (total, n)
}

/// (d, τ, sse, points): a coarse grid, then a fine one around its best.
fn fit_response(curves: &[Vec<(f64, f64)>]) -> (f64, f64, f64, usize) {
    let search = |d_range: (f64, f64), t_range: (f64, f64), step: f64| {
        let mut best = (f64::INFINITY, 0.0, 0.0, 0);
        let mut d = d_range.0;
        while d <= d_range.1 + 1e-12 {
            let mut tau = t_range.0;
            while tau <= t_range.1 + 1e-12 {
                let (e, n) = sse(curves, d, tau);
                if e < best.0 {
                    best = (e, d, tau, n);
                }
                tau += step;
            }
            d += step;
        }
        best
    };
    let (_, d0, t0, _) = search((0.0, 0.2), (0.005, 0.4), 0.01);
    let (e, d, tau, n) =
        search(((d0 - 0.01).max(0.0), d0 + 0.01), ((t0 - 0.01).max(0.002), t0 + 0.01), 0.001);
    (d, tau, e, n)
}

/// The pair imbalance one step shows, from how far its chord points off
/// the pair's diagonal.
fn imbalance(s: &StepRecord, lever_mm: f64) -> Option<f64> {
    let chord = Vec2::new(s.x_f, s.y_f);
    let dir = s.actuation.direction();
    if chord.norm() < 5.0 {
        return None;
    }
    let off = dir.x * chord.y - dir.y * chord.x; // sin of the angle from dir to chord, × |chord|
    let angle = (off / chord.norm()).asin();
    let moving_s = s.t_f - s.t_s?;
    if moving_s <= 0.1 {
        return None;
    }
    let omega = 2.0 * angle / moving_s;
    // ω = ±√2·v·ε / (2L): + for W1W4_F and W2W3_B, − for W1W4_B and W2W3_F.
    let sign = match s.actuation {
        Actuation::W1W4F | Actuation::W2W3B => 1.0,
        Actuation::W1W4B | Actuation::W2W3F => -1.0,
    };
    Some(sign * omega * 2.0 * lever_mm / (SQRT_2 * s.v_mm_s))
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_response_fit_recovers_a_known_lag_and_dead_time() {
        let curves: Vec<Vec<(f64, f64)>> = [10.0, 20.0, 30.0]
            .iter()
            .map(|v| {
                (0..134)
                    .map(|k| {
                        let t = k as f64 * 0.015;
                        (t, v * unit_response(t, 0.045, 0.08))
                    })
                    .collect()
            })
            .collect();
        let (d, tau, e, _) = fit_response(&curves);
        assert!((d - 0.045).abs() < 0.0015 && (tau - 0.08).abs() < 0.0015, "d {d}, τ {tau}");
        assert!(e < 1e-3);
    }
}
