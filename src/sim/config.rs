//! One serde struct describes a twin; every field has a documented default.
//!
//! The defaults are the paper's robot (`docs/method.md` §1, §3): its four measured
//! actuator characteristics with their dead zones, a brushed-motor lag and
//! dead time, the within-pair imbalance that makes a diagonal drive turn,
//! and 10 µm ball mice sampled every 5 ± 1 ms.

use serde::{Deserialize, Serialize};

use crate::control::linearizer::{Cubic, PAPER_CUBICS, PAPER_DEAD_ZONES};
use crate::robot::RobotDescription;

/// Everything that defines a simulated robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TwinConfig {
    /// Seed of every random process in the twin. Default 1.
    pub seed: u64,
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
    /// UART speed, baud. Default 115200.
    pub baud: u32,
    /// Faults to inject.
    pub faults: FaultConfig,
}

impl Default for TwinConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            physics_step_us: 1000,
            robot: RobotDescription::default(),
            actuators: ActuatorConfig::default(),
            mice: MiceConfig::default(),
            battery: BatteryConfig::default(),
            baud: 115_200,
            faults: FaultConfig::default(),
        }
    }
}

impl TwinConfig {
    /// Refuses a twin that cannot be simulated, naming the field.
    pub fn validate(&self) -> Result<(), String> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("`{name}` must be a positive number, got {v}"))
            }
        };
        self.robot.validate().map_err(|e| e.to_string())?;
        positive("actuators.speed_scale", self.actuators.speed_scale)?;
        if self.actuators.cubics.iter().flat_map(|c| c.coeffs).any(|c| !c.is_finite()) {
            return Err("`actuators.cubics` must hold finite coefficients".into());
        }
        let rate = |name: &str, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(format!("`{name}` must be a probability in [0, 1], got {v}"))
            }
        };
        rate("faults.corrupt_byte_rate", self.faults.corrupt_byte_rate)?;
        rate("faults.drop_byte_rate", self.faults.drop_byte_rate)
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
    /// Relative wheel slip, standard deviation (zero-mean, per wheel). Default 0.02.
    pub slip_sigma: f64,
    /// Correlation time of the slip process, ms. Default 200.
    pub slip_tau_ms: f64,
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
            slip_sigma: 0.02,
            slip_tau_ms: 200.0,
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
    /// Open-circuit voltage at the start, mV. Default 12200.
    pub nominal_mv: f64,
    /// Internal resistance, mΩ; each motor draws up to 1 A at full duty. Default 0 (no sag).
    pub internal_resistance_mohm: f64,
    /// Discharge, mV per minute of running. Default 0.
    pub drain_mv_per_min: f64,
    /// Whether motor speed follows the voltage (speed ∝ V / nominal). Default false.
    pub speed_follows_voltage: bool,
}

impl Default for BatteryConfig {
    fn default() -> Self {
        Self {
            nominal_mv: 12_200.0,
            internal_resistance_mohm: 0.0,
            drain_mv_per_min: 0.0,
            speed_follows_voltage: false,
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
}
