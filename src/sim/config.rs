//! One serde struct describes a twin; every field has a documented default.
//!
//! The defaults are the paper's robot (`docs/method.md` §1, §3) as a real
//! one is built: its four measured actuator characteristics with their dead
//! zones, a brushed-motor lag and dead time, the within-pair imbalance that
//! makes a diagonal drive turn, 10 µm ball mice sampled every 5 ± 1 ms —
//! and what no fitted cubic captures (`docs/twin.md`): each motor's own
//! smooth deviation from its actuation's curve, motor-to-motor spread of
//! gain and dead zone, static friction, slip that grows with acceleration,
//! and a battery that sags under load. [`TwinConfig::ideal`] is the twin
//! without those (its motors are exactly the paper's curves), for checking
//! the method against its own equations.

use serde::{Deserialize, Serialize};

use crate::bound::{Bound, SettingError};
use crate::control::linearizer::{Cubic, PAPER_CUBICS, PAPER_DEAD_ZONES};
use crate::robot::RobotDescription;
use crate::robot::description::DescriptionError;

/// Everything that defines a simulated robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TwinConfig {
    /// Seed of every random process in the twin. Default 1.
    pub seed: u64,
    /// Which unit of this robot it is: seeds what is fixed when a robot is
    /// built (each motor's spread, curve deviation and dead-zone offset, the
    /// pair imbalance), so that runs with different `seed`s (slip, mouse
    /// noise, timing) can face the same robot; `null`: `seed`. Default null.
    pub unit_seed: Option<u64>,
    /// Physics step, µs. Default 1000 (1 kHz).
    pub physics_step_us: u32,
    /// The robot as it is really built: geometry, motor wiring, mouse
    /// mounting. Not part of the twin's JSON file: it is the daemon's
    /// `--robot` description unless `--twin-robot` gives another (a
    /// miswired robot, to test `mwr doctor` and the supervisor with).
    #[serde(skip)]
    pub robot: RobotDescription,
    /// Motors and drivetrain.
    pub actuators: ActuatorConfig,
    /// The two ball mice.
    pub mice: MiceConfig,
    /// The battery.
    pub battery: BatteryConfig,
    /// UART speed, baud. Default [`firmware_proto::BAUD`].
    pub baud: u32,
    /// The base a twin file's fields are laid over: `realistic` (the
    /// default) or `ideal`. Only read by [`TwinConfig::from_json`].
    pub preset: TwinPreset,
    /// Faults to inject.
    pub faults: FaultConfig,
}

impl Default for TwinConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            unit_seed: None,
            physics_step_us: 1000,
            robot: RobotDescription::default(),
            actuators: ActuatorConfig::default(),
            mice: MiceConfig::default(),
            battery: BatteryConfig::default(),
            baud: firmware_proto::BAUD,
            preset: TwinPreset::Realistic,
            faults: FaultConfig::default(),
        }
    }
}

/// The two built-in twins.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum TwinPreset {
    /// Motors that differ from their fitted curves as real ones do.
    #[default]
    Realistic,
    /// Motors that are exactly the paper's curves (the method's own checks).
    Ideal,
}

impl TwinPreset {
    /// The twin of this preset.
    pub fn config(self) -> TwinConfig {
        match self {
            TwinPreset::Realistic => TwinConfig::default(),
            TwinPreset::Ideal => TwinConfig::ideal(),
        }
    }
}

impl TwinConfig {
    /// Today's twin before realism: every motor exactly its actuation's
    /// fitted curve (beyond the ±3 % pair imbalance), no static friction, no
    /// acceleration slip, a battery that never sags.
    pub fn ideal() -> Self {
        let mut c = Self { preset: TwinPreset::Ideal, ..Self::default() };
        let a = &mut c.actuators;
        a.curve_deviation = 0.0;
        a.motor_spread = 0.0;
        a.dead_zone_spread_pwm = 0;
        a.breakaway_pwm = 0;
        a.side_imbalance = 0.0;
        a.roller_breakaway_mm_s = 0.0;
        a.accel_slip_s2_per_mm = 0.0;
        c.battery = BatteryConfig::ideal();
        c
    }

