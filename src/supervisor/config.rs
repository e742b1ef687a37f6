//! The supervisor's static configuration and the timing constants it asks
//! the robot for.

use crate::control::localization::LocalizerConfig;
use crate::robot::RobotDescription;

/// The MCU watchdog the supervisor asks for: six lost 15 ms commands in a
/// row (the firmware's own boot default).
pub const WATCHDOG_MS: u16 = firmware_proto::mcu::DEFAULT_WATCHDOG_MS;
/// The sample period it asks for (the paper's 5 ms mice; the firmware's boot default).
pub const SAMPLE_PERIOD_US: u32 = firmware_proto::mcu::DEFAULT_SAMPLE_PERIOD_US;
/// The control period, ms (the paper's 15 ms).
pub const CONTROL_PERIOD_MS: f64 = 15.0;
/// No sample for this long while the link is ready is a fault, ms: as long
/// as the MCU's own watchdog waits for a command before it stops the
/// motors, so the host calls the link stale no later than the robot acts,
/// and a host that delivers bytes late under load (tens of ms, measured)
/// does not lose the link for it.
pub const STALE_AFTER_MS: f64 = WATCHDOG_MS as f64;

/// Static configuration.
#[derive(Debug, Clone)]
pub struct SupervisorConfig {
    /// Nominal control period, s (ticks far from it count as late).
    pub period_s: f64,
    /// No sample for this long while the link is ready is a fault, s.
    pub stale_after_s: f64,
    /// The robot: geometry, wiring, mice, limits.
    pub robot: RobotDescription,
    /// Localization's tuning (its mouse spacing and mountings come from `robot`).
    pub localizer: LocalizerConfig,
    /// A run whose cross-track error grows this far beyond its closest
    /// approach to the path is stopped as diverging, mm.
    pub abort_error_mm: f64,
    /// Largest change of a wheel's PWM from one tick to the next while a
    /// run drives: a reversal at full duty (510) takes 8 ticks (120 ms) at
    /// the default 64, however a controller or calibration behaves.
    pub max_pwm_step: u16,
    /// A run is stopped when this many samples in a row are lost (their
    /// motion is bridged by the counters, but not its shape): 20 = 100 ms.
    pub max_gap_samples: u32,
    /// Localization counts as *degraded* above this fraction of samples
    /// lost over the last second.
    pub degraded_loss: f64,
    /// A wheel's command counts for the motion check only this far above
    /// its calibrated dead zone, PWM ([`super::motion::commands_that_move`]).
    pub motion_margin_pwm: i16,
    /// Hand each run's start and every sample over as
    /// [`Record::RunStarted`](super::Record::RunStarted) and [`Record::Sample`](super::Record::Sample) (for the daemon's
    /// recorder); the lockstep harness has no use for them.
    pub record_samples: bool,
}

impl SupervisorConfig {
    /// The control period.
    pub fn period(&self) -> std::time::Duration {
        std::time::Duration::from_secs_f64(self.period_s)
    }
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            period_s: CONTROL_PERIOD_MS / 1e3,
            stale_after_s: STALE_AFTER_MS / 1e3,
            robot: RobotDescription::default(),
            localizer: LocalizerConfig::default(),
            abort_error_mm: 50.0,
            max_pwm_step: DEFAULT_MAX_PWM_STEP,
            max_gap_samples: 20,
            degraded_loss: 0.10,
            motion_margin_pwm: super::motion::MOVE_MARGIN_PWM,
            record_samples: false,
        }
    }
}

/// Default of [`SupervisorConfig::max_pwm_step`].
pub const DEFAULT_MAX_PWM_STEP: u16 = 64;

/// `want`, moved from `last` by at most `step` per wheel.
pub fn slew(last: [i16; 4], want: [i16; 4], step: u16) -> [i16; 4] {
    let s = step.min(510) as i16;
    std::array::from_fn(|i| last[i] + (want[i] - last[i]).clamp(-s, s))
}
