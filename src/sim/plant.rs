//! The physical robot: four motors with the paper's characteristics, a
//! rigid body on the plane, and the ground truth.
//!
//! Per wheel, the duty applied `dead_time` ago selects a steady-state surface
//! speed — √2 × the 45° velocity at which the actuation's measured cubic
//! gives that PWM (shifted by the motor's own dead-zone offset), zero below
//! its dead zone — times the motor's smooth deviation from that curve, its
//! gain (pair imbalance × motor spread) and the battery's voltage ratio; a
//! first-order lag follows it; a wheel at rest stays there below its
//! breakaway PWM (static friction); zero-mean slip and slip that grows with
//! acceleration perturb what reaches the floor. Forward kinematics gives the
//! body twist, which is integrated with the heading at mid-step. Every
//! effect and its magnitude: `docs/twin.md`.

use super::config::TwinConfig;
use super::rng::Rng;
use crate::geometry::{Pose, Vec2};
use crate::robot::{Actuation, SQRT_2, Twist};

/// Steady-state 45° velocity for every |PWM| 0..=255 of one actuation, mm/s.
pub type SpeedTable = [f64; 256];

/// One actuation's velocity per PWM, its curve shifted by `offset_pwm`
/// (a motor whose dead zone is that much wider).
fn actuation_table(cfg: &TwinConfig, i: usize, offset_pwm: i32) -> SpeedTable {
    let a = &cfg.actuators;
    let mut t = [0.0; 256];
    let dz = a.dead_zone_pwm[i] as i32 + offset_pwm;
    let cubic = |p: f64| a.cubics[i].solve_v(p, 80.0).unwrap_or(0.0);
    // Measured over cubic at each measured PWM (where the cubic moves).
    let ratios: Vec<(f64, f64)> = a.measured_v_mm_s.as_ref().map_or_else(Vec::new, |m| {
        m[i].iter().filter(|&&[p, v]| cubic(p) > 0.5 && v > 0.0).map(|&[p, v]| (p, v / cubic(p))).collect()
    });
    for (pwm, v) in t.iter_mut().enumerate() {
        if pwm as i32 >= dz {
            // Above the cubic's top (PWM 255 at ~37–40 mm/s) the motor is saturated.
            let p = (pwm as i32 - offset_pwm) as f64;
            *v = cubic(p) * interpolate(&ratios, p) * a.speed_scale;
        }
    }
    t
}

/// A motor's speeds from its own measured `[pwm, v]` points: 0 below the
/// first that moved, linear between them, the last beyond; and that first
/// moving PWM (its dead zone).
fn wheel_table(points: &[[f64; 2]]) -> (SpeedTable, usize) {
    let mut t = [0.0; 256];
    let moving: Vec<[f64; 2]> = points.iter().copied().filter(|p| p[1] > 0.0).collect();
    let Some(first) = moving.first() else { return (t, 256) };
    let dz = first[0].clamp(0.0, 255.0) as usize;
    for (pwm, v) in t.iter_mut().enumerate().skip(dz) {
        let p = pwm as f64;
        *v = match moving.iter().position(|q| q[0] >= p) {
            None => moving[moving.len() - 1][1],
            Some(0) => moving[0][1],
            Some(k) => {
                let ([p0, v0], [p1, v1]) = (moving[k - 1], moving[k]);
                if p1 > p0 { v0 + (v1 - v0) * (p - p0) / (p1 - p0) } else { v1 }
            }
        };
    }
    (t, dz)
}

/// The ratio at `p` between the nearest measured points (the end ones
/// beyond them); 1 with none.
fn interpolate(ratios: &[(f64, f64)], p: f64) -> f64 {
    match ratios.iter().position(|&(q, _)| q >= p) {
        None => ratios.last().map_or(1.0, |r| r.1),
        Some(0) => ratios[0].1,
        Some(k) => {
            let ((p0, r0), (p1, r1)) = (ratios[k - 1], ratios[k]);
            if p1 > p0 { r0 + (r1 - r0) * (p - p0) / (p1 - p0) } else { r1 }
        }
    }
}