    /// A twin file: its `preset` (default `realistic`) with the file's
    /// fields laid over it, then validated.
    pub fn from_json(text: &str) -> Result<Self, TwinConfigError> {
        let mut file: serde_json::Value = serde_json::from_str(text)?;
        let preset = match file.get("preset") {
            None => TwinPreset::default(),
            Some(p) => serde_json::from_value(p.clone()).map_err(TwinConfigError::Preset)?,
        };
        let mut base = serde_json::to_value(preset.config())?;
        merge(&mut base, file.take());
        let cfg: TwinConfig = serde_json::from_value(base)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Refuses a twin that cannot be simulated, naming the field.
    pub fn validate(&self) -> Result<(), TwinConfigError> {
        self.robot.validate()?;
        let [
            speed_scale,
            deviation,
            spread,
            side,
            roller,
            pair,
            pair_fixed,
            slip,
            resistance,
            nominal,
            corrupt,
            drop,
        ] = &TWIN_BOUNDS;
        let a = &self.actuators;
        speed_scale.check(a.speed_scale)?;
        if a.cubics.iter().flat_map(|c| c.coeffs).any(|c| !c.is_finite()) {
            return Err(TwinConfigError::Cubics);
        }
        deviation.check(a.curve_deviation)?;
        spread.check(a.motor_spread)?;
        side.check(a.side_imbalance)?;
        roller.check(a.roller_breakaway_mm_s)?;
        pair.check(a.pair_imbalance)?;
        for e in a.pair_imbalance_fixed.iter().flatten() {
            pair_fixed.check(*e)?;
        }
        for d in a.motor_dead_zone_offset_pwm.iter().flatten() {
            MOTOR_DEAD_ZONE_OFFSET.check(*d as f64)?;
        }
        for g in a.motor_gain {
            MOTOR_GAIN.check(g)?;
        }
        slip.check(a.accel_slip_s2_per_mm)?;
        resistance.check(self.battery.internal_resistance_mohm)?;
        nominal.check(self.battery.nominal_mv)?;
        corrupt.check(self.faults.corrupt_byte_rate)?;
        drop.check(self.faults.drop_byte_rate)?;
        Ok(())
    }
}

/// `actuators.motor_gain`'s entries.
pub const MOTOR_GAIN: Bound = Bound::closed("actuators.motor_gain", 0.0, 2.0);

/// `actuators.motor_dead_zone_offset_pwm`'s entries.
pub const MOTOR_DEAD_ZONE_OFFSET: Bound =
    Bound::closed("actuators.motor_dead_zone_offset_pwm", -100.0, 100.0);

/// The bounds of a twin file's numbers, named as in the file.
pub const TWIN_BOUNDS: [Bound; 12] = [
    Bound::open("actuators.speed_scale", 0.0, 100.0),
    Bound::closed("actuators.curve_deviation", 0.0, 0.5),
    Bound::closed("actuators.motor_spread", 0.0, 0.5),
    Bound::closed("actuators.side_imbalance", 0.0, 0.5),
    Bound::closed("actuators.roller_breakaway_mm_s", 0.0, 50.0),
    Bound::closed("actuators.pair_imbalance", 0.0, 0.5),
    Bound::closed("actuators.pair_imbalance_fixed", -0.5, 0.5),
    Bound::closed("actuators.accel_slip_s2_per_mm", 0.0, 0.01),
    Bound::closed("battery.internal_resistance_mohm", 0.0, 10_000.0),
    Bound::open("battery.nominal_mv", 0.0, 100_000.0),
    Bound::closed("faults.corrupt_byte_rate", 0.0, 1.0),
    Bound::closed("faults.drop_byte_rate", 0.0, 1.0),
];

/// A twin file that cannot be simulated, naming the problem.
#[derive(Debug, thiserror::Error)]
pub enum TwinConfigError {
    /// Not JSON, or not the fields of a twin.
    #[error("{0}")]
    Json(#[from] serde_json::Error),
    /// `preset` names no preset.
    #[error("field `preset`: {0}")]
    Preset(#[source] serde_json::Error),
    /// Its robot description cannot be used.
    #[error(transparent)]
    Robot(#[from] DescriptionError),
    /// A number outside its bound.
    #[error("twin: {0}")]
    Setting(#[from] SettingError),
    /// A curve that is not a curve.
    #[error("twin: field `actuators.cubics` must hold finite coefficients")]
    Cubics,
}

/// Lays `over`'s fields over `base`, recursively for objects.
fn merge(base: &mut serde_json::Value, over: serde_json::Value) {
    match (base, over) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, o) => *b = o,
    }
}

/// The drivetrain: PWM → wheel surface speed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActuatorConfig {
    /// Measured PWM(v) per actuation, `[W1W4_F, W1W4_B, W2W3_F, W2W3_B]`; the
    /// twin inverts them. Default: the paper's eqs. 9–12.
    pub cubics: [Cubic; 4],
    /// First PWM that moves, per actuation. Default 45, 45, 55, 55.
    pub dead_zone_pwm: [u8; 4],
    /// Multiplies every steady-state speed (1.15 = motors 15 % faster). Default 1.
    pub speed_scale: f64,
    /// First-order motor time constant, ms. Default 80.
    pub motor_tau_ms: f64,
    /// Dead time between a PWM change and the motor's response, ms. Default 40.
    pub dead_time_ms: f64,
    /// Largest within-pair gain imbalance (each pair draws one ε, uniform in
    /// ±this; one wheel runs at 1+ε, its partner at 1−ε). Default 0.03.
    pub pair_imbalance: f64,
    /// The pair imbalances themselves, `[W1W4, W2W3]` (wheel 1 resp. 2 at
    /// 1 + ε), instead of drawing them: a twin fitted from a calibration
    /// knows them. Default null.
    pub pair_imbalance_fixed: Option<[f64; 2]>,
    /// Relative wheel slip, standard deviation (zero-mean, per wheel). Default 0.02.
    pub slip_sigma: f64,
    /// Correlation time of the slip process, ms. Default 200.
    pub slip_tau_ms: f64,
    /// Largest smooth deviation of each motor (and direction) from its
    /// actuation's curve, relative: gearbox and brush friction that a cubic
    /// fitted to four motors at once cannot follow. Default 0.04.
    pub curve_deviation: f64,
    /// Motor-to-motor gain spread beyond the pair imbalance (each motor
    /// draws one, uniform in ±this). Default 0.04.
    pub motor_spread: f64,
    /// Each motor's dead zone differs from its actuation's by up to ± this
    /// many PWM (uniform, per direction). Default 3.
    pub dead_zone_spread_pwm: u8,
    /// Each motor's dead zone moved by this many PWM more, per wheel 1–4,
    /// forward then backward (a worn gearbox; a motor whose dead zone is
    /// wider than its pair's calibration says). Default all 0.
    pub motor_dead_zone_offset_pwm: [[i16; 2]; 4],
    /// Each motor's speed times this, per wheel 1–4 (a worn motor, a
    /// dragging wheel: 0.8 is 20 % weaker than the calibration saw).
    /// Default all 1.
    pub motor_gain: [f64; 4],
    /// Static friction: a wheel at rest starts only this many PWM above its
    /// running dead zone. Default 8.
    pub breakaway_pwm: u8,
    /// Left/right speed difference, relative: the robot's mass (its
    /// battery) sits off-centre, and the motors on the loaded side run
    /// slower. Each unit draws 50–100 % of this, to a random side. It turns
    /// the robot only when all four wheels turn the same way (along y,
    /// α0 near 90°/270°); strafing cancels it. Default 0.04.
    pub side_imbalance: f64,
    /// Static friction of the Mecanum rollers: moving sideways (robot x)
    /// turns every roller, and rollers at rest stick until the sideways
    /// speed the wheels ask for reaches this, mm/s; until then the wheels
    /// scrub and the robot does not move sideways. Driving along y (every
    /// wheel the same way, α0 near 90°/270°) the rollers rest, so the small
    /// sideways corrections a P controller asks for are lost; strafing,
    /// they turn already. Default 3.
    pub roller_breakaway_mm_s: f64,
    /// Slip that grows with acceleration: a wheel accelerating at a mm/s²
    /// along its motion puts only (1 − k·a) of its speed on the floor (and
    /// decelerating, the robot slides on by as much). Default 1e-4: 4.6 %
    /// at the start of a full-duty step (≈ 460 mm/s²).
    pub accel_slip_s2_per_mm: f64,
    /// Measured steady speeds per actuation (same order as `cubics`), each
    /// a list of `[pwm, v_mm_s]` sorted by PWM: where given, the twin's
    /// speed at a PWM is the cubic's times the measured-over-cubic ratio
    /// interpolated between the nearest measured PWMs. A twin fitted from a
    /// calibration is built so: what the steps measured, not only the
    /// curve fitted through them, whose misfit a controller then meets as
    /// on the robot. Default null.
    pub measured_v_mm_s: Option<[Vec<[f64; 2]>; 4]>,
    /// Measured speeds per wheel 1–4, forward then backward, each a list of
    /// `[pwm, v_mm_s]` sorted by PWM with `v` the 45° velocity its pair
    /// would have with both wheels at this one's speed (0 where the wheel
    /// did not move): where given, each motor runs at these speeds,
    /// interpolated between the PWMs measured and 0 below the first that
    /// moved, instead of its actuation's curve. A twin fitted from a
    /// calibration with single-wheel steps is built so. Default null.
    pub wheel_v_mm_s: Option<[[Vec<[f64; 2]>; 2]; 4]>,
}

impl Default for ActuatorConfig {
    fn default() -> Self {
        Self {
            cubics: PAPER_CUBICS,
            dead_zone_pwm: PAPER_DEAD_ZONES,
            speed_scale: 1.0,
            motor_tau_ms: 80.0,
            dead_time_ms: 40.0,
            pair_imbalance: 0.03,
            pair_imbalance_fixed: None,
            slip_sigma: 0.02,
            slip_tau_ms: 200.0,
            curve_deviation: 0.04,
            motor_spread: 0.04,
            dead_zone_spread_pwm: 3,
            motor_dead_zone_offset_pwm: [[0; 2]; 4],
            motor_gain: [1.0; 4],
            breakaway_pwm: 8,
            side_imbalance: 0.04,
            roller_breakaway_mm_s: 5.0,
            accel_slip_s2_per_mm: 1e-4,
            measured_v_mm_s: None,
            wheel_v_mm_s: None,
        }
    }
}

/// The two ball mice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MiceConfig {
    /// Resolution, µm per count. Default 10.
    pub um_per_count: u16,
    /// Mean report period, µs. Default 5000.
    pub report_period_us: u32,
    /// Uniform jitter on each report period, ± µs. Default 1000.
    pub report_jitter_us: u32,
    /// Scale error per mouse (0.003 = reads 0.3 % long). Default +0.2 %, −0.1 %.
    pub scale_error: [f64; 2],
    /// Count noise per report and axis, standard deviation in counts. Default 0.2.
    pub noise_counts: f64,
}

impl Default for MiceConfig {
    fn default() -> Self {
        Self {
            um_per_count: 10,
            report_period_us: 5000,
            report_jitter_us: 1000,
            scale_error: [0.002, -0.001],
            noise_counts: 0.2,
        }
    }
}

/// Battery model: two 12 V SLA in parallel (12.2 ± 2 V in the paper).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BatteryConfig {
    /// The voltage the motor curves hold at, mV. Default 12200.
    pub nominal_mv: f64,
    /// Open-circuit voltage at the start, mV; `null`: the nominal. Default null.
    pub start_mv: Option<f64>,
    /// Internal resistance and wiring, mΩ; each motor draws up to 2 A at
    /// full duty. Default 150 (two small SLA in parallel and the wiring).
    pub internal_resistance_mohm: f64,
    /// Discharge, mV per minute of running. Default 10.
    pub drain_mv_per_min: f64,
    /// Whether motor speed follows the voltage (speed ∝ V / nominal): a
    /// brushed motor's no-load speed is proportional to its voltage. Default true.
    pub speed_follows_voltage: bool,
}

