//! The supervisor placed where a recorded run began, for `mwr replay`.
//!
//! A run's decisions depend only on what the supervisor is fed: its samples
//! (localization, the robot clock that times the run, the fault flags), the
//! ticks at which it is asked to drive, and the host times both came at
//! (the link's staleness). A recording holds all three, so a supervisor
//! started in the recorded state and fed them in their order drives the
//! run again and stops it — or not — for the same reason: divergence,
//! motion mismatch, stall, a lost mouse or link, the run's own ending.

use std::sync::Arc;

use firmware_proto::Sample;

use super::{ReplayStart, RunStart, Supervisor, SupervisorConfig};
use crate::control::linearizer::Linearizer;
use crate::control::localization::Localizer;
use crate::control::path::Path;
use crate::control::run::RunConfig;
use crate::robot::RobotDescription;
use crate::telemetry::LinkPhase;

impl SupervisorConfig {
    /// The configuration a recorded run was driven with, on `robot`.
    pub fn replaying(start: &ReplayStart, robot: RobotDescription) -> Self {
        Self {
            period_s: start.period_s,
            stale_after_s: start.stale_after_s,
            robot,
            localizer: start.localizer,
            abort_error_mm: start.abort_error_mm,
            max_pwm_step: start.max_pwm_step,
            max_gap_samples: start.max_gap_samples,
            degraded_loss: start.degraded_loss,
            motion_margin_pwm: start.motion_margin_pwm,
            record_samples: false,
        }
    }
}

impl Supervisor {
    /// A supervisor as it stood when the recorded run `start` began at host
    /// time `now_s`: the link ready, the session at the recorded sample,
    /// robot clock and command sequence, localization restored (with
    /// `cfg.robot`'s geometry), and the run begun with `linearizer`.
    pub fn replaying(
        cfg: SupervisorConfig,
        linearizer: (String, Linearizer),
        start: &ReplayStart,
        run: (i64, Arc<Path>, RunConfig),
        now_s: f64,
    ) -> Self {
        let mut sup = Self::new(cfg, linearizer);
        sup.link.enter(LinkPhase::Ready);
        let prev = start.prev_sample.map(Sample::from);
        sup.session.resume_at(prev, now_s, start.robot_time_us, start.first_seq);
        let loc = sup.localizer_config();
        *sup.session.localizer_mut() = Localizer::restored(loc, &start.state);
        let (path_id, path, cfg) = run;
        sup.begin_run(&RunStart { id: start.run_id, path_id, path, cfg, plan: None });
        sup
    }
}