/// A motor's own characteristic: the actuation's curve with this motor's
/// dead-zone offset, smooth deviation and gain; and its breakaway PWM.
struct MotorCurve {
    table: SpeedTable,
    breakaway_pwm: usize,
}

impl MotorCurve {
    fn new(cfg: &TwinConfig, wheel: usize, dir: usize, gain: f64, rng: &mut Rng) -> Self {
        let a = &cfg.actuators;
        let actuation = Actuation::of_wheel(wheel, if dir == 0 { 1.0 } else { -1.0 });
        let spread = a.dead_zone_spread_pwm as i32;
        let drawn = if spread > 0 {
            (rng.range(-(spread as f64), spread as f64 + 1.0).floor() as i32).min(spread)
        } else {
            0
        };
        let offset = drawn + a.motor_dead_zone_offset_pwm[wheel][dir] as i32;
        // Two smooth modes over the working range, at most ±curve_deviation.
        let (c1, c2) = (rng.range(-1.0, 1.0), rng.range(-1.0, 1.0));
        let norm = (c1.abs() + c2.abs()).max(1e-9);
        let (mut table, dz) = match &a.wheel_v_mm_s {
            Some(w) => wheel_table(&w[wheel][dir]),
            None => (
                actuation_table(cfg, actuation.index(), offset),
                (a.dead_zone_pwm[actuation.index()] as i32 + offset).clamp(0, 255) as usize,
            ),
        };
        for (pwm, v) in table.iter_mut().enumerate().skip(dz) {
            let u = (pwm - dz) as f64 / (255 - dz).max(1) as f64;
            let pi = std::f64::consts::PI;
            let dev = a.curve_deviation * (c1 * (pi * u).sin() + c2 * (2.0 * pi * u).sin()) / norm;
            *v *= SQRT_2 * gain * (1.0 + dev);
        }
        let first_moving = table.iter().position(|v| *v != 0.0).unwrap_or(256);
        Self {
            table,
            breakaway_pwm: if a.breakaway_pwm > 0 { first_moving + a.breakaway_pwm as usize } else { 0 },
        }
    }
}

/// What the plant did during one step, for the mice.
#[derive(Debug, Clone, Copy, Default)]
pub struct StepMotion {
    /// Body-frame displacement of mouse 1's point (the centre), mm.
    pub mouse1_mm: Vec2,
    /// Body-frame displacement of mouse 2's point, mm.
    pub mouse2_mm: Vec2,
}

/// Rigid body, motors and battery.
#[derive(Debug, Clone)]
pub struct Plant {
    mouse_spacing_mm: f64,
    robot: crate::robot::RobotDescription,
    dt_s: f64,
    /// Per wheel, forward then backward: √2 × gain × the motor's speed, mm/s.
    wheel_tables: Box<[[SpeedTable; 2]; 4]>,
    /// Per wheel, forward then backward: the PWM that starts it from rest
    /// (0: no static friction).
    breakaway_pwm: [[usize; 2]; 4],
    accel_slip: f64,
    roller_breakaway_mm_s: f64,
    rollers_turning: bool,
    gain: [f64; 4],
    inv_4l: f64,
    delay: Vec<[i16; 4]>,
    delay_head: usize,
    lag_alpha: f64,
    wheel_mm_s: [f64; 4],
    slip: [f64; 4],
    slip_rng: Rng,
    slip_decay: f64,
    slip_kick: f64,
    slip_countdown: u32,
    pose: Pose,
    cos_h: f64,
    sin_h: f64,
    steps: u64,
    battery_mv: f64,
    battery_cfg: super::config::BatteryConfig,
    /// Whether the battery model does anything (it costs time every step).
    battery_active: bool,
    twist: Twist,
    /// A turn rate imposed from outside (a hand turning the robot), rad/s.
    pushed_omega_rad_s: f64,
    pushed_v_mm_s: Vec2,
}

/// Slip is re-drawn every this many steps (it is slow; drawing it each step costs time).
const SLIP_EVERY: u32 = 10;
/// Current of one motor at full duty, A (a small geared DC motor under the
/// robot's load).
const AMPS_AT_FULL_DUTY: f64 = 2.0;
/// Slower than this a wheel is at rest (static friction applies), mm/s.
const AT_REST_MM_S: f64 = 0.5;

