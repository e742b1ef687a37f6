//! `lag_plus`: LA-G with the paper's named weaknesses addressed.
//!
//! The paper closes (§V–VI) with what its P-only LA-G does badly: steady-state
//! error, the actuator dead zone (the ∞-path deviation), paths near 90° and
//! 270° where a small velocity *difference* between the pairs is needed, and
//! heading control that stops translation. Each change below answers one:
//!
//! 1. **Exact angle-to-gain map.** The five linear segments approximate the
//!    decomposition of a direction into the two diagonals; near 67.5° they
//!    point 4° off. The paper itself suggests a non-linear map; the exact one
//!    is a projection: `M14 = u·(−1, 1)/√2`, `M23 = u·(1, 1)/√2`, for the
//!    desired robot-frame velocity `u`. Near 90°/270° this gets the small
//!    pair difference right instead of approximately.
//! 2. **Feed-forward of the reference velocity**, taken `preview_s` ahead to
//!    cover the drivetrain's dead time and lag: the ramp target no longer has
//!    to drag the robot by a 10 mm leash, so curves are not cut.
//! 3. **Cross-track P + I with anti-windup**, measured against the path (not
//!    the target): removes the steady-state offset. The integral only
//!    accumulates while the command is not saturated and the error is small,
//!    and is clamped.
//! 4. **Saturation that keeps direction, cross-track first**: when the
//!    command exceeds the limit the along-track part is shortened, never the
//!    correction back onto the path.
//! 5. **Blended heading control**: the rotation command is added to the
//!    translation (the wheels can do both); exclusive priority only for large
//!    errors. On a turning path the command carries the feed-forward of the
//!    reference's turn rate (§4.6), through the described lever.
//! 6. **Dead-zone compensation**: a wheel command between a small threshold
//!    and the actuation's dead-zone speed is raised to that speed, so small
//!    corrections and small pair differences actually move the motors.
//! 7. **End-point integral**: once the reference has reached the end, the
//!    along-track error is integrated too (clamped, frozen while saturated,
//!    forgotten when the run holds the motors in its arrival deadband). On
//!    a robot whose dead zones are wider than the calibration says, the
//!    compensated command of item 6 still sits inside the real dead zone a
//!    few mm short of the end; the integral walks it out, at most
//!    `end_i_max_mm_s` past the P command, and the deadband then stops it.

use serde::{Deserialize, Serialize};

use super::contract::{ControlInput, ControlOutput, Controller};
use crate::control::heading::rotation_wheels;
use crate::geometry::Vec2;
use crate::robot::{Actuation, Pair, WheelGeometry};

/// Tuning of `lag_plus` beyond the two paper gains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LagPlusConfig {
    /// Cross-track P gain, 1/s. Default 3.0.
    pub ct_kp: f64,
    /// Cross-track I gain, 1/s². Default 1.5.
    pub ct_ki: f64,
    /// Largest integral contribution, mm/s. Default 4.0.
    pub ct_i_max_mm_s: f64,
    /// The integral only runs below this cross-track error, mm. Default 10.
    pub ct_i_zone_mm: f64,
    /// Feed-forward preview: dead time + motor lag, s. Default 0.12.
    pub preview_s: f64,
    /// Heading errors above this take exclusive priority, degrees. Default 5.
    pub heading_priority_deg: f64,
    /// Wheel commands below this are off, mm/s; above it, at least the dead-zone speed. Default 0.15.
    pub dead_zone_floor_mm_s: f64,
    /// End-point I gain once the reference is at the end, 1/s². Default 1.5.
    pub end_ki: f64,
    /// Largest end-point integral, mm/s. Default 10.
    pub end_i_max_mm_s: f64,
}

/// The gains of `lag_plus` a user (or `mwr tune`) may set, in a run's
/// configuration as `lag_plus`; the rest of [`LagPlusConfig`] keeps its
/// defaults. Bounds: [`crate::control::bounds::LAG_PLUS`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct LagPlusGains {
    /// Cross-track P gain, 1/s. Default 3.0.
    #[schema(exclusive_minimum = 0.0, maximum = 20.0)]
    pub ct_kp: f64,
    /// Cross-track I gain, 1/s²; 0 turns the integral off. Default 1.5.
    #[schema(minimum = 0.0, maximum = 20.0)]
    pub ct_ki: f64,
    /// Feed-forward preview, s (about dead time + motor lag). Default 0.12.
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub preview_s: f64,
}

impl Default for LagPlusGains {
    fn default() -> Self {
        let c = LagPlusConfig::default();
        Self { ct_kp: c.ct_kp, ct_ki: c.ct_ki, preview_s: c.preview_s }
    }
}

impl LagPlusConfig {
    /// The defaults with `g`'s gains.
    pub fn with_gains(g: LagPlusGains) -> Self {
        Self { ct_kp: g.ct_kp, ct_ki: g.ct_ki, preview_s: g.preview_s, ..Self::default() }
    }
}

