//! One open-loop step response and what it says (`docs/method.md` §3, eq. 8).
//!
//! Eq. 8 divides the final displacement by `t_f − t_s`. If `t_s` were the
//! first sign of motion, the motor's acceleration (a first-order lag of
//! ~80 ms on this class of robot) would be counted as running time and every
//! velocity would come out ~4 % low on a 2 s step. So `t_s` is where the
//! steady part of the response, fitted by a line, extrapolates back to zero:
//! the dead time plus the lag — exactly the delay after which a motor
//! running at its final speed would have produced the same displacement.

use serde::{Deserialize, Serialize};

use crate::geometry::Vec2;
use crate::robot::Actuation;

/// Below this final displacement a step "did not move", mm.
pub const MOVE_THRESHOLD_MM: f64 = 0.2;

/// One step: what was commanded, what the localization saw, what it means.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StepRecord {
    /// Which actuation.
    pub actuation: Actuation,
    /// Commanded PWM magnitude.
    #[schema(maximum = 255)]
    pub pwm: u8,
    /// Commanded duration, s.
    pub step_s: f64,
    /// `[t_s, x_mm, y_mm]` every control tick: time since the command,
    /// displacement in the robot frame at the start of the step.
    #[schema(schema_with = trace_schema)]
    pub trace: Vec<[f64; 3]>,
    /// Motion start: steady-state line extrapolated to zero, s (eq. 8's t_s).
    pub t_s: Option<f64>,
    /// First time the displacement exceeded 0.05 mm: the dead time, s.
    pub dead_time_s: Option<f64>,
    /// End of the command, s (eq. 8's t_f).
    pub t_f: f64,
    /// Final displacement, robot frame, mm (eq. 8's x_f, y_f).
    pub x_f: f64,
    /// See `x_f`.
    pub y_f: f64,
    /// 45°-angled velocity by eq. 8, mm/s (0 when it did not move).
    pub v_mm_s: f64,
    /// Whether the robot moved.
    pub moved: bool,
    /// Left out of the fit as an outlier.
    #[serde(default)]
    pub outlier: bool,
    /// Mean battery voltage the MCU reported during the step, mV.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 65535.0)]
    pub battery_mv: Option<f64>,
    /// A single wheel's step (the calibration's optional stage): the wheel,
    /// 1..=4, driven alone the way `actuation` drives it; absent for a
    /// pair's step. The robot moves along the pair's diagonal at half the
    /// pair's speed (the wheel's partner stands) and turns.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 1, maximum = 4)]
    pub wheel: Option<u8>,
}

/// The schema of a trace: `[t_s, x_mm, y_mm]` triples.
fn trace_schema() -> utoipa::openapi::schema::Array {
    use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Type};
    let triple = ArrayBuilder::new()
        .items(ObjectBuilder::new().schema_type(Type::Number))
        .min_items(Some(3))
        .max_items(Some(3));
    ArrayBuilder::new()
        .items(triple)
        .description(Some("`[t_s, x_mm, y_mm]` every control tick, robot frame at the start of the step."))
        .build()
}

impl StepRecord {
    /// A step with its trace, analysed.
    pub fn new(actuation: Actuation, pwm: u8, step_s: f64, trace: Vec<[f64; 3]>) -> Self {
        let mut r = Self {
            actuation,
            pwm,
            step_s,
            trace,
            t_s: None,
            dead_time_s: None,
            t_f: 0.0,
            x_f: 0.0,
            y_f: 0.0,
            v_mm_s: 0.0,
            moved: false,
            outlier: false,
            battery_mv: None,
            wheel: None,
        };
        r.analyse();
        r
    }

    fn analyse(&mut self) {
        let during: Vec<[f64; 3]> =
            self.trace.iter().copied().filter(|p| p[0] <= self.step_s + 1e-9).collect();
        let Some(last) = during.last() else { return };
        self.t_f = last[0];
        self.x_f = last[1];
        self.y_f = last[2];
        let dir = self.actuation.direction();
        let along = |p: &[f64; 3]| Vec2::new(p[1], p[2]).dot(dir);
        self.dead_time_s = during.iter().find(|p| Vec2::new(p[1], p[2]).norm() > 0.05).map(|p| p[0]);
        let d_f = Vec2::new(self.x_f, self.y_f);
        self.moved = d_f.norm() > MOVE_THRESHOLD_MM && d_f.dot(dir) > 0.0;
        if !self.moved {
            return;
        }
        // Line through the second half of the response: s = v·t + b, t_s = −b/v.
        let tail: Vec<(f64, f64)> =
            during.iter().filter(|p| p[0] >= 0.5 * self.t_f).map(|p| (p[0], along(p))).collect();
        self.t_s = line_fit(&tail).and_then(|(v, b)| {
            let t = -b / v;
            (v > 0.0 && (0.0..self.t_f).contains(&t)).then_some(t)
        });
        let t_s = self.t_s.or(self.dead_time_s).unwrap_or(0.0);
        if self.t_f - t_s < 0.1 {
            // Motion only at the very end: too short to give a velocity.
            self.moved = false;
            return;
        }
        // eq. 8
        let h = d_f.norm();
        let angle = (self.y_f / self.x_f).abs().atan();
        self.v_mm_s = h / (self.t_f - t_s) * (std::f64::consts::FRAC_PI_4 - angle).cos();
    }
}

/// Least-squares line `y = a·x + b`.
fn line_fit(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    if pts.len() < 5 {
        return None;
    }
    let n = pts.len() as f64;
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
    let (mx, my) = (sx / n, sy / n);
    let (sxx, sxy) =
        pts.iter().fold((0.0, 0.0), |(a, b), p| (a + (p.0 - mx).powi(2), b + (p.0 - mx) * (p.1 - my)));
    (sxx > 0.0).then(|| (sxy / sxx, my - sxy / sxx * mx))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Dead time 40 ms, lag 80 ms, then 20 mm/s along W2W3_F's diagonal.
    fn synthetic(v: f64) -> Vec<[f64; 3]> {
        let dir = Actuation::W2W3F.direction();
        (0..=134)
            .map(|k| {
                let t = k as f64 * 0.015;
                let tt = (t - 0.04).max(0.0);
                let s = v * (tt - 0.08 * (1.0 - (-tt / 0.08).exp()));
                [t, s * dir.x, s * dir.y]
            })
            .collect()
    }

    #[test]
    fn recovers_the_steady_velocity_despite_dead_time_and_lag() {
        let r = StepRecord::new(Actuation::W2W3F, 120, 2.0, synthetic(20.0));
        assert!(r.moved);
        assert!((r.v_mm_s - 20.0).abs() < 0.05, "{}", r.v_mm_s);
        assert!((r.t_s.unwrap() - 0.12).abs() < 0.01, "t_s = {:?}", r.t_s);
        // First visible motion: the 40 ms dead time plus detection, at 15 ms resolution.
        assert!((0.04..0.08).contains(&r.dead_time_s.unwrap()), "{:?}", r.dead_time_s);
    }

    #[test]
    fn no_motion_and_wrong_direction_are_not_moves() {
        let still: Vec<[f64; 3]> = (0..100).map(|k| [k as f64 * 0.015, 0.0, 0.01]).collect();
        assert!(!StepRecord::new(Actuation::W1W4B, 40, 2.0, still).moved);
        // W2W3_F's trace fed as W2W3_B: moving backward relative to the actuation.
        assert!(!StepRecord::new(Actuation::W2W3B, 120, 2.0, synthetic(20.0)).moved);
    }
}