impl Plant {
    /// A robot at the origin, at rest.
    pub fn new(cfg: &TwinConfig) -> Self {
        let dt_s = cfg.physics_step_us as f64 * 1e-6;
        let a = &cfg.actuators;
        let unit = cfg.unit_seed.unwrap_or(cfg.seed);
        let mut rng = Rng::derive(unit, 1);
        let mut e14 = rng.range(-a.pair_imbalance, a.pair_imbalance);
        let mut e23 = rng.range(-a.pair_imbalance, a.pair_imbalance);
        if let Some([f14, f23]) = a.pair_imbalance_fixed {
            (e14, e23) = (f14, f23);
        }
        let delay_len = (a.dead_time_ms * 1e-3 / dt_s).round().max(0.0) as usize;
        let slip_dt = dt_s * SLIP_EVERY as f64;
        let slip_tau = (a.slip_tau_ms * 1e-3).max(1e-6);
        let slip_decay = (-slip_dt / slip_tau).exp();
        let mut motors = Rng::derive(unit, 3);
        let mut spread: [f64; 4] =
            std::array::from_fn(|_| 1.0 + motors.range(-a.motor_spread, a.motor_spread));
        // The loaded side (right: wheels 1 and 3; left: 2 and 4) runs slower.
        let side = a.side_imbalance * motors.range(0.5, 1.0) * if motors.chance(0.5) { 1.0 } else { -1.0 };
        for (j, s) in spread.iter_mut().enumerate() {
            *s *= if j % 2 == 0 { 1.0 + side / 2.0 } else { 1.0 - side / 2.0 };
        }
        let gain = [
            (1.0 + e14) * spread[0] * a.motor_gain[0],
            (1.0 + e23) * spread[1] * a.motor_gain[1],
            (1.0 - e23) * spread[2] * a.motor_gain[2],
            (1.0 - e14) * spread[3] * a.motor_gain[3],
        ];
        let curves: [[MotorCurve; 2]; 4] =
            std::array::from_fn(|j| [0, 1].map(|dir| MotorCurve::new(cfg, j, dir, gain[j], &mut motors)));
        let breakaway_pwm = std::array::from_fn(|j| [curves[j][0].breakaway_pwm, curves[j][1].breakaway_pwm]);
        let wheel_tables = Box::new(curves.map(|c| c.map(|m| m.table)));
        Self {
            mouse_spacing_mm: cfg.robot.mouse_spacing_mm,
            robot: cfg.robot.clone(),
            dt_s,
            wheel_tables,
            breakaway_pwm,
            accel_slip: a.accel_slip_s2_per_mm,
            roller_breakaway_mm_s: a.roller_breakaway_mm_s,
            rollers_turning: false,
            gain,
            inv_4l: 1.0 / (4.0 * cfg.robot.geometry().lever_mm()),
            delay: vec![[0; 4]; delay_len],
            delay_head: 0,
            lag_alpha: 1.0 - (-dt_s / (a.motor_tau_ms * 1e-3).max(1e-9)).exp(),
            wheel_mm_s: [0.0; 4],
            slip: [0.0; 4],
            slip_rng: Rng::derive(cfg.seed, 2),
            slip_decay,
            // Stationary standard deviation of the discrete OU process = slip_sigma.
            slip_kick: a.slip_sigma * (1.0 - slip_decay * slip_decay).sqrt(),
            slip_countdown: 0,
            pose: Pose::ORIGIN,
            cos_h: 1.0,
            sin_h: 0.0,
            steps: 0,
            battery_mv: cfg.battery.start_mv.unwrap_or(cfg.battery.nominal_mv),
            battery_cfg: cfg.battery.clone(),
            battery_active: cfg.battery.internal_resistance_mohm != 0.0
                || cfg.battery.drain_mv_per_min != 0.0,
            twist: Twist::default(),
            pushed_omega_rad_s: 0.0,
            pushed_v_mm_s: Vec2::ZERO,
        }
    }

    /// Turns the robot about its centre at `omega_rad_s` on top of what its
    /// wheels do (a hand turning it; the rollers let it), until set to 0.
    pub fn push_turn(&mut self, omega_rad_s: f64) {
        self.pushed_omega_rad_s = omega_rad_s;
    }