impl Default for BatteryConfig {
    fn default() -> Self {
        Self {
            nominal_mv: 12_200.0,
            start_mv: None,
            internal_resistance_mohm: 150.0,
            drain_mv_per_min: 10.0,
            speed_follows_voltage: true,
        }
    }
}

impl BatteryConfig {
    /// A battery that never sags (the ideal twin's).
    pub fn ideal() -> Self {
        Self {
            internal_resistance_mohm: 0.0,
            drain_mv_per_min: 0.0,
            speed_follows_voltage: false,
            ..Self::default()
        }
    }
}

/// Faults injected on a schedule (they can also be injected at run time).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultConfig {
    /// Probability that a byte on the line has one bit flipped, both directions. Default 0.
    pub corrupt_byte_rate: f64,
    /// Probability that a byte is lost, both directions. Default 0.
    pub drop_byte_rate: f64,
    /// Timed faults.
    pub events: Vec<FaultEvent>,
}

/// A fault that starts at a time and lasts a while.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultEvent {
    /// Start, seconds of twin time.
    pub at_s: f64,
    /// Duration, seconds (ignored by `mcu_reset`).
    #[serde(default)]
    pub duration_s: f64,
    /// What happens.
    pub kind: FaultKind,
}

/// The kinds of injectable fault.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FaultKind {
    /// Nothing crosses the line either way.
    LinkCut,
    /// The MCU reboots (motors off, `RESET` flag raised).
    McuReset,
    /// A mouse is lifted off the floor: it keeps reporting, but no motion.
    MouseLifted {
        /// 0 = mouse 1 (centre), 1 = mouse 2.
        mouse: usize,
    },
    /// A mouse's ball slips: it reports only `factor` of its motion.
    MouseSlip {
        /// Which mouse.
        mouse: usize,
        /// Fraction of the motion reported, e.g. 0.5.
        factor: f64,
    },
    /// A mouse's cable is cut: no packets at all.
    MouseUnplugged {
        /// Which mouse.
        mouse: usize,
    },
    /// A person turns the robot by hand about its centre, `turns` full
    /// turns (counter-clockwise positive) spread evenly over the fault's
    /// duration: the bring-up's hand-turn step.
    HandTurn {
        /// Full turns, e.g. 1.0.
        turns: f64,
    },
    /// A person pushes the robot straight ahead (along its +y) by
    /// `forward_mm`, spread evenly over the fault's duration: the
    /// bring-up's measured push, which fits the mice's scale.
    HandPush {
        /// Distance, mm (negative: backwards).
        forward_mm: f64,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_twin_file_is_refused_naming_the_field_in_the_one_message_style() {
        let err = |text: &str| TwinConfig::from_json(text).unwrap_err().to_string();
        assert_eq!(
            err(r#"{"faults": {"drop_byte_rate": 2}}"#),
            "twin: field `faults.drop_byte_rate` must be a number in [0, 1], got 2"
        );
        assert_eq!(
            err(r#"{"actuators": {"speed_scale": 0}}"#),
            "twin: field `actuators.speed_scale` must be a number in (0, 100], got 0"
        );
        assert!(err(r#"{"preset": "nope"}"#).starts_with("field `preset`: unknown variant"));
        assert!(err(r#"{"actuatorz": {}}"#).contains("unknown field `actuatorz`"));
        assert_eq!(TwinConfig::from_json("{}").unwrap(), TwinPreset::default().config());
    }
}