impl Default for LagPlusConfig {
    fn default() -> Self {
        Self {
            ct_kp: 3.0,
            ct_ki: 1.5,
            ct_i_max_mm_s: 4.0,
            ct_i_zone_mm: 10.0,
            preview_s: 0.12,
            heading_priority_deg: 5.0,
            dead_zone_floor_mm_s: 0.15,
            end_ki: 1.5,
            end_i_max_mm_s: 10.0,
        }
    }
}

/// The improved controller.
#[derive(Debug, Clone, Default)]
pub struct LagPlus {
    cfg: LagPlusConfig,
    geometry: WheelGeometry,
    ct_integral_mm_s: f64,
    end_integral_mm_s: Vec2,
    last_saturated: bool,
}

impl LagPlus {
    /// With a configuration and the described geometry.
    pub fn new(cfg: LagPlusConfig, geometry: WheelGeometry) -> Self {
        Self { cfg, geometry, ..Self::default() }
    }
}

impl Controller for LagPlus {
    fn update(&mut self, input: &ControlInput<'_>) -> ControlOutput {
        let c = self.cfg;
        let v_max = input.v_max();
        let err_deg = input.heading_error_deg();
        let h = input.rotation_command(self.geometry);
        if err_deg.abs() > c.heading_priority_deg {
            return ControlOutput { wheel_v_mm_s: rotation_wheels(h), rotating: true };
        }

        // Path frame at the robot's projection.
        let pos = input.pose.pos;
        let to_path = input.progress.point - pos;
        let tangent = input.path.tangent_at(input.progress.s_mm);
        let normal = Vec2::new(-tangent.y, tangent.x);
        let e_ct = to_path.dot(normal);
        if !self.last_saturated && e_ct.abs() < c.ct_i_zone_mm {
            self.ct_integral_mm_s += c.ct_ki * e_ct * input.dt_s;
            self.ct_integral_mm_s = self.ct_integral_mm_s.clamp(-c.ct_i_max_mm_s, c.ct_i_max_mm_s);
        }
        let correction = normal.scale(c.ct_kp * e_ct + self.ct_integral_mm_s);

        // Along-track: P toward the target plus the previewed reference velocity.
        let to_target = input.target.pos - pos;
        let along_err = to_target - normal.scale(to_target.dot(normal));
        // While the reference moves: its previewed velocity (item 2); once
        // it rests at the end: the end-point integral (item 7).
        let extra = if input.target.at_end {
            if !self.last_saturated {
                let i = self.end_integral_mm_s + along_err.scale(c.end_ki * input.dt_s);
                self.end_integral_mm_s = i.clamped(c.end_i_max_mm_s);
            }
            self.end_integral_mm_s
        } else {
            let s_ahead = input.target.s_mm + input.target.vel.norm() * c.preview_s;
            input.path.tangent_at(s_ahead).scale(input.target.vel.norm())
        };
        let mut along = along_err.scale(input.gains.pos_kp) + extra;

        // Saturation, correction first; leave room for the rotation command.
        let budget = (v_max - h.abs()).max(0.0);
        let corr = correction.clamped(budget);
        let saturated = pair_peak(input, corr + along) > budget;
        if saturated {
            along = along.scale(shrink_to_fit(input, corr, along, budget));
        }
        self.last_saturated = saturated;

        let u = input.pose.to_robot(corr + along);
        let m14 = u.dot(Pair::W1W4.forward_dir());
        let m23 = u.dot(Pair::W2W3.forward_dir());
        let rot = rotation_wheels(h);
        let mut w = [m14 + rot[0], m23 + rot[1], m23 + rot[2], m14 + rot[3]];
        for (j, v) in w.iter_mut().enumerate() {
            *v = compensate_dead_zone(input, j, *v, c.dead_zone_floor_mm_s);
        }
        ControlOutput { wheel_v_mm_s: w, rotating: false }
    }

    fn hold(&mut self) {
        self.ct_integral_mm_s = 0.0;
        self.end_integral_mm_s = Vec2::ZERO;
    }
}

/// Largest pair velocity a world-frame command needs.
fn pair_peak(input: &ControlInput<'_>, v_world: Vec2) -> f64 {
    let u = input.pose.to_robot(v_world);
    u.dot(Pair::W1W4.forward_dir()).abs().max(u.dot(Pair::W2W3.forward_dir()).abs())
}

/// Largest k in [0, 1] with `pair_peak(corr + k·along) ≤ budget`, by bisection.
fn shrink_to_fit(input: &ControlInput<'_>, corr: Vec2, along: Vec2, budget: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        if pair_peak(input, corr + along.scale(mid)) <= budget { lo = mid } else { hi = mid }
    }
    lo
}

fn compensate_dead_zone(input: &ControlInput<'_>, wheel: usize, v: f64, floor: f64) -> f64 {
    if v.abs() < floor {
        return 0.0;
    }
    let v_min = input.linearizer.v_min_mm_s(Actuation::of_wheel(wheel, v));
    if v.abs() < v_min { v_min.copysign(v) } else { v }
}