    /// Slides the robot at `v_mm_s` (body frame) on top of what its wheels
    /// do (a hand pushing it along a ruler), until set to zero.
    pub fn push_slide(&mut self, v_mm_s: Vec2) {
        self.pushed_v_mm_s = v_mm_s;
    }

    /// Advances one physics step with the MCU's channel duties applied now
    /// (each wheel gets the channel its motor is really wired to).
    #[inline]
    pub fn step(&mut self, channel_duty: [i16; 4]) -> StepMotion {
        let duty = self.robot.to_wheels(channel_duty);
        let effective = if self.delay.is_empty() {
            duty
        } else {
            let d = std::mem::replace(&mut self.delay[self.delay_head], duty);
            self.delay_head += 1;
            if self.delay_head == self.delay.len() {
                self.delay_head = 0;
            }
            d
        };
        let volt = if self.battery_active {
            self.update_battery(effective);
            if self.battery_cfg.speed_follows_voltage {
                self.battery_mv / self.battery_cfg.nominal_mv
            } else {
                1.0
            }
        } else {
            1.0
        };
        if self.slip_countdown == 0 {
            self.slip_countdown = SLIP_EVERY;
            for s in &mut self.slip {
                *s = *s * self.slip_decay + self.slip_kick * self.slip_rng.normal();
            }
        }
        self.slip_countdown -= 1;

        // At rest with nothing applied and nothing pushing: nothing moves
        // this step (the slip and battery states above still advance, so a
        // seed's history is the same with or without this shortcut).
        if effective == [0; 4]
            && self.wheel_mm_s == [0.0; 4]
            && self.pushed_omega_rad_s == 0.0
            && self.pushed_v_mm_s == Vec2::ZERO
        {
            self.twist = Twist::default();
            self.steps += 1;
            return StepMotion::default();
        }

        let ground = self.wheels_on_ground(effective, volt);
        let [g1, g2, g3, g4] = ground;
        let mut t = Twist {
            v_mm_s: Vec2::new((-g1 + g2 + g3 - g4) * 0.25, (g1 + g2 + g3 + g4) * 0.25) + self.pushed_v_mm_s,
            omega_rad_s: (g1 - g2 + g3 - g4) * self.inv_4l + self.pushed_omega_rad_s,
        };
        if self.roller_breakaway_mm_s > 0.0 {
            // Sideways motion turns the rollers; resting rollers stick until
            // the sideways command overcomes their friction, and the wheels
            // scrub instead.
            let vx = t.v_mm_s.x.abs();
            self.rollers_turning =
                if self.rollers_turning { vx > AT_REST_MM_S } else { vx >= self.roller_breakaway_mm_s };
            if !self.rollers_turning {
                t.v_mm_s.x = 0.0;
            }
        }
        self.twist = t;
        self.integrate(t)
    }

    /// Each wheel's speed after this step's command (motor lag, static
    /// friction) and what reaches the ground of it (slip), mm/s.
    #[inline]
    fn wheels_on_ground(&mut self, effective: [i16; 4], volt: f64) -> [f64; 4] {
        let mut ground = [0.0; 4];
        for j in 0..4 {
            let d = effective[j];
            let mag = d.unsigned_abs().min(255) as usize;
            let dir = usize::from(d < 0);
            let w0 = self.wheel_mm_s[j];
            let target = if w0.abs() < AT_REST_MM_S && mag < self.breakaway_pwm[j][dir] {
                0.0
            } else if d >= 0 {
                self.wheel_tables[j][0][mag] * volt
            } else {
                -self.wheel_tables[j][1][mag] * volt
            };
            let mut w = w0 + (target - w0) * self.lag_alpha;
            if target == 0.0 && w.abs() < AT_REST_MM_S && self.breakaway_pwm[j][dir] > 0 {
                w = 0.0; // static friction holds a wheel that has (nearly) stopped
            }
            self.wheel_mm_s[j] = w;
            let mut factor = 1.0 + self.slip[j];
            if self.accel_slip != 0.0 {
                let accel_along = (w - w0) / self.dt_s * w.signum();
                factor -= (self.accel_slip * accel_along).clamp(-0.5, 0.5);
            }
            ground[j] = w * factor;
        }
        ground
    }

