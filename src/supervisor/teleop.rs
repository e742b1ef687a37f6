//! The teleop session: a job like a run, driven by a body velocity held
//! for a lease instead of by a path.
//!
//! It starts with the first command that asks for motion, when a run could
//! start (the link ready, no e-stop, no other job, the mice reporting and
//! agreeing — a storage fault does not stop it: moving the robot by hand
//! needs no disk). Every fault that stops a run stops it the same way:
//! the e-stop, a stale or lost link, a reset MCU, the watchdog, a silent
//! or slipping mouse, and the motion-mismatch check on its commands. Its
//! own ending is the deadman: no fresh command within the lease, and the
//! motors stop on that tick.

use super::teleop_job::{MEASURED_TAU_S, TeleopJob};
use super::{Actions, Job, Refused, StopReason, Supervisor, motion, slew};
use crate::control::teleop::{Teleop, TeleopCommand, TeleopLimits};
use crate::geometry::wrap_rad_pi;
use crate::robot::Twist;
use crate::status::TeleopStatus;

impl Supervisor {
    /// A teleop command at host time `now_s`: renews the session's lease,
    /// or starts one; a zero command ends it.
    pub(super) fn teleop(&mut self, now_s: f64, c: TeleopCommand, out: &mut Actions) -> Result<(), Refused> {
        c.validate()?;
        if let Some(Job::Teleop(j)) = &mut self.job {
            if c.is_stop() {
                // Released: the session ends now, the motors stopped on this
                // command rather than at the end of its lease.
                self.stop_motors(out);
                self.end_job(Some(StopReason::Requested), out);
                return Ok(());
            }
            j.want = c.twist();
            j.lease_s = c.lease_s();
            j.lease_until_s = now_s + c.lease_s();
            return Ok(());
        }
        self.can_start_teleop()?;
        if c.is_stop() {
            // Nothing to drive: no session for a stop.
            return Ok(());
        }
        let pose = self.session.pose();
        self.job = Some(Job::Teleop(Box::new(TeleopJob {
            teleop: Teleop::default(),
            want: c.twist(),
            lease_s: c.lease_s(),
            lease_until_s: now_s + c.lease_s(),
            started_s: now_s,
            last_s: now_s,
            motion: motion::MotionCheck::default(),
            last_pose: pose,
            measured: Twist::default(),
            wheel_v_mm_s: [0.0; 4],
            first_seq: self.session.next_seq(),
        })));
        tracing::info!("teleop session started");
        Ok(())
    }

    /// What a run needs to start, but for the disk.
    fn can_start_teleop(&self) -> Result<(), Refused> {
        match self.can_start() {
            Err(Refused::Fault(why)) if self.storage_fault.is_some() && why.starts_with("storage") => Ok(()),
            r => r,
        }
    }

    /// The session's tick: its command ramped and limited, judged by the
    /// motion check, slewed; or, its lease run out, the motors stopped.
    pub(super) fn drive_teleop(&mut self, now_s: f64, out: &mut Actions) -> Option<[i16; 4]> {
        let pose = self.session.pose();
        let battery_mv = self.session.last_sample().map(|s| s.battery_mv as f64);
        let geometry = self.cfg.robot.geometry();
        let lim = TeleopLimits {
            accel_mm_s2: self.cfg.robot.motion.accel_mm_s2,
            v_max_mm_s: self.linearizer.1.v_max_mm_s(),
            geometry,
        };
        let dt = self.cfg.period_s;
        let Some(Job::Teleop(j)) = &mut self.job else { return None };
        j.last_s = now_s;
        if now_s > j.lease_until_s {
            self.stop_motors(out);
            self.end_job(None, out);
            return None;
        }
        let (_, wheel_v) = j.teleop.step(j.want, dt, &lim);
        j.wheel_v_mm_s = wheel_v;
        let moved = j.last_pose.to_robot(pose.pos - j.last_pose.pos);
        let turned = wrap_rad_pi(pose.heading_rad - j.last_pose.heading_rad);
        j.last_pose = pose;
        let k = (dt / MEASURED_TAU_S).min(1.0);
        let now = Twist { v_mm_s: moved.scale(1.0 / dt), omega_rad_s: turned / dt };
        j.measured = Twist {
            v_mm_s: j.measured.v_mm_s + (now.v_mm_s - j.measured.v_mm_s).scale(k),
            omega_rad_s: j.measured.omega_rad_s + (now.omega_rad_s - j.measured.omega_rad_s) * k,
        };
        let want = self.linearizer.1.pwm4_at(wheel_v, battery_mv);
        let duty = slew(self.pwm, want, self.cfg.max_pwm_step);
        let judged =
            motion::commands_that_move(&self.linearizer.1, wheel_v, duty, self.cfg.motion_margin_pwm);
        let Some(Job::Teleop(j)) = &mut self.job else { return None };
        if let Some(m) = j.motion.tick(&geometry, wheel_v, judged, dt, moved, turned) {
            self.halt(StopReason::MotionMismatch(m.0), out);
            return None;
        }
        Some(duty)
    }

    /// The session now, or how the last one ended.
    pub(super) fn teleop_status(&self) -> TeleopStatus {
        match &self.job {
            Some(Job::Teleop(j)) => {
                let (commanded, measured, lease_until_s, _) = j.tick_view();
                TeleopStatus {
                    active: true,
                    commanded: Some(commanded),
                    measured: Some(measured),
                    lease_until_s: Some(lease_until_s),
                    ended: None,
                }
            }
            _ => TeleopStatus { ended: self.last_teleop.clone(), ..TeleopStatus::default() },
        }
    }
}