    /// Moves the true pose by the body twist `t` over one step; what each
    /// mouse travels.
    #[inline]
    fn integrate(&mut self, t: Twist) -> StepMotion {
        let dt = self.dt_s;
        let d_body = t.v_mm_s.scale(dt);
        let dphi = t.omega_rad_s * dt;

        // World displacement with the heading at mid-step (second order in dφ).
        let half = 0.5 * dphi;
        let (cm, sm) = (self.cos_h - self.sin_h * half, self.sin_h + self.cos_h * half);
        self.pose.pos += Vec2::new(cm * d_body.x - sm * d_body.y, sm * d_body.x + cm * d_body.y);
        self.pose.heading_rad += dphi;
        let (c, s) = (self.cos_h, self.sin_h);
        let (cd, sd) = (1.0 - 0.5 * dphi * dphi, dphi - dphi * dphi * dphi / 6.0);
        self.cos_h = c * cd - s * sd;
        self.sin_h = s * cd + c * sd;
        self.steps += 1;
        if self.steps.is_multiple_of(1024) {
            let (s, c) = self.pose.heading_rad.sin_cos();
            self.cos_h = c;
            self.sin_h = s;
        }
        // A point at robot-frame r moves at v + ω × r; mouse 2 is at (0, D).
        StepMotion {
            mouse1_mm: d_body,
            mouse2_mm: Vec2::new(d_body.x - dphi * self.mouse_spacing_mm, d_body.y),
        }
    }

    fn update_battery(&mut self, duty: [i16; 4]) {
        let b = &self.battery_cfg;
        let amps: f64 = duty.iter().map(|d| AMPS_AT_FULL_DUTY * d.unsigned_abs() as f64 / 255.0).sum();
        let drained = b.drain_mv_per_min * self.steps as f64 * self.dt_s / 60.0;
        self.battery_mv = b.start_mv.unwrap_or(b.nominal_mv) - drained - amps * b.internal_resistance_mohm;
    }

    /// True pose (ground truth; never given to a controller).
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// Moves the robot to `pose` (a shadow twin placed at the measured
    /// pose); the motors keep their state.
    pub fn set_pose(&mut self, pose: Pose) {
        self.pose = pose;
        (self.sin_h, self.cos_h) = pose.heading_rad.sin_cos();
    }

    /// One physics step, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// True wheel surface speeds, mm/s (motor output, before slip).
    pub fn wheel_mm_s(&self) -> [f64; 4] {
        self.wheel_mm_s
    }

    /// True body twist of the last step.
    pub fn twist(&self) -> Twist {
        self.twist
    }

    /// Battery voltage, mV.
    pub fn battery_mv(&self) -> f64 {
        self.battery_mv
    }

    /// Per-wheel gain (1 ± the pair's ε).
    pub fn wheel_gain(&self) -> [f64; 4] {
        self.gain
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measured_speeds_scale_the_curve_between_their_pwms() {
        let mut cfg = TwinConfig::ideal();
        let plain = actuation_table(&cfg, 0, 0);
        // 10 % faster at PWM 100, 20 % slower at 200, nothing said of the others.
        let v = |p: usize| plain[p];
        cfg.actuators.measured_v_mm_s =
            Some([vec![[100.0, 1.1 * v(100)], [200.0, 0.8 * v(200)]], vec![], vec![], vec![]]);
        let t = actuation_table(&cfg, 0, 0);
        assert!((t[100] / v(100) - 1.1).abs() < 1e-9 && (t[200] / v(200) - 0.8).abs() < 1e-9);
        assert!((t[150] / v(150) - 0.95).abs() < 1e-9, "halfway between: {}", t[150] / v(150));
        assert!((t[250] / v(250) - 0.8).abs() < 1e-9 && (t[60] / v(60) - 1.1).abs() < 1e-9, "the ends hold");
        assert_eq!(t[30], 0.0, "the dead zone stays");
        assert_eq!(actuation_table(&cfg, 1, 0), actuation_table(&TwinConfig::ideal(), 1, 0));
    }
}
